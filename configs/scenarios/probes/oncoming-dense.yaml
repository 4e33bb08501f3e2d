# oncoming-dense (a probe, not a built-in family; docs/results.md "What held the first default
# back"): `oncoming` with a closer lead (60-80 m) and a longer platoon, 3-5 vehicles 40-100 m
# apart, to ask whether an imitation planner passes `oncoming` by luck of timing or by waiting.
name: oncoming-dense
role: train
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [18.0, 25.0]
lead_count: [1, 2]
lead_speed: [6.0, 10.0]
lead_gap: [60.0, 80.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [3, 5]
oncoming_speed: [15.0, 25.0]
oncoming_first_meet: [3.0, 6.0]
oncoming_gap: [40.0, 100.0]
