# country-road (example family, see docs/scenarios.md): a column of two or three slow trucks that
# speeds up and slows down, and oncoming drivers that react. Every other vehicle is highway-env's
# IDM driver (traffic: idm): the first truck draws a new desired speed from lead_speed every 4 s
# and the rest follow it, so the gap to pass changes while the ego waits; oncoming drivers brake
# for an ego in their lane. Trained on (role: train), not demonstrated; collisions cost double.
name: country-road
role: train
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [18.0, 25.0]
lead_count: [2, 3]
lead_speed: [7.0, 11.0]
lead_gap: [70.0, 110.0]
lead_spacing: [14.0, 22.0]
oncoming_count: [1, 3]
oncoming_speed: [15.0, 25.0]
oncoming_first_meet: [4.0, 20.0]
oncoming_gap: [60.0, 250.0]
traffic:
  leads: idm
  oncoming: idm
  lead_speed_period: 4.0
reward:
  collision: -20.0
