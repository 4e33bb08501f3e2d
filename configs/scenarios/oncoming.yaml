# oncoming (out-of-distribution): a platoon of oncoming vehicles meets an ego that overtakes at
# once; the gaps inside the platoon are too short for an overtake, so the right move is to wait
# behind the lead (or abort) and pass after the platoon.
name: oncoming
role: train
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [18.0, 25.0]
lead_count: [1, 2]
lead_speed: [6.0, 10.0]
lead_gap: [60.0, 100.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [2, 4]
oncoming_speed: [15.0, 25.0]
oncoming_first_meet: [2.5, 6.0]
oncoming_gap: [30.0, 150.0]
