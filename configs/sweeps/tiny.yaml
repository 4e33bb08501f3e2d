# A sweep of seconds (tests): the tiny pipeline, 2 fine-tuning variants x 2 seeds. Both variants
# share each seed's demonstrations and pretraining; only fine-tuning differs.
out: runs/sweeps/tiny
pipeline: configs/tiny/quickstart.yaml
overrides:  # one process per stage where that is an option: process start-up dominates here
  - dagger.rounds=0
  - collect.workers=1
  - finetune.eval.workers=1
variants:
  il1: [finetune.loss.il_coef=1.0]
  il0: [finetune.loss.il_coef=0.0]
seeds: [0, 1]
eval:
  episodes: 2
  families: [clear, oncoming]
  workers: 1
