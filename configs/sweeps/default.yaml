# The default pipeline over 3 seeds, the README's top table: configs/collect.yaml, pretrain.yaml
# and finetune.yaml as they are (1,000 demonstration episodes of each demo family, 14 pretraining
# epochs, 96,000 fine-tuning plans), each seed's imitation and fine-tuned planners evaluated on
# 200 episodes of every family. One seed costs about 38 min here alone (the recipe sweep's stage
# timers): collection 2.6 min, pretraining 13-14 min, fine-tuning 955-1,000 s (96,000 plans and
# 8 validations), and two evaluations (86-95 s imitation, 163-170 s fine-tuned). The stages
# live with the baselines sweep's, whose `bridge` runs are these. Run it in the
# background, one seed at a time if need be
# ("seeds=[1]"); the ledger keeps each finished run, so a later session restores it:
#   python scripts/sweep.py --config configs/sweeps/default.yaml ledger=docs/ledger/default
#   python scripts/report.py --sweep runs/sweeps/default
out: runs/sweeps/default
stages: runs/sweeps/baselines/stages
pipeline: null  # the defaults
variants:
  default: []
seeds: [0, 1, 2]
eval:
  episodes: 200
  families: [clear, parked, stop-and-go, abort, oncoming, abort-hard, oncoming-hard]
