"""Running a sweep here, one stage after the other, with an ETA from the stages' measured
times; finished runs are recorded in (or restored from) the ledger."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.config import save_config
from rl_bridge.pipeline import evaluate_planner, run_stage, stage_done
from rl_bridge.sweep.ledger import matching_record, record_path
from rl_bridge.sweep.ledger import record as ledger_record
from rl_bridge.sweep.ledger import restore as ledger_restore
from rl_bridge.sweep.plan import SweepConfig, plan_sweep
from rl_bridge.sweep.runs import Run, Stage


def _pending(runs: list[Run]) -> list[tuple[Run, str, str]]:
    """(run, stage name, stage key) still to do, shared stages counted once; evaluations too."""
    seen, todo = set(), []
    for run in runs:
        for stage in run.stages:
            if stage.key not in seen and not stage_done(stage.name, stage.cfg):
                todo.append((run, stage.name, stage.key))
            seen.add(stage.key)
        for name, (_, path) in run.evals.items():
            if path not in seen and not path.is_file():
                todo.append((run, "evaluate", name))
            seen.add(path)
    return todo


class Timings:
    """Measured wall time of every stage the sweep ran (``out/timings.json``), for the ETA."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data: dict[str, list[float]] = json.loads(path.read_text()) if path.is_file() else {}

    def add(self, stage: str, seconds: float) -> None:
        self.data.setdefault(stage, []).append(seconds)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps(self.data, indent=2) + "\n")

    def eta(self, stages: list[str]) -> str:
        """Remaining time of the stages still to do (their names), from the mean of each
        stage's measured times."""
        total, unknown = 0.0, 0
        for stage in stages:
            times = self.data.get(stage)
            if times:
                total += sum(times) / len(times)
            else:
                unknown += 1
        text = f"{total / 60:.0f} min" if total else ""
        if unknown:
            text += f"{' + ' if text else ''}{unknown} stage(s) not timed yet"
        return text or "0 min"


def _fine_tuning_plans(stage: Stage) -> int | None:
    last = stage.out / "checkpoints" / "last.pt"
    return int(load_checkpoint(last).counters["frames"]) if last.exists() else None


def write_manifest(
    run: Run, restored: dict | None = None, evals: dict[str, Path] | None = None
) -> None:
    """The run's ``config.yaml`` and ``run.json`` (stages, their wall times, plans, evaluations);
    ``restored``: the ledger record the run was restored from, whose times and plans it keeps;
    ``evals``: where its evaluations are, when not where the plan put them."""
    save_config(run.config, run.directory)
    if evals is None:
        evals = {name: path for name, (_, path) in run.evals.items()}
    if restored is None:
        ft = next((s for s in run.stages if s.name == "finetune"), None)
        wall = {s.name: _stage_times(s) for s in run.stages}
        plans = _fine_tuning_plans(ft) if ft else None
    else:
        wall, plans = restored["stage_wall_s"], restored["finetune_plans"]
    manifest = {
        "variant": run.variant,
        "seed": run.seed,
        "stages": {s.name: {"dir": str(s.out), "key": s.key} for s in run.stages},
        "stage_wall_s": wall,
        "finetune_plans": plans,
        "eval": {name: str(path) for name, path in evals.items()},
        "done": all(path.is_file() for path in evals.values()),
        "restored_from_ledger": restored is not None,
    }
    if restored is not None:  # no TensorBoard logs to read them from
        manifest["finetune_curves"] = restored["finetune_curves"]
    run.directory.mkdir(parents=True, exist_ok=True)
    (run.directory / "run.json").write_text(json.dumps(manifest, indent=2) + "\n")


