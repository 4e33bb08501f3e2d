# stop-and-go (in distribution): a column slower than clear's (3-5 m/s) brakes gently to a
# standstill while the ego closes in, stands for a few seconds and moves off again; oncoming
# traffic as in clear, long after the manoeuvre. The expert starts no overtake while the column
# brakes: it follows it down (IDM), stops 18 m behind it and then passes the standing column, as
# it passes a parked one. The demonstrations' slow car-following plans come from here, not from
# oncoming waits. Until issue 35 the column drove at 6-10 m/s, as clear's, and braked at 3 m/s^2
# after 3-20 s, and oncoming traffic was as in the old clear.
name: stop-and-go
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
oncoming_first_meet: [28.0, 40.0]
oncoming_gap: [100.0, 300.0]
lead_stop: true
lead_stop_at: [1.5, 4.0]
lead_stop_duration: [2.0, 8.0]
lead_stop_decel: 1.0
lead_start_accel: 1.5
