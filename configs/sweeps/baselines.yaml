# The baselines sweep (issue 37; its records: docs/ledger/baselines): the default pipeline
# (configs/collect.yaml, pretrain.yaml, finetune.yaml: 1,000 demonstration episodes of each of
# clear, parked and stop-and-go, 14 pretraining epochs, 96,000 fine-tuning plans), 4 fine-tuning
# variants x 3 seeds, every planner evaluated on 200 episodes of every family. Each seed's
# demonstrations and imitation planner are shared by the two bridge variants; the Gaussian ones
# use the same demonstrations (BC, IL term) but no pretraining, and gaussian-bc's
# behaviour-cloned start (checkpoints/bc.pt) is evaluated as its own planner, "bc".
# Costs by the sweep's stage timers (docs/results.md): collection 230-235 s, a default
# pretraining 712 s alone, bridge fine-tuning 955-1,000 s alone (96,000 plans; 460-543 s at the
# first default's 64,000 on two threads), Gaussian 765 / 785 s on average (scratch / bc, 96,000
# plans), DAgger 923-1,145 s, a 7-family 200-episode evaluation 30-170 s; the whole grid 5.59 h
# by its report's cost line (2026-12-22). docs/history.md's baselines tables are this
# sweep on the first benchmark's defaults (about 4 h). `dagger` is the imitation-side answer:
# DAgger from each seed's imitation planner on the families fine-tuning trains on, the expert's
# waits and aborts kept (dagger.reactions), 3 rounds of 100 episodes per family, 4 epochs each;
# it stops after aggregation. Run it in the background; re-run to resume.
out: runs/sweeps/baselines
pipeline: null  # the defaults
variants:
  bridge: []  # the default recipe, loss.il_coef 0.3
  bridge-il0: [finetune.loss.il_coef=0.0]
  gaussian-scratch: [finetune.policy=gaussian, finetune.loss.il_coef=0.0]
  gaussian-bc: [finetune.policy=gaussian, finetune.gaussian.bc_epochs=5, finetune.loss.il_coef=1.0]
  dagger: [dagger.rounds=3, dagger.reactions=true, dagger.episodes=100,
           "dagger.families=[oncoming, abort, clear, parked, stop-and-go]"]
imitation_only: [dagger]
seeds: [0, 1, 2]
eval:
  episodes: 200
  families: [clear, parked, stop-and-go, abort, oncoming, abort-hard, oncoming-hard]
