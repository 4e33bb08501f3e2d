# Expert demonstrations for the default pretraining run: the in-distribution families only, 1,000
# episodes each (2 min 9 s on 2 workers here; 160,448 frames kept of 217,275).
out: runs/demos
families: [clear, parked, stop-and-go]
episodes: 1000
seed_start: 0
workers: 2
filter:
  enabled: true
  keep_fraction: 0.14
