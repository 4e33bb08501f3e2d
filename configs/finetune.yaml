# The default PPO fine-tuning run from the default pretrained checkpoint.
init: runs/pretrain/checkpoints/best.pt
out: runs/finetune
seed: 0
actor:
  finetune_steps: 10   # the last 10 of 20 bridge steps; a frozen pretrained copy runs the rest
env:
  families: [oncoming, clear, parked]
  weights: [0.6, 0.2, 0.2]
collector:
  workers: 2
  frames_per_batch: 640
  total_frames: 128000
optim:
  lr_actor: 3.0e-5
  target_kl: null
eval:
  every: 20
  episodes: 50
