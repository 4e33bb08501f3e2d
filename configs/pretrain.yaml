# The default imitation pretraining run (paper Alg. 1): K = 60 anchors, AdamW, 14 epochs of one
# cosine cycle over the 3,000 demonstration episodes of configs/collect.yaml (about 15 minutes on
# 2 threads here). The learning rate is 2e-3, not the paper's 3e-4: at 3e-4 the same epochs leave
# the anchor classifier under-fitted (validation top-1 0.86-0.91 against 0.95-0.96) and it fails
# in distribution (docs/history.md). 30 % of the training frames carry another frame's ego speed
# and acceleration (`ego_motion_swap`): without it the planner copied its own speed from a
# standstill and crept behind a column that had moved off (docs/history.md).
data: runs/demos
out: runs/pretrain
seed: 0
val_fraction: 0.1
ego_motion_swap: 0.3
threads: 2
planner:
  n_anchors: 60
  n_steps: 20
optim:
  lr: 2.0e-3
  batch_size: 256
  epochs: 14
  t0: 14
  t_mult: 1
