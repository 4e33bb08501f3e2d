# The default PPO fine-tuning run from the default pretrained checkpoint.
init: runs/pretrain/checkpoints/best.pt
out: runs/finetune
seed: 0
env:
  families: [oncoming, clear, parked]
  weights: [0.5, 0.25, 0.25]
collector:
  workers: 2
  frames_per_batch: 640
  total_frames: 96000
