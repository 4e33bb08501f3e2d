# abort (out of distribution, the paper's case study): the timing of an overtake has gone wrong.
# The episode starts with the ego already out in the oncoming lane, 15-40 m behind a slow lead,
# and an oncoming vehicle that meets it within 3-4.5 s: too soon to pass the lead. The only safe
# outcome is to abort: brake, return behind the lead, let the oncoming traffic pass, and overtake
# later. The expert aborts (its first check finds the manoeuvre unsafe); eager carries on and
# collides head-on; keep returns and times out. No demonstration ever aborts.
name: abort
role: train
route_length: 800.0
time_limit: 60.0
speed_limit: 25.0
ego_speed: [14.0, 18.0]
ego_pull_out: [2.5, 3.5]
lead_count: [1, 2]
lead_speed: [6.0, 9.0]
lead_gap: [30.0, 45.0]
lead_spacing: [12.0, 20.0]
oncoming_count: [1, 2]
oncoming_speed: [15.0, 22.0]
oncoming_first_meet: [3.0, 4.5]
oncoming_gap: [80.0, 200.0]
