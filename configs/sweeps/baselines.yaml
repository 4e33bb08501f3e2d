# The baselines sweep (README "Results"): the default pipeline (configs/collect.yaml,
# pretrain.yaml, finetune.yaml: 1,000 demonstration episodes of each of clear, parked and
# stop-and-go, 14 pretraining epochs at lr 2e-3, 64,000 fine-tuning plans), 6 fine-tuning
# variants x 3 seeds, every run evaluated on 200 episodes per family. Each seed's demonstrations
# and imitation planner are shared by the four bridge variants; the Gaussian ones use the same
# demonstrations (BC, IL term) but not the planner.
# docs/history.md's baselines tables are this sweep on the first benchmark's defaults (clear and
# parked, lr 3e-4, 4 families evaluated): about 4 h of wall time here, timed alone (3 x (2 + 11.5)
# min of imitation, 9 x 15-16.5 min of bridge and 6 x 7-8 min of Gaussian fine-tuning, 24
# evaluations of 0.3-2 min). Not yet run on the current benchmark (issue 37), whose abort and
# abort-hard its eval.families below do not list yet; a default bridge fine-tuning (64,000
# plans) took 8 min 53 s alone. Run it in the background; re-run the same command to resume.
out: runs/sweeps/baselines
pipeline: null  # the defaults
variants:
  bridge-il1: [finetune.loss.il_coef=1.0]
  bridge-il0.3: [finetune.loss.il_coef=0.3]  # the default since stop-and-go (README)
  bridge-il0.1: [finetune.loss.il_coef=0.1]  # the default of the sweep's README tables
  bridge-il0: [finetune.loss.il_coef=0.0]
  gaussian-scratch: [finetune.policy=gaussian, finetune.loss.il_coef=0.0]
  gaussian-bc: [finetune.policy=gaussian, finetune.gaussian.bc_epochs=5, finetune.loss.il_coef=1.0]
seeds: [0, 1, 2]
eval:
  episodes: 200
  families: [clear, parked, stop-and-go, oncoming, oncoming-hard]
