# The whole pipeline in well under two minutes (tests): tiny demos, nets and budgets.
out: runs/tiny/quickstart
collect:
  families: [clear, parked]
  episodes: 3
pretrain:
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
dagger:
  rounds: 1
  episodes: 2
  threads: 1
  train:
    epochs: 1
    batch_size: 64
finetune:
  threads: 1
  actor:
    finetune_steps: 2
  env:
    envs_per_worker: 2
  collector:
    workers: 2
    frames_per_batch: 32
    total_frames: 64
  optim:
    minibatch: 16
    epochs: 2
    critic_warmup: 1
    demo_batch: 16
  eval:
    every: 2
    episodes: 1
    families: [clear, oncoming]
eval:
  episodes: 1
  families: [clear, oncoming]
gif_family: oncoming
