# Data aggregation after the default pretraining: 3 rounds of 150 planner episodes per
# demonstrated family, each relabelled by the expert, then 4 epochs on demos + rounds so far.
data: runs/demos
init: runs/pretrain/checkpoints/best.pt
out: runs/dagger
rounds: 3
families: [clear, parked, stop-and-go]
episodes: 150
seed_start: 50000
threads: 2
train:
  epochs: 4
  lr: 1.0e-4
