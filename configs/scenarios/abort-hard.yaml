# abort-hard (held out, never trained on): abort with other timing. The ego starts while still
# pulling out (1-3 m left of its lane centre, heading 0.03-0.12 rad towards the oncoming lane),
# faster; up to three oncoming vehicles come as a platoon, and they speed up by 5-10 m/s once the
# ego's centre crosses the centre line, so a constant-speed prediction made at the start is too
# optimistic. The safe outcome is still to abort and pass after the platoon.
name: abort-hard
role: held_out
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [14.0, 20.0]
ego_pull_out: [1.0, 3.0]
ego_pull_out_heading: [0.03, 0.12]
lead_count: [1, 2]
lead_speed: [5.0, 8.0]
lead_gap: [40.0, 55.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [1, 3]
oncoming_speed: [18.0, 25.0]
oncoming_first_meet: [3.5, 5.5]
oncoming_gap: [30.0, 120.0]
oncoming_surge: [5.0, 10.0]
oncoming_surge_accel: 4.0
oncoming_surge_trigger: 2.0
