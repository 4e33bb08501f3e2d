# stop-and-go (in distribution): a slow lead column, as in clear, brakes to a standstill while the
# ego closes in, stands for a few seconds and moves off again; oncoming traffic as in clear, long
# after the manoeuvre. The expert starts no overtake while the column brakes, follows it (IDM)
# down to a stop, waits while it stands too close to pull out, and overtakes once it has moved
# off: the demonstrations' slow car-following plans come from here, not from oncoming waits.
# Until issue 35 the column braked after 3-20 s and oncoming traffic was as in the old clear.
name: stop-and-go
role: demo
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [18.0, 25.0]
lead_count: [1, 3]
lead_speed: [6.0, 10.0]
lead_gap: [60.0, 100.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [0, 2]
oncoming_speed: [15.0, 25.0]
oncoming_first_meet: [28.0, 40.0]
oncoming_gap: [100.0, 300.0]
lead_stop: true
lead_stop_at: [1.0, 5.0]
lead_stop_duration: [2.0, 8.0]
lead_stop_decel: 3.0
lead_start_accel: 1.5
