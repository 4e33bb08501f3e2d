# The default PPO fine-tuning run from the default pretrained checkpoint (12.5-13.5 min on 2
# cores on the first benchmark; docs/history.md). The recipe: 2 PPO epochs of 20 minibatches of
# 64 plans per 640 collected, the last 5 of 20 bridge steps tuned, and the learner on both cores
# while the collector workers wait. The mixture trains the two behaviours no demonstration shows
# (oncoming, abort: 0.3 each) beside the demo families; it is not yet re-chosen on validation
# seeds for this benchmark (README "Results").
init: runs/pretrain/checkpoints/best.pt
out: runs/finetune
seed: 0
threads: 2            # the learner drops to 1 while that is faster (adapt_threads: another job on the CPU)
actor:
  finetune_steps: 5   # the last 5 of 20 bridge steps; a frozen pretrained copy runs the rest
env:
  families: [oncoming, abort, clear, parked, stop-and-go]
  weights: [0.3, 0.3, 0.13, 0.13, 0.14]
collector:
  workers: 2
  frames_per_batch: 640
  total_frames: 128000
loss:
  il_coef: 0.3        # the imitation regulariser's weight (docs/history.md: 0.3 against 0.1)
optim:
  lr_actor: 3.0e-5
  epochs: 2
  minibatch: 64
  demo_batch: 32
  target_kl: null
eval:
  every: 20
  episodes: 50
  families: [oncoming, abort, clear, parked, stop-and-go]  # the held-out ones: evaluate.py
