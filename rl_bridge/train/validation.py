"""Evaluation during fine-tuning, which chooses ``best.pt``.

It is deterministic, on validation seeds (disjoint from evaluate.py's evaluation seeds, so
choosing best.pt does not bias the final evaluation), and loads the checkpoint just written, so
it measures the same weights and procedure as ``scripts/evaluate.py --checkpoint``. It always
runs on the CPU, whatever the learner's device.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

from torchrl.record.loggers import TensorboardLogger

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
