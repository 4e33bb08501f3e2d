# oncoming-hard (held out, never trained on): a denser and faster oncoming platoon, and timing
# perturbations (the ego starts off the lane centre, with a heading error and a wider speed range).
name: oncoming-hard
role: held_out
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [15.0, 28.0]
ego_lateral_offset: 0.8
ego_heading_error: 0.05
lead_count: [1, 2]
lead_speed: [5.0, 8.0]
lead_gap: [80.0, 120.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [3, 6]
oncoming_speed: [20.0, 30.0]
oncoming_first_meet: [2.0, 6.0]
oncoming_gap: [25.0, 120.0]
