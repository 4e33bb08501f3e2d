"""Whole-stage speed: closed-loop evaluation, a pretraining epoch of the default config, and
each stage's slowdown beside one busy core (scripts/bench.py sections evaluate, epoch and
contention).

Random weights and synthetic demonstrations suffice here too: what a stage costs does not depend
on what was learned, except in evaluation, where a planner that crashes early runs shorter
episodes (more resets per plan); pass a checkpoint to time a trained one.
"""

from __future__ import annotations

import functools
import math
import multiprocessing as mp
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import torch

from envs import FAMILIES
from envs.rollout import evaluate_episodes
from rl_bridge.benchmark import (
    bench_finetune,
    random_planner,
    synthetic_demos,
    write_random_init,
)
from rl_bridge.evaluate import CheckpointPlanner
from rl_bridge.optim import adamw
from rl_bridge.policy import PlannerConfig
from rl_bridge.report import read_scalars
from rl_bridge.train.augment import swap_ego_motion
from rl_bridge.train.pretrain import PretrainConfig, pretrain
from rl_bridge.train.threads import ThreadTuner

PLAN_S = 0.5  # [s] simulated per plan: 5 control steps of 0.1 s (PlanEnv's default)
DEFAULT_FRAMES = 170_000  # frames of the default demonstrations (configs/collect.yaml, kept)


def bench_evaluate(
    episodes: int = 200, workers: int = 2, checkpoint: str | None = None
) -> dict[str, float]:
    """Plans/s of a closed-loop evaluation on every family (``episodes`` each), worker start-up
    and checkpoint loading included: what ``scripts/evaluate.py`` pays. 200 episodes, as every
    sweep evaluates; at 40, the workers' start-up (6.5-11 s of imports each) was, by
    estimate, a sixth to a fifth of runs of 42-64 s."""
    with tempfile.TemporaryDirectory() as tmp:
        path = checkpoint or str(write_random_init(Path(tmp), PlannerConfig()))
        start = time.perf_counter()
        metrics = evaluate_episodes(
            functools.partial(CheckpointPlanner, path), FAMILIES, episodes, workers=workers
        )
        elapsed = time.perf_counter() - start
    plans = sum(math.ceil(m.duration / PLAN_S - 1e-6) for m in metrics)
    return {
        "plans_per_s": plans / elapsed,
        "plans": plans,
        "episodes": len(metrics),
        "wall_s": elapsed,
        "trained_planner": checkpoint is not None,
    }


def bench_epoch(frames: int = DEFAULT_FRAMES) -> dict[str, float]:
    """Seconds of one pretraining epoch of the default config (its updates, validation and
    checkpoints) on a dataset of the default size, and the default run's total projected from
    it: set-up (loading, anchors) + epochs x the epoch."""
    defaults = PretrainConfig()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        synthetic_demos(root / "demos", frames)
        cfg = replace(
            defaults,
            data=str(root / "demos"),
            out=str(root / "run"),
            optim=replace(defaults.optim, epochs=1, t0=1),
        )
        start = time.perf_counter()
        pretrain(cfg)
        wall = time.perf_counter() - start
        epoch_s = float(read_scalars(root / "run" / "tensorboard")["train/elapsed_s"][1][0])
    setup = wall - epoch_s
    return {
        "s_per_epoch": epoch_s,
        "setup_s": setup,
        "total_s": setup + defaults.optim.epochs * epoch_s,
        "epochs": defaults.optim.epochs,
        "frames": frames,
    }


def _spin() -> None:
    while True:
        pass


@contextmanager
def busy_core() -> Iterator[None]:
    """Another process keeps one core busy (a pure-Python loop) while the block runs."""
    proc = mp.get_context("spawn").Process(target=_spin, daemon=True)
    proc.start()
    time.sleep(1.0)  # let it start spinning
    try:
        yield
    finally:
        proc.terminate()
        proc.join()


def _pretrain_updates(updates: int = 40, frames: int = 8_192) -> Callable[[], float]:
    """A timer of imitation updates of the default config at its batch and threads, chosen by
    the ThreadTuner as in pretraining (the work of an epoch); returns seconds per update, over
    the ``updates`` less the tuner's first probe."""
    cfg = PretrainConfig()
    warmup = ThreadTuner(cfg.threads, cfg.adapt_threads).probe_calls
    planner = random_planner(cfg.planner).train()
    optimizer = adamw(planner.parameters(), cfg.optim.lr, cfg.optim.weight_decay)
    gen = torch.Generator().manual_seed(0)
    batch = cfg.optim.batch_size
    obs = torch.randn(frames, cfg.planner.net.n_tokens, cfg.planner.net.n_features, generator=gen)
    plans = torch.randn(frames, 21, generator=gen)

    def run() -> float:
        threads = torch.get_num_threads()
        tuner = ThreadTuner(cfg.threads, cfg.adapt_threads)
        try:
            start = time.perf_counter()
            for i in range(updates):
                with tuner.timed():
                    rows = torch.randint(frames, (batch,), generator=gen)
                    x = swap_ego_motion(obs[rows], cfg.ego_motion_swap, gen)
                    loss = planner.il_loss(x, plans[rows], normalized=True)["loss"]
                    optimizer.zero_grad(set_to_none=True)
                    loss.backward()
                    optimizer.step()
                if i == warmup - 1:  # the tuner's first choice, as pretraining makes it
                    start = time.perf_counter()
            return (time.perf_counter() - start) / (updates - warmup)
        finally:
            torch.set_num_threads(threads)

    return run


def bench_contention(finetune_config: str = "configs/finetune.yaml") -> dict[str, float]:
    """Each stage alone, then beside a busy loop on one core: the slowdown ratios (busy / alone).

    On 2 cores the other process takes half the CPU, so 2x is the fair limit; OpenMP threads
    that spin at barriers made it 3-10x (rl_bridge/train/threads.py).
    Pretraining: its updates at the default threads; fine-tuning: seconds per PPO iteration
    (collection + learner) of ``finetune_config``.
    """
    updates = _pretrain_updates()
    pretrain_alone = updates()
    with busy_core():
        pretrain_busy = updates()

    def iteration_s() -> float:
        out = bench_finetune(finetune_config, iterations=4)
        return out["collect_s_per_iter"] + out["learn_s_per_iter"]

    finetune_alone = iteration_s()
    with busy_core():
        finetune_busy = iteration_s()
    return {
        "pretrain_update_s": pretrain_alone,
        "pretrain_update_busy_s": pretrain_busy,
        "pretrain_slowdown": pretrain_busy / pretrain_alone,
        "finetune_iter_s": finetune_alone,
        "finetune_iter_busy_s": finetune_busy,
        "finetune_slowdown": finetune_busy / finetune_alone,
    }
