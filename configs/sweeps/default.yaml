# The default pipeline over 3 seeds, the README's top table: configs/collect.yaml, pretrain.yaml
# and finetune.yaml as they are (1,000 demonstration episodes of each demo family, 14 pretraining
# epochs, 64,000 fine-tuning plans), each seed's imitation and fine-tuned planners evaluated on
# 200 episodes of every family. One seed should cost about an hour here (estimated: collection
# 3.5 min, pretraining 15, fine-tuning 20-25 with its validations, two evaluations of 2-5). Run
# it in the background, one seed at a time if need be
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
