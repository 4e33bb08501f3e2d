# Fine-tuning recipes measured against issue 35's targets before one becomes the default (its
# records: docs/ledger/recipe; docs/results.md, "Candidate fine-tuning recipes"). Changing the
# default re-runs the fine-tuning rows of every sweep, so a candidate runs here first, from the
# default demonstrations and imitation planners (the stages live with the baselines sweep's, so
# each seed's collection and pretraining are shared with its `bridge` run).
# - one-thread-96k: the learner and collector workers at one thread with no thread tuner, so a
#   stage key means one result (two runs bit-identical, docs/results.md), and 96,000 plans:
#   seed 0's imitation planner was repaired at about 77,000 in a run at 128,000.
# - one-thread-96k-sg20: the same with stop-and-go at 0.2 of the mixture (oncoming and abort
#   0.35 each, clear and parked 0.05), since one-thread-96k's seed 0 lost `stop-and-go` to
#   pull-outs from a standing column.
# - one-thread-96k-sg20-wide: sg20 with `abort` replaced by abort-wide (the ego's start
#   spread over pull-outs of 1.5-3.5 m and headings of 0-0.1 rad), since sg20's planners fail
#   abort-hard by its start heading, which `abort` never shows.
# - one-epoch-lr2e-4: the default with one PPO epoch per collected batch (10 minibatches of 64,
#   not 2 x 10) at twice the actor's learning rate, so a plan moves the actor by about as much:
#   half the learner's time (issue 36). Run with ATEN_CPU_CAPABILITY=avx2 (the records' kernels);
#   on the same planners the default recipe was as good or better, so it is not the default
#   (docs/results.md, "One PPO epoch per batch").
# Each seed costs about 17 min of fine-tuning alone (971-1,000 s: 150 iterations of 4.6 s and 8
# validations of 36 s) and two evaluations (86-95 s imitation, 163-170 s fine-tuned, alone), once
# its collection and pretraining exist. Run it in the background; re-run to resume.
out: runs/sweeps/recipe
stages: runs/sweeps/baselines/stages
pipeline: null  # the defaults
overrides: [finetune.threads=1, finetune.adapt_threads=false, finetune.collector.total_frames=96000]
variants:
  one-thread-96k: ["finetune.env.families=[oncoming, abort, clear, parked, stop-and-go]",
                   "finetune.env.weights=[0.4, 0.4, 0.07, 0.07, 0.06]"]
  one-thread-96k-sg20: ["finetune.env.families=[oncoming, abort, clear, parked, stop-and-go]",
                        "finetune.env.weights=[0.35, 0.35, 0.05, 0.05, 0.2]"]
  one-thread-96k-sg20-wide: []  # the default since 2026-12-22
  one-epoch-lr2e-4: [finetune.optim.epochs=1, finetune.optim.lr_actor=2.0e-4]
seeds: [0, 1, 2]
eval:
  episodes: 200
  families: [clear, parked, stop-and-go, abort, oncoming, abort-hard, oncoming-hard]
