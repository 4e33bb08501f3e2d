# Expert demonstrations for the default pretraining run (in-distribution families only).
out: runs/demos
families: [clear, parked]
episodes: 1200
seed_start: 0
workers: 2
filter:
  enabled: true
  keep_fraction: 0.14
