"""bench.py finetune and pretrain: the split of a PPO iteration, from real iterations of the
fine-tuning loop, and the imitation update of every ablation variant."""

from __future__ import annotations

from pathlib import Path

from rl_bridge.benchmark import PRETRAIN_VARIANTS, bench_finetune, bench_pretrain
from rl_bridge.config import load_config
from rl_bridge.sweep import SweepConfig


def test_finetune_bench_times_collection_and_learning():
    out = bench_finetune("configs/tiny/finetune.yaml", iterations=2)
    assert out["plans_per_iter"] == 32  # the tiny config's frames_per_batch
    assert set(out) == {"collect_s_per_iter", "learn_s_per_iter", "plans_per_iter"}
    assert out["collect_s_per_iter"] > 0 and out["learn_s_per_iter"] > 0


def test_pretrain_bench_times_every_variant_against_the_default():
    out = bench_pretrain(batch=8, rounds=2, warmup=1)
    names = list(PRETRAIN_VARIANTS)
    assert set(out) == {f"{n}_{k}" for n in names for k in ("ms", "vs_default")} | {"batch"}
    assert all(out[f"{n}_ms"] > 0 for n in names) and out[f"{names[0]}_vs_default"] == 1.0


def test_pretrain_bench_variants_are_the_ablation_sweeps():
    sweep = load_config(SweepConfig, Path("configs/sweeps/ablations.yaml"), [])
    planner_only = {
        tuple(sorted(o.removeprefix("pretrain.planner.") for o in overrides))
        for overrides in sweep.variants.values()
        if all(o.startswith("pretrain.planner.") for o in overrides)
    }
    assert PRETRAIN_VARIANTS[next(iter(PRETRAIN_VARIANTS))] == []  # the default comes first
    for overrides in PRETRAIN_VARIANTS.values():
        assert tuple(sorted(overrides)) in planner_only
