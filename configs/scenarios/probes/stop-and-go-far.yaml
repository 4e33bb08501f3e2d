# stop-and-go-far (a probe, not a built-in family; docs/results.md "Two more probes of what the
# demonstrations show of oncoming traffic"): `stop-and-go` with its oncoming vehicles meeting the ego
# after 45-60 s instead of 28-40 s, so that in its demonstrations no oncoming vehicle
# comes within 200 m of the ego (8-12.5 % of the plans of the built-in demo families, all after
# the overtake). The three `-far` probes together were the demonstration families.
name: stop-and-go-far
role: demo
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [18.0, 25.0]
lead_count: [1, 3]
lead_speed: [3.0, 5.0]
lead_gap: [75.0, 105.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [0, 2]
oncoming_speed: [15.0, 25.0]
oncoming_first_meet: [45.0, 60.0]
oncoming_gap: [100.0, 300.0]
lead_stop: true
lead_stop_at: [1.5, 4.0]
lead_stop_duration: [2.0, 8.0]
lead_stop_decel: 1.0
lead_start_accel: 1.5
