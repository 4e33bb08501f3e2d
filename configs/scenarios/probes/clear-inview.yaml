# clear-inview (a probe, not a built-in family; docs/results.md "A clear with slow oncoming
# traffic in view"): `clear` with one or two slow oncoming vehicles (0-10 m/s) that meet the ego
# after 20-30 s, so that at a third of the pull-outs one is in view, 300-500 m ahead, and still
# never changes the expert's decision (0.0 % held back in 1,000 demonstration episodes of each of
# seeds 0, 1 and 2). It asks whether an imitation planner that has seen overtakes start with
# oncoming traffic in view stops waiting for it.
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
