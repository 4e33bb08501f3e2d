# The data ablation (issue 37): which demonstrated behaviour transfers. The default pipeline
# against the same pipeline whose demonstrations show the wait the default ones never do:
# `clear` as it was before issue 35 (configs/scenarios/waits/clear-waits.yaml: the first oncoming
# vehicle meets the ego after 6-25 s, and the expert waits behind its lead for it), with
# `parked` and `stop-and-go` as they are. Issue 13 measured, on the first benchmark, that a
# demonstrated wait for one vehicle transfers to a platoon (`oncoming`); whether anything
# transfers to an abort is the question. Each imitation planner is evaluated on every family,
# then fine-tuned with the default recipe (the IL term on its own demonstrations).
# The stages live with the baselines sweep's, so `default-demos` is its `bridge` run; only the
# waits' collection, imitation and fine-tuning are new: about 4 + 14 + 10 min per seed alone,
# and 2.5 min per evaluation. Run it in the background; re-run to resume.
out: runs/sweeps/demonstrations
stages: runs/sweeps/baselines/stages
pipeline: null  # the defaults
variants:
  default-demos: []
  waits-demos: ["collect.families=[configs/scenarios/waits/clear-waits.yaml, parked, stop-and-go]"]
seeds: [0, 1, 2]
eval:
  episodes: 200
  families: [clear, parked, stop-and-go, abort, oncoming, abort-hard, oncoming-hard]
