# clear (in distribution): one or two slow leads and at most two oncoming vehicles that meet the
# ego long after its overtake, so the expert overtakes as soon as it is near and oncoming traffic
# never changes its decision (collect_demos.py reports 0.0 % held back). Waiting for oncoming
# traffic and aborting stay out of distribution (oncoming, abort). Until issue 35 the first
# oncoming vehicle met the ego after 6-25 s, and the expert waited for it in a third of episodes.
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
oncoming_first_meet: [28.0, 40.0]
oncoming_gap: [100.0, 300.0]
