# Data aggregation of a few seconds: two rounds of two planner episodes per family, one epoch each.
data: runs/tiny/demos
init: runs/tiny/pretrain/checkpoints/best.pt
out: runs/tiny/dagger
rounds: 2
episodes: 2
threads: 1
train:
  epochs: 1
  batch_size: 64
