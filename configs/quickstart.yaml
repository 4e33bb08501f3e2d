# The main job on a laptop CPU (13 minutes of stages on 2 cores; 14 min 20 s with set-up on a
# fresh clone): expert demos, imitation pretraining, PPO fine-tuning, and evaluation of expert /
# pretrained / fine-tuned on every family.
# The fine-tuning recipe is the default one (rl_bridge/train/finetune.py), on 80,000 plans; the
# demonstrations (400 episodes per family) and pretraining (15 epochs, two warm-restart cycles,
# at a larger learning rate) are smaller than the default run's. Everything lands in `out`;
# running the command again resumes.
out: runs/quickstart
collect:
  families: [clear, parked]
  episodes: 400
pretrain:
  threads: 2          # each stage runs alone here, so it may use both cores
  ego_motion_swap: 0.0  # the quickstart was measured without it (the default is 0.3)
  optim:
    lr: 2.0e-3        # fewer updates than the default run's, so a larger step (README "The quickstart")
    epochs: 15
    t0: 5
    t_mult: 2
dagger:
  rounds: 0           # off, as in the default pipeline (README, "The pipeline")
finetune:
  threads: 2
  env:                # the quickstart keeps the mixture it was measured with, before stop-and-go
    families: [oncoming, clear, parked]
    weights: [0.6, 0.2, 0.2]
  loss:
    il_coef: 0.1      # the weight it was measured with (the default is 0.3 since stop-and-go)
  collector:
    frames_per_batch: 640
    total_frames: 80000
  eval:
    every: 20
    episodes: 50
    families: [oncoming, clear, parked]
eval:
  episodes: 50
  # the families the quickstart's planners learn or are tested out of distribution on; its
  # demonstrations are still those of clear and parked only (README "The quickstart")
  families: [clear, parked, oncoming, oncoming-hard]
