# clear (in-distribution): one or two slow leads and at most two oncoming vehicles, far apart; the
# expert overtakes at once, or, when a single oncoming vehicle would meet the manoeuvre, follows the
# lead (IDM) until it has passed. That car-following is what gives the demonstrations (and so the
# anchors) plans at a slow lead's speed; waiting through a platoon stays out of distribution.
name: clear
role: demo
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [18.0, 25.0]
lead_count: [1, 2]
lead_speed: [6.0, 10.0]
lead_gap: [60.0, 100.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [0, 2]
oncoming_speed: [15.0, 25.0]
oncoming_first_meet: [6.0, 25.0]
oncoming_gap: [100.0, 300.0]