def restore_runs(runs: list[Run], ledger: Path) -> list[Run]:
    """The runs the ledger holds a matching record of, each restored (its manifest written from
    the record, as if it had run here). A checkpoint that a run still to run writes is
    another draw than the records' evaluations of it, which go to files of their own."""
    entries = [matching_record(run, ledger) for run in runs]
    redrawn = {
        spec
        for run, entry in zip(runs, entries, strict=True)
        if entry is None
        for spec, _ in run.evals.values()
        for stage in run.stages
        if Path(spec).is_relative_to(stage.out) and not stage_done(stage.name, stage.cfg)
    }
    restored = []
    for run, entry in zip(runs, entries, strict=True):
        if entry is not None:
            evals = ledger_restore(run, entry, redrawn)
            write_manifest(run, restored=entry, evals=evals)
            restored.append(run)
    return restored


def run_status(run: Run, ledger: Path | None) -> str:
    """What running the sweep would do with a run, read without writing anything."""
    if ledger is not None and matching_record(run, ledger) is not None:
        return f"in the ledger ({record_path(run, ledger)})"
    left = [name if name != "evaluate" else f"evaluate {key}" for _, name, key in _pending([run])]
    return f"to run: {', '.join(left)}" if left else "finished here"


def sweep_status(cfg: SweepConfig) -> list[str]:
    """A line per run (``run_status``), then how many are left: whether a ledger holds the
    whole sweep, answered without running or writing anything."""
    runs = plan_sweep(cfg)
    ledger = Path(cfg.ledger) if cfg.ledger else None
    states = [run_status(run, ledger) for run in runs]
    left = sum(state.startswith("to run") for state in states)
    return [
        *(
            f"[{i}/{len(runs)}] {run.label}: {state}"
            for i, (run, state) in enumerate(zip(runs, states, strict=True), 1)
        ),
        f"{left} of {len(runs)} runs left to run",
    ]


def _stage_times(stage: Stage) -> float | None:
    """The wall time of the session that finished a stage (shared stages: counted in every run
    that uses them; the sweep's own total counts each once); None if it ran outside the sweep."""
    meta = stage.out / "wall_s.json"
    return json.loads(meta.read_text())["wall_s"] if meta.is_file() else None


def run_sweep(
    cfg: SweepConfig,
    runner: Callable[[str, Any], None] = run_stage,
    log: Callable[[str], None] = lambda line: print(line, flush=True),
) -> list[Run]:
    """Run (or continue) every run one after the other; returns the runs."""
    runs = plan_sweep(cfg)
    root = Path(cfg.out)
    save_config(cfg, root)
    timings = Timings(root / "timings.json")
    ledger = Path(cfg.ledger) if cfg.ledger else None
    restored = restore_runs(runs, ledger) if ledger else []
    for run in restored:
        where = record_path(run, ledger)
        log(f"[{runs.index(run) + 1}/{len(runs)}] {run.label}: restored from {where}")
    todo = [run for run in runs if run not in restored]
    for i, run in enumerate(runs, 1):
        if run in restored:
            continue
        for stage in run.stages:
            if stage_done(stage.name, stage.cfg):
                continue
            log(
                f"[{i}/{len(runs)}] {run.label}: {stage.name} ({stage.out.name}); "
                f"sweep ETA {timings.eta([stage for _, stage, _ in _pending(todo)])}"
            )
            tick = time.monotonic()
            runner(stage.name, stage.cfg)
            seconds = time.monotonic() - tick
            timings.add(stage.name, seconds)
            (stage.out / "wall_s.json").write_text(json.dumps({"wall_s": seconds}) + "\n")
        for name, (spec, path) in run.evals.items():
            if path.is_file():
                continue
            log(f"[{i}/{len(runs)}] {run.label}: evaluate {name}")
            tick = time.monotonic()
            evaluate_planner(spec, run.eval_cfg, path)
            timings.add("evaluate", time.monotonic() - tick)
        write_manifest(run)
        if ledger:
            log(f"[{i}/{len(runs)}] {run.label}: recorded in {ledger_record(run, ledger)}")
        log(f"[{i}/{len(runs)}] {run.label}: done")
    return runs
