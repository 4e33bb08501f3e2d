# The main job, small enough for a laptop CPU (about 8 minutes on 2 cores): expert demos,
# imitation pretraining, PPO fine-tuning, and evaluation of expert / pretrained / fine-tuned on
# every family. Everything lands in `out`; running the command again resumes.
out: runs/quickstart
collect:
  families: [clear, parked]
  episodes: 150
pretrain:
  threads: 1
  optim:
    epochs: 10
    t0: 10
finetune:
  collector:
    frames_per_batch: 640
    total_frames: 25600
  eval:
    every: 20
    episodes: 20
eval:
  episodes: 50
