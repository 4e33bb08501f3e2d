# Expert demonstrations for the default pretraining run: the in-distribution families only, 1,000
# episodes each (3.5 min on 2 workers here). collect_demos.py prints, and meta.json keeps, the
# share of plans at which oncoming traffic changed the expert's decision: 0.0 % for each.
out: runs/demos
families: [clear, parked, stop-and-go]
episodes: 1000
seed_start: 0
workers: 2
filter:
  enabled: true
  keep_fraction: 0.14
