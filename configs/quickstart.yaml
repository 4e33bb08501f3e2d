# The main job on a laptop CPU (under 20 minutes on 2 cores): expert demos, imitation
# pretraining, PPO fine-tuning, and evaluation of expert / pretrained / fine-tuned on every family.
# The fine-tuning recipe is the default one (rl_bridge/train/finetune.py), on half its plans; the
# demonstrations and the pretraining are shorter than the default run's (800 episodes per family,
# 10 epochs). Data aggregation stays off, as in the default pipeline (README, "Imitation").
# Everything lands in `out`; running the command again resumes.
out: runs/quickstart
collect:
  families: [clear, parked]
  episodes: 800
pretrain:
  threads: 2          # each stage runs alone here, so it may use both cores
  optim:
    epochs: 10
    t0: 10
    t_mult: 1
dagger:
  rounds: 0
finetune:
  threads: 2
  collector:
    frames_per_batch: 640
    total_frames: 64000
  eval:
    every: 20
    episodes: 50
eval:
  episodes: 50
