# clear-waits (the data ablation of issue 37, configs/sweeps/demonstrations.yaml): `clear` with
# its oncoming traffic as it was before issue 35, the first oncoming vehicle meeting the ego after
# 6-25 s, so the expert sometimes waits behind its lead for a single oncoming vehicle to pass
# (collect_demos.py: 9.1 % of the plans of 1,000 episodes). Everything else is `clear`'s. Demos of
# it, with `parked` and `stop-and-go`, teach the wait the default demonstrations never show.
name: clear-waits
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
oncoming_first_meet: [6.0, 25.0]  # the default's: [28, 40]
oncoming_gap: [100.0, 300.0]
