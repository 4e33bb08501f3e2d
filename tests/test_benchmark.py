"""bench.py sections: the split of a PPO iteration, from real iterations of the fine-tuning loop,
the imitation update of every ablation variant, a real pretraining epoch, evaluation plans/s."""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

import pytest

from envs import FAMILIES
from rl_bridge.benchmark import PRETRAIN_VARIANTS, bench_finetune, bench_pretrain
from rl_bridge.benchmark_stages import bench_epoch, bench_evaluate, busy_core
from rl_bridge.config import load_config
from rl_bridge.sweep import SweepConfig
from rl_bridge.train.pretrain import PretrainOptimConfig


def test_finetune_bench_times_collection_and_learning():
    out = bench_finetune("configs/tiny/finetune.yaml", iterations=2)
    assert out["plans_per_iter"] == 32  # the tiny config's frames_per_batch
    assert set(out) == {"collect_s_per_iter", "learn_s_per_iter", "plans_per_iter", "plans_per_s"}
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


def test_evaluate_bench_counts_the_plans_of_every_family():
    out = bench_evaluate(episodes=1, workers=1)
    assert out["episodes"] == len(FAMILIES) and not out["trained_planner"]
    assert out["plans"] >= len(FAMILIES) and out["plans_per_s"] > 0


def test_epoch_bench_times_a_real_epoch_and_projects_the_default_run():
    out = bench_epoch(frames=1_200)
    assert out["frames"] == 1_200 and out["epochs"] == PretrainOptimConfig().epochs
    assert out["s_per_epoch"] > 0 and out["setup_s"] > 0
    assert out["total_s"] == pytest.approx(out["setup_s"] + out["epochs"] * out["s_per_epoch"])


def test_busy_core_runs_a_process_only_inside_the_block():
    before = set(mp.active_children())
    with busy_core():
        (spinner,) = set(mp.active_children()) - before
        assert spinner.is_alive()
    assert not spinner.is_alive()
