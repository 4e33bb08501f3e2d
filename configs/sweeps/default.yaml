# The default pipeline over 3 seeds, the README's top table: configs/collect.yaml, pretrain.yaml
# and finetune.yaml as they are (1,000 demonstration episodes of each demo family, 14 pretraining
# epochs, 64,000 fine-tuning plans), each seed's imitation and fine-tuned planners evaluated on
# 200 episodes of every family. One seed costs about 35 min here alone, from stage timings not
# taken in one sweep: collection about 4 min, pretraining 820 s (bench.py pretrain, projected),
# fine-tuning 8 min 53 s (64,000 plans and 5 validations, one run alone), and two evaluations of
# at most 140 s (7 families x 200 episodes of a fine-tuned planner, alone). Run it in the
# background, one seed at a time if need be
# ("seeds=[1]"); the ledger keeps each finished run, so a later session restores it:
#   python scripts/sweep.py --config configs/sweeps/default.yaml ledger=docs/ledger/default
#   python scripts/report.py --sweep runs/sweeps/default
out: runs/sweeps/default
pipeline: null  # the defaults
variants:
  default: []
seeds: [0, 1, 2]
eval:
  episodes: 200
  families: [clear, parked, stop-and-go, abort, oncoming, abort-hard, oncoming-hard]
