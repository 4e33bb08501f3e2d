# The default imitation pretraining run (paper Alg. 1): K = 60 anchors, AdamW 3e-4,
# cosine annealing with warm restarts T_0 = 10, T_mult = 2; 30 epochs end the second cycle.
data: runs/demos
out: runs/pretrain
seed: 0
val_fraction: 0.1
threads: 1
planner:
  n_anchors: 60
  n_steps: 20
optim:
  lr: 3.0e-4
  batch_size: 256
  epochs: 30
  t0: 10
  t_mult: 2
