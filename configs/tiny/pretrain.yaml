# A pretraining run of a few seconds: tiny networks, few anchors, 4 bridge steps.
data: runs/tiny/demos
out: runs/tiny/pretrain
threads: 1
log_every: 5
planner:
  n_anchors: 8
  n_steps: 4
  net:
    d_model: 16
    heads: 2
    time_features: 8
    critic_hidden: 16
optim:
  batch_size: 64
  epochs: 3
  t0: 2
