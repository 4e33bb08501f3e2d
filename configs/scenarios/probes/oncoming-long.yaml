# oncoming-long (a probe, not a built-in family; docs/results.md "What held the first default
# back"): `oncoming` with 3-4 vehicles 80-160 m apart, gaps that look open to a planner that
# holds back only while an oncoming vehicle is near, and are still too short for an overtake.
name: oncoming-long
role: train
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [18.0, 25.0]
lead_count: [1, 2]
lead_speed: [6.0, 10.0]
lead_gap: [60.0, 100.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [3, 4]
oncoming_speed: [15.0, 25.0]
oncoming_first_meet: [3.0, 6.0]
oncoming_gap: [80.0, 160.0]
