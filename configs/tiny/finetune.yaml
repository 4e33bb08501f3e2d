# A fine-tuning run of a few seconds: two tiny PPO iterations and one evaluation episode each.
init: runs/tiny/pretrain/checkpoints/best.pt
out: runs/tiny/finetune
threads: 1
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
env:
  envs_per_worker: 2
actor:
  finetune_steps: 2
