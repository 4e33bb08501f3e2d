"""The finished runs of a sweep, read from its directory: each (variant, seed) run's
evaluations, costs and fine-tuning curves, as its run.json records them."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from rl_bridge.errors import UserError
from rl_bridge.report.curves import read_scalars

CURVE_TAGS = ("eval/", "time/elapsed_s")  # fine-tuning scalars: validation curves, wall time


@dataclass(frozen=True)
class RunResult:
    """One finished (variant, seed) run: its evaluations and cost, as run.json records them."""

    variant: str
    seed: int
    evals: dict[str, dict[str, dict[str, float]]]  # planner -> family -> summary
    sources: dict[str, str]  # planner -> its evaluation's file, shared by runs sharing the planner
    finetune_dir: Path | None  # None: an imitation-only run
    finetune_wall_s: float | None
    finetune_plans: int | None
    # the fine-tuning run's validation curves, eval/* tag -> (plans, values), read once
    curves: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict, compare=False)
    # [s] each stage ("name/key") and evaluation (its file name) the run used: runs sharing one
    # share its name, so a sweep's cost counts it once
    costs: dict[str, float] = field(default_factory=dict, compare=False)


def load_runs(sweep_dir: str | Path) -> list[RunResult]:
    """Every finished run of a sweep directory (``runs/<variant>/seed_<s>/run.json``), variants
    in the sweep config's order, then seeds."""
    root = Path(sweep_dir)
    runs = []
    for manifest in sorted(root.glob("runs/*/seed_*/run.json")):
        info = json.loads(manifest.read_text())
        if not info.get("done"):
            continue
        try:
            saved = {n: json.loads(Path(path).read_text()) for n, path in info["eval"].items()}
            evals = {name: e["results"] for name, e in saved.items()}
        except (OSError, KeyError, json.JSONDecodeError) as exc:
            raise UserError(f"{manifest}: an evaluation it names is unreadable: {exc!r}") from None
        costs = {
            f"{name}/{stage['key']}": info["stage_wall_s"].get(name) or 0.0
            for name, stage in info["stages"].items()
        }
        for name, path in info["eval"].items():
            costs[Path(path).name] = saved[name].get("wall_s") or 0.0
        finetune = info["stages"].get("finetune")
        finetune_dir = Path(finetune["dir"]) if finetune else None
        # a run restored from a sweep ledger has no TensorBoard logs: its run.json holds them
        scalars = finetune_curves(finetune_dir) or {
            tag: (np.array(steps), np.array(values))
            for tag, (steps, values) in info.get("finetune_curves", {}).items()
        }
        elapsed = scalars.get("time/elapsed_s")
        runs.append(
            RunResult(
                info["variant"],
                int(info["seed"]),
                evals,
                {name: Path(path).name for name, path in info["eval"].items()},
                finetune_dir,
                # the run's own clock at its last iteration adds up the sessions of a run that
                # was interrupted and resumed, where the sweep's stage timer saw only the last
                float(elapsed[1][-1])
                if elapsed is not None and len(elapsed[1])
                else info["stage_wall_s"].get("finetune"),
                info.get("finetune_plans"),
                {tag: v for tag, v in scalars.items() if tag.startswith("eval/")},
                costs,
            )
        )
    if not runs:
        raise UserError(f"{root} holds no finished run (runs/<variant>/seed_<s>/run.json)")
    config = root / "config.yaml"  # the sweep's, for its order of variants
    order = list(OmegaConf.load(config).get("variants", {})) if config.is_file() else []
    rank = {v: i for i, v in enumerate(order)}
    return sorted(runs, key=lambda r: (rank.get(r.variant, len(rank)), r.variant, r.seed))


def finetune_curves(run_dir: Path | None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The scalars of a fine-tuning run that the sweep report reads (``CURVE_TAGS``); {} when
    the run has no TensorBoard logs."""
    if run_dir is None or not (run_dir / "tensorboard").is_dir():
        return {}
    scalars = read_scalars(run_dir / "tensorboard")
    return {tag: v for tag, v in scalars.items() if tag.startswith(CURVE_TAGS)}
