# abort-wide (train, the default fine-tuning mixture's abort family): `abort` with the ego's start
# spread over a pull-out of 1.5-3.5 m and a heading of 0-0.1 rad towards the oncoming lane, so the
# abort is learned from every stage of a pull-out, not only from one parallel to the lane (which
# `abort` itself starts with, and evaluates). No surge: that stays held out, in abort-hard.
# Rule planners on 200 evaluation episodes: expert 100 %, eager 0 %, keep 0 % (docs/scenarios.md).
name: abort-wide
role: train
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [14.0, 18.0]
ego_pull_out: [1.5, 3.5]
ego_pull_out_heading: [0.0, 0.1]
lead_count: [1, 2]
lead_speed: [6.0, 9.0]
lead_gap: [30.0, 45.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [1, 2]
oncoming_speed: [15.0, 22.0]
oncoming_first_meet: [3.0, 4.5]
oncoming_gap: [80.0, 200.0]
