"""Learning curves from a run's TensorBoard scalars: reading them, smoothing, one figure per run."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from rl_bridge.report.results import KIND_LABELS

# (panel title, tags); a tag ending in "*" stands for every tag with that prefix.
CURVE_PANELS = (
    ("episode return", ("train/episode_return",)),
    ("training success (fraction)", ("train/success", "train/success_*")),
    ("evaluation success [%]", ("eval/success_rate_*", "eval/mean_success")),
    ("IL loss", ("losses/loss_il",)),
    ("critic loss", ("losses/loss_critic",)),
    ("pretraining loss", ("losses/total", "losses/bridge_l1", "losses/anchor_ce")),
    ("validation loss", ("val/loss",)),
    ("validation ADE / FDE [m]", ("val/ade", "val/fde")),
    ("anchor accuracy (validation)", ("val/top1", "val/top3")),
)
SMOOTH_FROM = 30  # points: longer curves get a centred moving mean drawn over the faint raw line
SMOOTH_SHARE = 0.05  # of a curve's points in the moving mean's window


def read_scalars(tensorboard_dir: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every scalar tag of a TensorBoard directory -> (steps, values), in step order."""
    acc = EventAccumulator(str(tensorboard_dir), size_guidance={"scalars": 0})
    acc.Reload()
    out = {}
    for tag in acc.Tags()["scalars"]:
        events = sorted(acc.Scalars(tag), key=lambda e: e.step)
        out[tag] = (
            np.array([e.step for e in events]),
            np.array([e.value for e in events], dtype=np.float64),
        )
    return out


def match_tags(pattern: str, tags: Sequence[str]) -> list[str]:
    if pattern.endswith("*"):
        return sorted(t for t in tags if t.startswith(pattern[:-1]))
    return [pattern] if pattern in tags else []


def smooth(values: np.ndarray) -> np.ndarray:
    """Centred moving mean (window shrinking at the ends): unlike an EMA it does not lag, so a
    smoothed curve drops when the raw one does."""
    half = max(1, round(SMOOTH_SHARE * len(values) / 2))
    csum = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(len(values))
    lo, hi = np.maximum(idx - half, 0), np.minimum(idx + half + 1, len(values))
    return (csum[hi] - csum[lo]) / (hi - lo)


def plot_run(run: Path, path: Path) -> bool:
    """Learning curves of one run directory into ``path``; False when it logged no scalars."""
    scalars = read_scalars(run / "tensorboard")
    panels = []
    for title, patterns in CURVE_PANELS:
        tags = [t for p in patterns for t in match_tags(p, list(scalars))]
        if tags:
            panels.append((title, list(dict.fromkeys(tags))))
    if not panels:
        return False
    finetune = "train/episode_return" in scalars or any(t.startswith("ppo/") for t in scalars)
    xlabel = "plans collected (env steps)" if finetune else "optimiser steps"
    cols = min(len(panels), 3)
    rows = -(-len(panels) // cols)
    fig = Figure(figsize=(4.2 * cols, 2.8 * rows + 0.4), layout="constrained")
    fig.suptitle(f"{KIND_LABELS['finetune' if finetune else 'pretrain']}: {run}", fontsize=10)
    axes = np.atleast_1d(fig.subplots(rows, cols)).reshape(-1)
    for ax, (title, tags) in zip(axes, panels, strict=False):
        for tag in tags:
            steps, values = scalars[tag]
            if len(values) > SMOOTH_FROM:
                (line,) = ax.plot(steps, values, alpha=0.25, linewidth=0.8)
                ax.plot(steps, smooth(values), color=line.get_color(), label=tag)
            else:
                ax.plot(steps, values, marker="o", markersize=3, label=tag)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    fig.savefig(path, dpi=110)
    return True
