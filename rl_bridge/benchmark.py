"""Planner latency and throughput on CPU, for scripts/bench.py's `planner` section.

Random weights and anchors suffice: the cost of a plan does not depend on what was learned.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch

from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.trajectory import PLAN_DIM, Normalizer


def _median_seconds(fn: Callable[[], object], repeats: int, warmup: int) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _observations(cfg: PlannerConfig, batch: int, generator: torch.Generator) -> torch.Tensor:
    obs = torch.randn(batch, cfg.net.n_tokens, cfg.net.n_features, generator=generator)
    obs[..., 0] = (torch.rand(batch, cfg.net.n_tokens, generator=generator) < 0.7).float()
    return obs


def bench_planner(
    cfg: PlannerConfig | None = None, batch: int = 64, repeats: int = 30, warmup: int = 5
) -> dict[str, float]:
    """Median plan latency at batch 1, plans/s at `batch`, and the encoder's share of a plan.

    One torch thread, as in every process of a collection run (two threads on the loaded 2-core
    machine were 100x slower). `encoder_share` is the time of `encode` plus the classifier over
    the time of a whole plan, both at batch 1: the part that does not repeat per bridge step.
    """
    cfg = cfg or PlannerConfig()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        gen = torch.Generator().manual_seed(0)
        anchors = torch.randn(cfg.n_anchors, PLAN_DIM, generator=gen)
        planner = BridgePlanner(cfg, anchors, Normalizer.identity()).eval()
        obs1, obs_b = _observations(cfg, 1, gen), _observations(cfg, batch, gen)
        with torch.inference_mode():
            plan1 = _median_seconds(lambda: planner.plan(obs1), repeats, warmup)
            plan_b = _median_seconds(lambda: planner.plan(obs_b), max(3, repeats // 3), warmup)
            encode1 = _median_seconds(
                lambda: planner.anchor_logits(planner.encode(obs1)), repeats, warmup
            )
    finally:
        torch.set_num_threads(threads)
    return {
        "batch1_ms": 1e3 * plan1,
        "batch64_plans_per_s": batch / plan_b,
        "encoder_share": encode1 / plan1,
    }
