# The default PPO fine-tuning run from the default pretrained checkpoint. The recipe: 2 PPO
# epochs of 10 minibatches of 64 plans per 640 collected, the last 5 of 20 bridge steps tuned,
# 96,000 plans, one thread per process with no thread tuner (a run's result depends on its
# config alone). The mixture trains the two behaviours no demonstration shows (oncoming, and
# the abort from every stage of a pull-out: abort-wide; 0.35 each) beside the demo families
# (stop-and-go 0.2: at 0.06 one seed unlearnt it), the anchor is sampled at temperature 2 and
# the actor learns at 1e-4: chosen on validation seeds and measured over 3 seeds
# (docs/training.md, "How the fine-tuning recipe was chosen"; docs/results.md).
init: runs/pretrain/checkpoints/best.pt
out: runs/finetune
seed: 0
threads: 1            # learner and collector workers; the learner runs its loss's 2 branches on 2 threads
adapt_threads: false  # so a run's result depends on its config alone, not on the machine's load
actor:
  finetune_steps: 5   # the last 5 of 20 bridge steps; a frozen pretrained copy runs the rest
  anchor_temperature: 2.0
env:
  families: [oncoming, abort-wide, clear, parked, stop-and-go]
  weights: [0.35, 0.35, 0.05, 0.05, 0.2]
collector:
  workers: 2
  frames_per_batch: 640
  total_frames: 96000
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
  # abort is validated (it is abort-wide's parallel start) but, not trained on, never picks
  # best.pt; the held-out ones: evaluate.py
  families: [oncoming, abort, clear, parked, stop-and-go]
