# The paper's ablations in closed loop (docs/ablations.md; paper Tab. 3 and App. D): the
# default pipeline with one planner choice changed per variant, 3 seeds, every planner evaluated
# on 200 episodes per family.
# - plan space: geometric path + target speed (default) vs temporal waypoints (10 every 0.25 s);
# - generator: the diffusion bridge from the anchor (default) vs full diffusion from N(0, I) and
#   DiffusionDrive's truncated diffusion from the noised anchor, both on the VP schedule of Song
#   et al. (beta 0.1 -> 20, so that t = 1 is N(0, I)), truncated at t = 0.05 (50 of 1000 steps);
# - K anchors: 20, 60 (default), 120;
# - the default planner driven with the classifier's 2nd, 3rd and 4th most likely anchor.
# Only `bridge` and `full-geometric` are fine-tuned (the DPPO-style comparison: PPO on a plain
# diffusion policy at the default budget); the rest stop after imitation.
# truncated diffusion is also run truncated at t = 0.5 (issue 37: on the first benchmark it tied
# the bridge where the paper puts it 17 points behind).
# The stages live with the baselines sweep's, so its `bridge` runs (the default: collection,
# imitation and fine-tuning per seed) serve `bridge` here, and each seed's demonstrations serve
# every variant.
# Cost on 2 cores, on the first benchmark (5 families evaluated), over its 3 seeds: imitation
# 6-35 min per variant (more with more anchors), fine-tuning 14-28 min (bridge) and 21-30 min
# (full diffusion), evaluations 1.7-4.6 min: 3.2-4.1 h per seed, 10.9 h in all, resumable;
# only=[variants] runs it in parts. On this benchmark (7 families), all 36 runs: 11.59 h by the
# report's cost line, with about 20 min of a stopped process in it (pretraining 6-23 min per
# variant; full diffusion's fine-tuning 21-22 min per seed on a day 2.2x slower than others:
# docs/ablations.md).
# ledger=docs/ledger/ablations records each finished run, and restores it from a clean clone
# (the first benchmark's records: docs/ledger/first-benchmark-ablations, stale on this one).
out: runs/sweeps/ablations
stages: runs/sweeps/baselines/stages
pipeline: null  # the defaults
variants:
  bridge: []
  bridge-anchor2: [eval.anchor_rank=2]
  bridge-anchor3: [eval.anchor_rank=3]
  bridge-anchor4: [eval.anchor_rank=4]
  bridge-temporal: [pretrain.planner.plan_space=temporal]
  full-geometric: [pretrain.planner.generator=full, pretrain.planner.beta_d=19.9]
  full-temporal: [pretrain.planner.generator=full, pretrain.planner.beta_d=19.9,
                  pretrain.planner.plan_space=temporal]
  truncated-geometric: [pretrain.planner.generator=truncated, pretrain.planner.beta_d=19.9]
  truncated-temporal: [pretrain.planner.generator=truncated, pretrain.planner.beta_d=19.9,
                       pretrain.planner.plan_space=temporal]
  truncated-geometric-t0.5: [pretrain.planner.generator=truncated, pretrain.planner.beta_d=19.9,
                             pretrain.planner.truncate_t=0.5]
  anchors20: [pretrain.planner.n_anchors=20]
  anchors120: [pretrain.planner.n_anchors=120]
imitation_only: [bridge-anchor2, bridge-anchor3, bridge-anchor4, bridge-temporal, full-temporal,
                 truncated-geometric, truncated-temporal, truncated-geometric-t0.5, anchors20,
                 anchors120]
seeds: [0, 1, 2]
eval:
  episodes: 200
  families: [clear, parked, stop-and-go, abort, oncoming, abort-hard, oncoming-hard]
