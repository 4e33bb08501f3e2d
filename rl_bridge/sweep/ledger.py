"""A sweep's results kept apart from its stages, small enough to keep in git.

A long sweep (the ablations: about 7 h on 2 cores) outlives the machine it began on, and its
stages (datasets, checkpoints, TensorBoard logs) are too large to keep. The ledger keeps what the
report needs of each finished run, one JSON per (variant, seed): its stage keys, its evaluations'
results and its fine-tuning's validation curves and cost. A run whose record matches its stage
and evaluation keys is restored from the ledger instead of run: its evaluations and its
``run.json`` (with the curves) are written where a finished run keeps them, so the report reads
both alike. A record whose keys differ (a default changed since) is stale and the run is done
again.
"""

from __future__ import annotations

import json
from pathlib import Path

from rl_bridge.errors import UserError
from rl_bridge.pipeline import write_json
from rl_bridge.report.sweep_runs import finetune_curves
from rl_bridge.sweep.runs import Run

LEDGER_VERSION = 1


def record_path(run: Run, ledger: Path) -> Path:
    return ledger / run.variant / f"seed_{run.seed}.json"


def _keys(run: Run) -> dict[str, str]:
    return {
        **{stage.name: stage.key for stage in run.stages},
        **{f"eval:{name}": path.name for name, (_, path) in run.evals.items()},
    }


def record(run: Run, ledger: Path) -> Path:
    """Write the ledger record of a finished run (its evaluations must exist)."""
    manifest = json.loads((run.directory / "run.json").read_text())  # written by the sweep
    evals = {name: json.loads(path.read_text()) for name, (_, path) in run.evals.items()}
    ft = next((s for s in run.stages if s.name == "finetune"), None)
    curves = finetune_curves(ft.out if ft else None)
    entry = {
        "version": LEDGER_VERSION,
        "variant": run.variant,
        "seed": run.seed,
        "keys": _keys(run),
        "stage_wall_s": manifest["stage_wall_s"],
        "finetune_plans": manifest["finetune_plans"],
        "evals": {
            n: {"results": e["results"], "wall_s": e.get("wall_s"), "kernels": e.get("kernels")}
            for n, e in evals.items()
        },
        "finetune_curves": {t: [x.tolist(), y.tolist()] for t, (x, y) in curves.items()},
    }
    path = record_path(run, ledger)
    write_json(path, entry)
    return path


def matching_record(run: Run, ledger: Path) -> dict | None:
    """A run's ledger record when its keys match the run's, else None (none, or stale)."""
    path = record_path(run, ledger)
    if not path.is_file():
        return None
    try:
        entry = json.loads(path.read_text())
        stale = entry.get("version") != LEDGER_VERSION or entry["keys"] != _keys(run)
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise UserError(f"{path}: not a readable ledger record ({exc!r}); remove it") from None
    return None if stale else entry


def restore(run: Run, ledger: Path) -> dict | None:
    """Write a run's evaluations from its ledger record; returns the record, or None when there
    is none or it is stale (the caller writes the run's ``run.json``, curves included)."""
    entry = matching_record(run, ledger)
    if entry is None:
        return None
    for name, (spec, eval_path) in run.evals.items():
        if not eval_path.is_file():
            saved = entry["evals"][name]
            write_json(eval_path, {"planner": spec, **saved})
    return entry
