# The default PPO fine-tuning run from the default pretrained checkpoint. The recipe: 2 PPO
# epochs of 10 minibatches of 64 plans per 640 collected, the last 5 of 20 bridge steps tuned,
# and the learner on both cores while the collector workers wait. The mixture trains the two
# behaviours no demonstration shows (oncoming, abort: 0.4 each) beside the demo families, the
# anchor is sampled at temperature 2 and the actor learns at 1e-4: chosen on validation seeds
# (docs/training.md, "How the fine-tuning recipe was chosen"): at temperature 1 and 3e-5 a well-fitted
# imitation planner never found the abort in 51,000 plans.
init: runs/pretrain/checkpoints/best.pt
out: runs/finetune
seed: 0
threads: 2            # the learner drops to 1 while that is faster (adapt_threads: another job on the CPU)
actor:
  finetune_steps: 5   # the last 5 of 20 bridge steps; a frozen pretrained copy runs the rest
  anchor_temperature: 2.0
env:
  families: [oncoming, abort, clear, parked, stop-and-go]
  weights: [0.4, 0.4, 0.07, 0.07, 0.06]
collector:
  workers: 2
  frames_per_batch: 640
  total_frames: 64000
loss:
  il_coef: 0.3        # the imitation regulariser's weight (docs/history.md: 0.3 against 0.1)
optim:
  lr_actor: 1.0e-4
  epochs: 2
  minibatch: 64
  demo_batch: 32
  target_kl: null
eval:
  every: 20
  episodes: 50
  families: [oncoming, abort, clear, parked, stop-and-go]  # the held-out ones: evaluate.py
