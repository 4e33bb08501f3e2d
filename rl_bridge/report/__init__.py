"""Evaluation reports: ``report.md`` with result tables, learning curves and an episode GIF.

A results JSON says how often a planner succeeds, not what it does when an oncoming car appears;
a report puts the closed-loop metrics of every evaluated planner beside its training curves and a
rendered episode, so a run can be judged by looking. A report directory holds:

- ``report.md``: one table, rows family x planner, of success, driving score, collision rate,
  efficiency and comfort (with episode counts), the planners' sources, and the pictures below.
- ``success.png``: success rate per family, one bar per planner.
- ``curves_<run>.png``: one figure per run directory from its TensorBoard scalars (fine-tuning:
  episode return, training and evaluation success, IL and critic losses; pretraining: losses,
  validation loss, ADE / FDE, anchor accuracy). Panels whose tags a run lacks are left out.
- ``episode_<family>_<seed>.gif`` and a ``.png`` still: the planners on one evaluation seed,
  stacked top to bottom and playing in sync, each with the plan it tracks drawn in magenta.

``build_report`` writes one from evaluation results and run directories (scripts/report.py);
``evaluation_report`` is what scripts/evaluate.py calls after an evaluation: it adds the
checkpoint's run directory and, for a fine-tuned checkpoint, the pretrained checkpoint and run it
started from, so one evaluation of a fine-tuned planner already shows the before and after.
Figures are drawn on ``matplotlib.figure.Figure`` objects (Agg canvas, no pyplot state).

Modules by what they draw: ``results`` (the results JSON, labels, table, bars), ``curves``
(TensorBoard scalars and learning curves), ``episode`` (the GIF), ``document`` (report.md),
``sweep`` (a sweep's aggregate over seeds).
"""

from __future__ import annotations

from rl_bridge.report.curves import read_scalars
from rl_bridge.report.document import build_report, evaluation_report, lineage, run_dir
from rl_bridge.report.episode import (
    LABEL_HEIGHT,
    RecordedEpisode,
    choose_seed,
    compose_frames,
    episode_gif,
    gif_times,
)
from rl_bridge.report.results import EvalResult, load_result, planner_labels, result_payload

__all__ = [
    "LABEL_HEIGHT",
    "EvalResult",
    "RecordedEpisode",
    "build_report",
    "choose_seed",
    "compose_frames",
    "episode_gif",
    "evaluation_report",
    "gif_times",
    "lineage",
    "load_result",
    "planner_labels",
    "read_scalars",
    "result_payload",
    "run_dir",
]
