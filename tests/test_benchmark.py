"""bench.py finetune and pretrain: the split of a PPO iteration, from real iterations of the
fine-tuning loop, and the imitation update of every ablation variant."""

from __future__ import annotations

from rl_bridge.benchmark import PRETRAIN_VARIANTS, bench_finetune, bench_pretrain


def test_finetune_bench_times_collection_and_learning():
    out = bench_finetune("configs/tiny/finetune.yaml", iterations=2)
    assert out["plans_per_iter"] == 32  # the tiny config's frames_per_batch
    assert set(out) == {"collect_s_per_iter", "learn_s_per_iter", "plans_per_iter"}
    assert out["collect_s_per_iter"] > 0 and out["learn_s_per_iter"] > 0


def test_pretrain_bench_times_every_variant_against_the_default():
    out = bench_pretrain(batch=8, rounds=2, warmup=1)
    for name in PRETRAIN_VARIANTS:
        assert out[f"{name}_ms"] > 0
        assert out[f"{name}_vs_default"] == out[f"{name}_ms"] / out["bridge-K60_ms"]
    assert out["bridge-K60_vs_default"] == 1.0
