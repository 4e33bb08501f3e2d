"""Planner latency and throughput, and RL collection speed: scripts/bench.py sections.

Random weights and anchors suffice: the cost of a plan does not depend on what was learned.
"""

from __future__ import annotations

import functools
import gc
import statistics
import time
from collections.abc import Callable

import torch
from torchrl.collectors import MultiSyncCollector
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from rl_bridge.actor import ActorConfig, BridgeActor
from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.train.finetune import TrainEnvConfig, make_env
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


def bench_collect(
    frames: int = 1_200, workers: int = 2, policy_steps: int = 150
) -> dict[str, float]:
    """Collection speed with the stochastic actor: planning steps/s of a 2-worker collector
    (torchrl MultiSyncCollector, as fine-tuning runs it), control steps/s, and the share of a
    planning step spent in the policy (timed in one process: actor call vs PlanEnv step).
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cfg = PlannerConfig()
        gen = torch.Generator().manual_seed(0)
        anchors = torch.randn(cfg.n_anchors, PLAN_DIM, generator=gen) * 0.1
        path_mean = torch.tensor([5.0 * (i // 2 + 1) if i % 2 == 0 else 0.0 for i in range(20)])
        normalizer = Normalizer(torch.cat([path_mean, torch.tensor([15.0])]), torch.ones(PLAN_DIM))
        actor = BridgeActor(BridgePlanner(cfg, anchors, normalizer).eval(), ActorConfig())
        env_cfg = TrainEnvConfig()

        env = make_env(env_cfg, 0, 0, 1)
        td = env.reset()
        policy_s = env_s = 0.0
        with set_exploration_type(ExplorationType.RANDOM):
            for _ in range(policy_steps):
                start = time.perf_counter()
                td = actor(td)
                mid = time.perf_counter()
                td = env.step(td)
                env_s += time.perf_counter() - mid
                policy_s += mid - start
                td = step_mdp(td)
                if td.get("done").any():
                    td = env.reset()
        env.close()

        collector = MultiSyncCollector(
            [functools.partial(make_env, env_cfg, w, 0, workers) for w in range(workers)],
            actor,
            frames_per_batch=frames // 4,
            total_frames=frames,
            num_threads=1,
        )
        got, start = 0, None
        for i, batch in enumerate(collector):
            if i == 0:  # the first batch includes worker start-up
                start = time.perf_counter()
                continue
            got += batch.numel()
        elapsed = time.perf_counter() - start
        collector.shutdown()
        # torchrl 0.14's weight-sync scheme finalises by starting a queue thread, which hangs if it
        # is left to interpreter exit; free it while the interpreter still runs.
        del collector
        gc.collect()
    finally:
        torch.set_num_threads(threads)
    steps_per_s = got / elapsed
    return {
        "env_steps_per_s": steps_per_s,
        "control_steps_per_s": steps_per_s * env_cfg.control_steps,
        "policy_share": policy_s / (policy_s + env_s),
    }
