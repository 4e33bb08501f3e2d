"""``report.md``: the results table and bars, the episode GIF and the learning curves together."""

from __future__ import annotations

import datetime
import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path

from envs.baselines import PLANNERS
from envs.overtaking import CONTROL_FREQUENCY
from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.errors import UserError
from rl_bridge.report.curves import plot_run
from rl_bridge.report.episode import EpisodeGif, episode_gif
from rl_bridge.report.results import (
    EvalResult,
    by_kind,
    planner_kind,
    planner_labels,
    plot_success,
    results_table,
)


def _improvement(specs: Sequence[str], kinds: Mapping[str, str]) -> tuple[int, int] | None:
    """(i, j): the first pretrained planner and the last fine-tuned one among ``specs``."""
    pre = [i for i, s in enumerate(specs) if kinds[s] == "pretrain"]
    ft = [i for i, s in enumerate(specs) if kinds[s] == "finetune"]
    return (pre[0], ft[-1]) if pre and ft else None


def run_dir(checkpoint: str) -> Path | None:
    """RUN for a checkpoint RUN/checkpoints/NAME.pt whose RUN holds TensorBoard logs."""
    path = Path(checkpoint)
    run = path.parent.parent
    ok = path.parent.name == "checkpoints" and (run / "tensorboard").is_dir()
    return run if ok else None


def lineage(spec: str) -> list[str]:
    """The planners behind ``spec``, oldest first, ending with it: a fine-tuned checkpoint's
    ``init`` (while that file exists) and the checkpoint; anything else alone."""
    if spec in PLANNERS:
        return [spec]
    ckpt = load_checkpoint(spec)
    init = ckpt.config.get("init") if ckpt.kind == "finetune" else None
    return [str(init), spec] if init and Path(init).is_file() else [spec]


def build_report(
    out_dir: str | Path,
    evals: Sequence[EvalResult],
    runs: Sequence[str | Path] = (),
    gif_planners: Sequence[str] | None = None,
    gif_family: str = "oncoming",
    gif_seed: int | None = None,
    gif_search: int = 10,
    control_steps: int = 5,
) -> Path:
    """Write ``out_dir/report.md`` and its pictures; returns the report's path.

    evals: the planners' results, shown rule-based, pretrained, fine-tuned; runs: run
    directories whose TensorBoard logs are drawn; gif_planners: rule names or checkpoints for the
    episode GIF (None: the evaluated planners whose checkpoints still load; empty: no GIF).
    """
    if not evals:
        raise UserError("a report needs at least one evaluation result")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    specs = list(dict.fromkeys(e.planner for e in evals) if gif_planners is None else gif_planners)
    kinds = {s: planner_kind(s) for s in dict.fromkeys([*(e.planner for e in evals), *specs])}
    labels = planner_labels(kinds)
    # an evaluated checkpoint that is gone drops out of the default GIF; an explicit one fails
    gif_specs = [s for s in specs if gif_planners is not None or kinds[s] != "checkpoint"]
    order = by_kind([e.planner for e in evals], kinds)
    evals = sorted(evals, key=lambda e: order.index(e.planner))

    lines = _results_section(evals, labels, out_dir)
    if gif_specs:
        ordered = by_kind(gif_specs, kinds)
        gif = episode_gif(
            [(labels[s], s) for s in ordered],
            out_dir,
            gif_family,
            gif_seed,
            gif_search,
            control_steps,
            _improvement(ordered, kinds),
        )
        lines += _episode_section(gif, len(ordered), control_steps)
    lines += _curves_section(runs, out_dir)

    report = out_dir / "report.md"
    report.write_text("\n".join(lines).rstrip() + "\n")
    return report


def _results_section(
    evals: Sequence[EvalResult], labels: dict[str, str], out_dir: Path
) -> list[str]:
    """The report's title, its results table, where each planner came from, the success plot."""
    lines = [
        "# rl-bridge evaluation report",
        "",
        f"Written {datetime.datetime.now():%Y-%m-%d %H:%M} by `rl_bridge.report`. Closed-loop "
        "evaluation on the evaluation seeds (the same episodes for every planner), deterministic "
        "planners. Success, collision and comfort in % of episodes / control steps, driving "
        "score = route completion x infraction penalties, efficiency = mean speed / speed limit "
        "(definitions in `envs/metrics.py`).",
        "",
        "## Results",
        "",
        results_table(evals, labels),
        "",
    ]
    for e in evals:
        where = f" ({e.source})" if e.source else ""
        wall = f", {e.wall_s:.0f} s" if e.wall_s is not None else ""
        lines.append(f"- {labels[e.planner]}: `{e.planner}`{where}{wall}")
    plot_success(evals, labels, out_dir / "success.png")
    return [*lines, "", "![success rate per family](success.png)", ""]


def _episode_section(g: EpisodeGif, n_planners: int, control_steps: int) -> list[str]:
    """The episode GIF and what each planner did in it."""
    playback = "Played at twice real time."
    if n_planners > 1:
        playback = "Planners top to bottom, in sync, played at twice real time."
    return [
        f"## One episode: {g.family}, seed {g.seed}",
        "",
        f"![{g.family} seed {g.seed}]({g.gif.name})",
        "",
        f"Seed {g.seed}: {g.why}. {playback} The magenta line is the plan being tracked (the "
        "ego's pose when it planned, then the plan's 10 path points), replanned every "
        f"{control_steps / CONTROL_FREQUENCY:.1f} s. Still at the first episode's end: "
        f"[{g.still.name}]({g.still.name}).",
        "",
        *(f"- {label}: {text}" for label, text in g.outcomes),
        "",
    ]


def _curves_section(runs: Sequence[str | Path], out_dir: Path) -> list[str]:
    """One learning-curve plot per run (file names kept apart when two runs share a name)."""
    curves = []
    taken: set[str] = set()
    for run in map(Path, runs):
        stem = f"curves_{run.name or 'run'}"
        png = out_dir / f"{stem}.png"
        for i in itertools.count(2):
            if png.name not in taken:
                break
            png = out_dir / f"{stem}_{i}.png"
        if (run / "tensorboard").is_dir() and plot_run(run, png):
            taken.add(png.name)
            curves.append(f"![learning curves of {run}]({png.name})")
        else:
            curves.append(f"No TensorBoard scalars in `{run}/tensorboard`.")
    return ["## Learning curves", "", *(c + "\n" for c in curves)] if curves else []


def evaluation_report(
    result: EvalResult, out_dir: str | Path, gif_family: str = "oncoming", control_steps: int = 5
) -> Path:
    """The report at the end of one evaluation: its table, the curves of the runs behind the
    planner and a GIF of the planner beside the one it was fine-tuned from (``lineage``)."""
    specs = lineage(result.planner)
    runs = [r for s in specs if (r := run_dir(s)) is not None]
    return build_report(out_dir, [result], runs, specs, gif_family, control_steps=control_steps)
