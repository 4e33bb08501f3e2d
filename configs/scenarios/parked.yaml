# parked (in-distribution): a column of 2-4 parked vehicles to pass; oncoming traffic far away.
name: parked
role: demo
route_length: 800.0
time_limit: 50.0
speed_limit: 25.0
ego_speed: [18.0, 25.0]
lead_count: [2, 4]
lead_speed: [0.0, 0.0]
lead_gap: [100.0, 200.0]
lead_spacing: [12.0, 25.0]
oncoming_count: [0, 2]
oncoming_speed: [15.0, 25.0]
oncoming_first_meet: [20.0, 30.0]
oncoming_gap: [100.0, 300.0]
