# clear-inview (a probe, not a built-in family; docs/results.md "A `clear` with slow oncoming
# traffic in view"): `clear` with one or two slow oncoming vehicles (0-10 m/s) that meet the ego
# after 20-30 s, so that in 28 % of the episodes one is in view at a pull-out, 300-500 m ahead,
# and still never changes the expert's decision (0.0 % held back in 1,000 demonstration episodes
# of each of seeds 0, 1 and 2). It asks whether an imitation planner that has seen overtakes
# start with oncoming traffic in view stops waiting for it. Measured as the demonstrations'
# `clear` on 3 seeds: `oncoming` 16 / 12 / 7.5 % (the default's 5.5 / 18.5 / 76.5), but this
# family itself 94.5 / 85 / 100 (late pull-outs into the vehicle it waited for), so not a default.
name: clear-inview
role: demo
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [18.0, 25.0]
lead_count: [1, 2]
lead_speed: [6.0, 10.0]
lead_gap: [60.0, 100.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [1, 2]
oncoming_speed: [0.0, 10.0]
oncoming_first_meet: [20.0, 30.0]
oncoming_gap: [100.0, 300.0]
