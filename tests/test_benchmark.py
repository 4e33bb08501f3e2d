"""bench.py finetune: the split of a PPO iteration, from real iterations of the fine-tuning loop."""

from __future__ import annotations

from rl_bridge.benchmark import bench_finetune


def test_finetune_bench_times_collection_and_learning():
    out = bench_finetune("configs/tiny/finetune.yaml", iterations=2)
    assert out["plans_per_iter"] == 32  # the tiny config's frames_per_batch
    assert set(out) == {"collect_s_per_iter", "learn_s_per_iter", "plans_per_iter"}
    assert out["collect_s_per_iter"] > 0 and out["learn_s_per_iter"] > 0
