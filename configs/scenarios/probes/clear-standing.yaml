# clear-standing (a probe, not a built-in family; docs/results.md "Two more probes of what the
# demonstrations show of oncoming traffic"): `clear` with one or two near-standing oncoming
# vehicles (0-3 m/s) that meet the ego after 21-27 s, so that one is in view, 287-500 m ahead,
# at 71 % of the expert's pull-outs (`clear-inview`: 27 %), and the expert is still never held
# back (0.0 % in 300 episodes and in 1,000 demonstration episodes of each of seeds 0 and 1). It
# asks whether many in-view pull-outs teach an imitation planner to ignore oncoming traffic.
# Measured as the demonstrations' `clear` on 2 seeds: this family 81.5 / 100 %, the built-in
# `clear` 74.5 / 94.5, `oncoming` 10.5 / 20.5; seed 0 waits for the standing vehicle.
name: clear-standing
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
oncoming_speed: [0.0, 3.0]
oncoming_first_meet: [21.0, 27.0]
oncoming_gap: [100.0, 300.0]
