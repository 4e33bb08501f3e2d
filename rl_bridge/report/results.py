"""Evaluation results: the JSON scripts/evaluate.py writes, planner labels, the results table and
the success bar chart."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from matplotlib.figure import Figure

from envs import FAMILIES
from envs.baselines import PLANNERS
from envs.rollout import Planner
from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.errors import CheckpointError, UserError
from rl_bridge.evaluate import CheckpointPlanner

TABLE_COLUMNS = (  # (summary key of envs.metrics.aggregate, column header)
    ("success_rate", "success [%]"),
    ("driving_score", "driving score"),
    ("collision_rate", "collision [%]"),
    ("rear_end_rate", "rear-end [%]"),
    ("head_on_rate", "head-on [%]"),
    ("other_collision_rate", "other collision [%]"),
    ("efficiency", "efficiency [%]"),
    ("comfort", "comfort [%]"),
)
KIND_LABELS = {"rule": "rule-based", "pretrain": "pretrained (IL)", "finetune": "fine-tuned (PPO)"}
KIND_ORDER = ("rule", "pretrain", "finetune")  # table and GIF order; other kinds come last


@dataclass(frozen=True)
class EvalResult:
    """One evaluated planner, as scripts/evaluate.py writes it to ``--out``.

    planner: a rule planner's name or a checkpoint path; results: ``{family: summary}``
    (envs.metrics.aggregate); source: the JSON file, when it came from one.
    """

    planner: str
    results: Mapping[str, Mapping[str, float]]
    wall_s: float | None = None
    source: Path | None = None


def result_payload(
    planner: str, results: Mapping[str, Mapping[str, float]], wall_s: float, **extra: object
) -> dict:
    """The JSON ``load_result`` reads, with the torch CPU kernels the plans ran on (``kernels``:
    "AVX512", "AVX2", ...): AVX-512 and AVX2 kernels round otherwise, and so draw other runs."""
    kernels = torch.backends.cpu.get_cpu_capability()
    return {"planner": planner, **extra, "wall_s": wall_s, "kernels": kernels, "results": results}


def load_result(path: str | Path) -> EvalResult:
    """Read a results JSON; a file that is not one names itself and what it lacks."""
    path = Path(path)
    try:
        payload = json.loads(path.read_text())
        return EvalResult(payload["planner"], payload["results"], payload.get("wall_s"), path)
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise UserError(
            f"{path} is not an evaluation result (scripts/evaluate.py --out): {exc!r}"
        ) from None


def planner_kind(spec: str) -> str:
    """ "rule", a checkpoint's kind ("pretrain", "finetune"), or "checkpoint" if unreadable."""
    if spec in PLANNERS:
        return "rule"
    try:
        return load_checkpoint(spec).kind
    except CheckpointError:
        return "checkpoint"


def planner_label(spec: str, kind: str, depth: int = 1) -> str:
    """Short for a table cell: ``fine-tuned (PPO) finetune/best`` for RUN/checkpoints/best.pt,
    with ``depth`` trailing parts of RUN (or of the file's path elsewhere)."""
    if kind == "rule":
        return f"{spec} (rule-based)"
    path = Path(spec)
    if path.parent.name == "checkpoints":
        short = "/".join([*path.parent.parent.parts[-depth:], path.stem])
    else:
        short = "/".join(path.parts[-depth:])
    return f"{KIND_LABELS.get(kind, 'checkpoint')} {short}"


def planner_labels(kinds: Mapping[str, str]) -> dict[str, str]:
    """Every spec's label, with deeper paths where short ones clash (pilot/pretrain/best)."""
    depth = dict.fromkeys(kinds, 1)
    while True:
        labels = {s: planner_label(s, k, depth[s]) for s, k in kinds.items()}
        clashes = [s for s in kinds if list(labels.values()).count(labels[s]) > 1]
        deeper = [s for s in clashes if depth[s] < len(Path(s).parts)]
        if not deeper:
            return labels
        for s in deeper:
            depth[s] += 1


def by_kind(specs: Sequence[str], kinds: Mapping[str, str]) -> list[str]:
    """specs ordered rule, pretrained, fine-tuned (stable within a kind), others last."""

    def rank(spec: str) -> int:
        kind = kinds[spec]
        return KIND_ORDER.index(kind) if kind in KIND_ORDER else len(KIND_ORDER)

    return sorted(specs, key=rank)


def make_planner(spec: str) -> Planner:
    """A rule planner by name, or a checkpoint's deterministic planner."""
    return PLANNERS[spec]() if spec in PLANNERS else CheckpointPlanner(spec)


def families_of(evals: Sequence[EvalResult]) -> list[str]:
    """The evaluated families, in envs order, then any others by name."""
    seen = {f for e in evals for f in e.results}
    return [f for f in FAMILIES if f in seen] + sorted(seen - set(FAMILIES))


def results_table(evals: Sequence[EvalResult], labels: Mapping[str, str]) -> str:
    """Markdown, one row per (family, planner): families in envs order, planners as given."""
    families = families_of(evals)
    header = "| family | planner | " + " | ".join(h for _, h in TABLE_COLUMNS) + " | episodes |"
    rule = "|---" * (len(TABLE_COLUMNS) + 3) + "|"
    rows = []
    for family in families:
        for e in evals:
            if family in e.results:
                r = e.results[family]
                # "-": a results file from before a column's key existed
                cells = " | ".join(
                    f"{float(r[k]):.1f}" if k in r else "-" for k, _ in TABLE_COLUMNS
                )
                rows.append(f"| {family} | {labels[e.planner]} | {cells} | {int(r['episodes'])} |")
    return "\n".join([header, rule, *rows])


def plot_success(evals: Sequence[EvalResult], labels: Mapping[str, str], path: Path) -> None:
    """Grouped bars: success rate [%] per family, one bar per planner."""
    families = families_of(evals)
    width_in = max(5.0, 1.0 + 0.5 * len(families) * (len(evals) + 1))
    fig = Figure(figsize=(width_in, 3.0 + 0.2 * len(evals)), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / len(evals)
    x = np.arange(len(families))
    for i, e in enumerate(evals):
        values = [e.results[f]["success_rate"] if f in e.results else np.nan for f in families]
        bars = ax.bar(
            x + (i - (len(evals) - 1) / 2) * width, values, width, label=labels[e.planner]
        )
        ax.bar_label(bars, [f"{v:.0f}" if np.isfinite(v) else "" for v in values], fontsize=7)
    ax.set_xticks(x, families)
    ax.set_ylim(0, 110)
    ax.set_ylabel("success [%]")
    fig.legend(loc="outside lower center", fontsize=7, ncol=2 if len(evals) > 3 else 1)
    fig.savefig(path, dpi=120)
