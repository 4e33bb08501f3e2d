"""A sweep's results kept apart from its stages, small enough to keep in git.

A long sweep (the ablations: about 7 h on 2 cores) outlives the machine it began on, and its
stages (datasets, checkpoints, TensorBoard logs) are too large to keep. The ledger keeps what the
report needs of each finished run, one JSON per (variant, seed): its stage keys, its evaluations'
results and its fine-tuning's validation curves and cost. A run whose record matches its stage
and evaluation keys is restored from the ledger instead of run: its evaluations and its
``run.json`` (with the curves) are written where a finished run keeps them, so the report reads
both alike. A record whose keys differ (a default changed since) is stale and the run is done
again.

A stage's key names its config, not its result: pretraining's thread tuner and another CPU's
kernels draw another planner from one config. So two records of one key may hold two planners,
and a stage run again here is another draw than the records of its key. A record's evaluation
then goes to a file of its own (``draw_path``), and neither is shown as the other.
"""

from __future__ import annotations

import json
from collections.abc import Collection
from pathlib import Path

from rl_bridge.checkpoint import file_digest
from rl_bridge.errors import UserError
from rl_bridge.pipeline import write_json
from rl_bridge.report import load_result
from rl_bridge.report.sweep_runs import finetune_curves
from rl_bridge.sweep.plan import digest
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
            n: {
                "results": e["results"],
                "wall_s": e.get("wall_s"),
                "kernels": e.get("kernels"),
                "checkpoint_sha256": e.get("checkpoint_sha256"),
            }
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


def draw_path(path: Path, results: dict) -> Path:
    """The file of a record's evaluation that its planned file cannot hold: named by its results,
    so the records of one planner share it and the table's rows still join them."""
    return path.with_name(f"{path.stem}-draw-{digest(results)}{path.suffix}")


def _another_checkpoint(spec: str, saved: dict) -> bool:
    """Whether the checkpoint on disk is not the one the record evaluated (records from before
    2026-12-25 do not say which one that was)."""
    recorded = saved.get("checkpoint_sha256")
    return recorded is not None and Path(spec).is_file() and file_digest(spec) != recorded


def restore(run: Run, entry: dict, redrawn: Collection[str] = ()) -> dict[str, Path]:
    """Write a run's evaluations from its ledger record (``matching_record``); returns each
    evaluation's file (the caller writes the run's ``run.json``, curves included). An
    evaluation goes to its planned file unless that file holds other results, or its checkpoint
    is another than the record's or one this sweep writes again (``redrawn``): then to
    ``draw_path``, and the planned file is left to an evaluation of the checkpoint there."""
    paths = {}
    for name, (spec, planned) in run.evals.items():
        saved = entry["evals"][name]
        path = planned
        if (
            spec in redrawn
            or _another_checkpoint(spec, saved)
            or (planned.is_file() and load_result(planned).results != saved["results"])
        ):
            path = draw_path(planned, saved["results"])
        if not path.is_file():
            write_json(path, {"planner": spec, **saved})
        paths[name] = path
    return paths
