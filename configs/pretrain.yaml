# The default imitation pretraining run (paper Alg. 1): K = 60 anchors, AdamW 3e-4, 14 epochs of
# one cosine cycle over the 2,400 demonstration episodes of configs/collect.yaml (about 11 minutes
# on 2 threads here; more episodes at the same updates beat more epochs over fewer, see README).
data: runs/demos
out: runs/pretrain
seed: 0
val_fraction: 0.1
threads: 2
planner:
  n_anchors: 60
  n_steps: 20
optim:
  lr: 3.0e-4
  batch_size: 256
  epochs: 14
  t0: 14
  t_mult: 1
