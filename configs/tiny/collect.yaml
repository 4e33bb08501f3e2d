# Seconds-long demonstration collection for tests and smoke runs.
out: runs/tiny/demos
families: [clear, parked]
episodes: 3
workers: 2
