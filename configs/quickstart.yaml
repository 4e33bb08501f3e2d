# The main job on a laptop CPU: expert demos, imitation pretraining, PPO fine-tuning, and
# evaluation of expert / pretrained / fine-tuned on the demo and training families, 50 episodes
# each. The same scenario definitions, demonstrations (1,000 episodes per demo family) and
# fine-tuning recipe as the default run, on smaller budgets:
# - pretraining: 5 epochs of one cosine cycle at batch 64 and lr 1e-3 (the default: 14 epochs
#   at batch 256 and 2e-3), at one thread with no thread tuner, so the run is bit-reproducible.
#   At batch 256, 5 epochs leave `stop-and-go` unfitted (52 %, 50 episodes); at batch 64 the
#   same epochs make 4x the updates (validation top-1 0.91, `stop-and-go` 94 %).
#   6 epochs fit `stop-and-go` (98 %) but wait behind `oncoming`'s platoon (48 %, over 30);
#   batch 48 fits it (98 %, `oncoming` 18) but fine-tunes worse (`clear` 94, `abort` 88 after
#   38,400 plans; validation `clear` 58, `abort` 86 at 25,600).
#   Batch 56 fits it (98 %) and passes `oncoming` too (46 %).
# - fine-tuning: 25,600 plans (the default: 96,000). From this planner the default recipe
#   repaired `oncoming` and `abort` by 25,600 (validation 98 / 100 %) and no later validation
#   to 64,000 scored higher, so a longer run ends with the same best.pt at more cost. With
#   fine-tuning seed 1, 25,600 plans give `oncoming` 92 % (38,400: 94). The whole quickstart at
#   seed 1 (other filter, pretraining and PPO draws) repairs later: `oncoming` 14 %, `abort` 0 at
#   25,600 plans, 100 / 100 at 64,000, projected at about 4 more minutes on a normal day.
#   At seed 2 neither budget repairs `abort` (validation 0 at 25,600, 14 at 64,000), and its
#   imitation planner passes `oncoming` at 50 %: more plans alone would not meet the targets.
# Its results and wall time, from a fresh clone (seed 0): docs/results.md, "The quickstart".
# Everything lands in `out`; running the command again resumes.
out: runs/quickstart
collect:
  families: [clear, parked, stop-and-go]
pretrain:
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
    total_frames: 25600
eval:
  episodes: 50
  # held-out families (abort-hard, oncoming-hard) are left to evaluate.py: they would add a third
  families: [clear, parked, stop-and-go, oncoming, abort]
