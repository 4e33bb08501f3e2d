# The main job on a laptop CPU: expert demos, imitation pretraining, PPO fine-tuning, and
# evaluation of expert / pretrained / fine-tuned on the demo and training families, 50 episodes
# each. The same scenario definitions, pretraining and fine-tuning recipe as the default run, on
# smaller budgets: 300 demonstration episodes per demo family (not 1,000), one cosine cycle of 15
# pretraining epochs (the default: 14), 51,200 fine-tuning plans (not 96,000) on 2 threads with
# the thread tuner (the default: 1 thread, no tuner; a user may run it beside other work). 13.4 min
# alone with set-up (2026-12-22). Its imitation planner fails `oncoming` and `abort`, which no
# demonstration shows; it fits `clear` and `parked` but not always `stop-and-go` (86-96 %), and
# its fine-tuning does not repair them yet (docs/results.md, "The quickstart").
# Everything lands in `out`; running the command again resumes.
out: runs/quickstart
collect:
  families: [clear, parked, stop-and-go]
  episodes: 300
pretrain:
  threads: 2          # each stage runs alone here, so it may use both cores
  optim:
    epochs: 15
    t0: 15
dagger:
  rounds: 0           # off, as in the default pipeline (README, "The pipeline")
finetune:
  threads: 2
  adapt_threads: true  # a user may run it beside other work (docs/speed.md)
  collector:
    frames_per_batch: 640
    total_frames: 51200
eval:
  episodes: 50
  # held-out families (abort-hard, oncoming-hard) are left to evaluate.py: they would add a third
  families: [clear, parked, stop-and-go, oncoming, abort]
