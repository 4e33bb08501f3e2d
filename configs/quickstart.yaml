# The main job on a laptop CPU: expert demos, imitation pretraining, PPO fine-tuning, and
# evaluation of expert / pretrained / fine-tuned on the demo and training families, 50 episodes
# each. The same scenario definitions, demonstrations (1,000 episodes per demo family) and
# fine-tuning recipe as the default run, on smaller budgets:
# - pretraining: 5 epochs of one cosine cycle at batch 64 and lr 1e-3 (the default: 14 epochs
#   at batch 256 and 2e-3), at one thread with no thread tuner, so the run is bit-reproducible.
#   At batch 256, 5 epochs leave `stop-and-go` unfitted (52 %, 50 episodes); at batch 64 the
#   same epochs make 4x the updates (validation top-1 0.91). 6 epochs, or batch 48 or 56, fit
#   `stop-and-go` but wait behind `oncoming`'s platoon or fine-tune worse (docs/results.md).
# - 3 of the 60 anchors fitted to the demonstrated stops (`stop_anchors`; the default pipeline:
#   none): one k-means puts no anchor below 3 m/s, and this planner crept into a standing
#   column from one (`stop-and-go` 90 / 88 / 100 % on seeds 0 / 1 / 2; with them 100 / 94 / 100).
# - fine-tuning: 38,400 plans (the default: 96,000). With stop anchors the repair comes later
#   than without: seed 0 validation `oncoming` / `abort` 80 / 52 at 25,600, 100 / 96 at 38,400.
# On an AVX-512 CPU this config meets issue 35's quickstart targets on seed 0 (every figure) and
# not on seeds 1 and 2 (imitation `oncoming` 46 / 56; `abort` fine-tuned to 84 on seed 2, and seed
# 1 validation 0-20 % up to 38,400 plans); without the stop anchors and at 25,600 plans it met
# them on none of the three.
# Its results and wall time, from a fresh clone (seed 0): docs/results.md, "The quickstart".
# Everything lands in `out`; running the command again resumes.
out: runs/quickstart
collect:
  families: [clear, parked, stop-and-go]
pretrain:
  planner:
    stop_anchors: 3
  threads: 1
  adapt_threads: false
  optim:
    lr: 1.0e-3
    batch_size: 64
    epochs: 5
    t0: 5
dagger:
  rounds: 0           # off, as in the default pipeline (README, "The pipeline")
finetune:
  collector:
    frames_per_batch: 640
    total_frames: 38400
eval:
  episodes: 50
  # held-out families (abort-hard, oncoming-hard) are left to evaluate.py: they would add a third
  families: [clear, parked, stop-and-go, oncoming, abort]
