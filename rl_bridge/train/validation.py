"""Evaluation during fine-tuning, which chooses ``best.pt``.

It is deterministic, on validation seeds (disjoint from evaluate.py's evaluation seeds, so
choosing best.pt does not bias the final evaluation), and loads the checkpoint just written, so
it measures the same weights and procedure as ``scripts/evaluate.py --checkpoint``. It always
runs on the CPU, whatever the learner's device.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from torchrl.record.loggers import TensorboardLogger

from envs.errors import worker_errors
from envs.metrics import EpisodeMetrics
from envs.rollout import by_family, evaluation_tasks, in_family_order, run_share
from envs.rollout import evaluate as evaluate_families
from envs.scenario import family_name
from rl_bridge.config import param
from rl_bridge.evaluate import CheckpointPlanner

# Training-time evaluations choose best.pt, so they run on seeds of their own: the "eval" seeds of
# scripts/evaluate.py then measure the chosen checkpoint on episodes that played no part in it.
VALIDATION_SEEDS = "validation"
METRICS = ("success_rate", "driving_score", "collision_rate")


@dataclass
class EvalConfig:
    every: int = param(20, "PPO iterations between evaluations (and at the end)", ge=1)
    episodes: int = param(50, "evaluation episodes per family", ge=1)
    families: list[str] = param(
        ["oncoming", "abort", "clear", "parked", "stop-and-go"],
        "families evaluated during training (names or YAML paths; held-out ones are left to "
        "evaluate.py, and only training families choose best.pt)",
    )
    workers: int = param(2, "evaluation worker processes", ge=1)
    background: bool = param(
        True,
        "validate beside training, on worker processes of the lowest CPU priority that take "
        "the CPU the learner leaves idle (the same readings, later); false: training waits",
    )


def evaluate_checkpoint(
    path: Path, cfg: EvalConfig, control_steps: int
) -> dict[str, dict[str, float]]:
    """Metrics per family of the planner in the checkpoint at ``path``."""
    return evaluate_families(
        functools.partial(CheckpointPlanner, str(path)),
        cfg.families,
        cfg.episodes,
        seed_stage=VALIDATION_SEEDS,
        workers=cfg.workers,
        control_steps=control_steps,
    )


def _lowest_priority() -> None:
    """Pool initializer: a validation takes only the CPU that training leaves idle."""
    if hasattr(os, "nice"):
        os.nice(19)


def _validation_share(
    path: str, cfg: EvalConfig, control_steps: int, share: int
) -> list[EpisodeMetrics]:
    tasks = evaluation_tasks(cfg.families, cfg.episodes, VALIDATION_SEEDS, 0, video=False)
    planner = functools.partial(CheckpointPlanner, path)
    return run_share(planner, control_steps, tasks, share, cfg.workers)


class BackgroundValidator:
    """Validations that run while training goes on. At one learner thread the update keeps
    the second core partly idle, and a validation in the training process stopped training
    for a fifth of a default run's time. Here ``workers`` processes, started once and at the
    lowest CPU priority, each run a fixed share of a validation's episodes on a snapshot of the
    checkpoint; one validation runs at a time. Its readings are those of ``evaluate_checkpoint``
    (the same deterministic episodes, whichever process runs each), only later."""

    def __init__(self, cfg: EvalConfig, control_steps: int, snapshot: Path) -> None:
        self.cfg, self.control_steps, self.snapshot = cfg, control_steps, snapshot
        self._pool: ProcessPoolExecutor | None = None
        self._parts: list[Future] = []

    @property
    def started(self) -> bool:
        return self._pool is not None

    def submit(self) -> None:
        """Validate ``snapshot`` (written by the caller; left alone until ``result``)."""
        assert not self._parts, "one validation at a time: take the last one's result first"
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.cfg.workers, mp.get_context("spawn"), initializer=_lowest_priority
            )
        self._parts = [
            self._pool.submit(
                _validation_share, str(self.snapshot), self.cfg, self.control_steps, share
            )
            for share in range(self.cfg.workers)
        ]

    def ready(self) -> bool:
        return bool(self._parts) and all(part.done() for part in self._parts)

    def result(self) -> dict[str, dict[str, float]]:
        """The pending validation's metrics per family; waits for them. A worker's error (a
        killed worker too) raises a WorkerError."""
        with worker_errors("a validation worker"):
            episodes = [m for part in self._parts for m in part.result()]
        self._parts = []
        return by_family(in_family_order(episodes, self.cfg.families), self.cfg.families)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None


def draw_as_a_validation_here(path: Path) -> None:
    """Draw from this process's torch generator what a validation in this process draws:
    building its planner initialises modules, whose weights the checkpoint's then replace.
    Validations beside training draw the same, so that a fine-tuning config means one result
    (every run recorded before 2026-12-25 validated in the training process)."""
    CheckpointPlanner(str(path))


def selection_score(results: dict[str, dict[str, float]], train_families: list[str]) -> float:
    """Mean evaluation success over the training families, which picks ``best.pt``.

    Other evaluated families (held-out ones: oncoming-hard) are logged but never choose it,
    so their numbers stay a test of generalisation.
    """
    names = [family_name(f) for f in train_families]
    picked = [results[f]["success_rate"] for f in names if f in results]
    return sum(picked) / len(picked)


def log_evaluation(
    logger: TensorboardLogger, results: dict[str, dict[str, float]], score: float, step: int
) -> None:
    for fam, r in results.items():
        for metric in METRICS:
            logger.log_scalar(f"eval/{metric}_{fam}", r[metric], step)
    logger.log_scalar("eval/mean_success", score, step)


def summary(results: dict[str, dict[str, float]]) -> str:
    return ", ".join(f"{f} {r['success_rate']:.2f}" for f, r in results.items())
