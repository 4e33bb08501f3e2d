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
"""

from __future__ import annotations

import contextlib
import datetime
import itertools
import json
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from matplotlib.figure import Figure
from PIL import Image, ImageDraw, ImageFont
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from envs import FAMILIES
from envs.baselines import PLANNERS
from envs.metrics import EpisodeMetrics
from envs.overtaking import CONTROL_FREQUENCY
from envs.rollout import GIF_EVERY, Planner, record_episode, run_episode, write_gif
from envs.scenario import family_name
from envs.seeds import seeds as seed_list
from envs.wrappers import make_plan_env
from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.errors import CheckpointError, UserError
from rl_bridge.evaluate import CheckpointPlanner

TABLE_COLUMNS = (  # (summary key of envs.metrics.aggregate, column header)
    ("success_rate", "success [%]"),
    ("driving_score", "driving score"),
    ("collision_rate", "collision [%]"),
    ("efficiency", "efficiency [%]"),
    ("comfort", "comfort [%]"),
)
KIND_LABELS = {"rule": "rule-based", "pretrain": "pretrained (IL)", "finetune": "fine-tuned (PPO)"}
KIND_ORDER = ("rule", "pretrain", "finetune")  # table and GIF order; other kinds come last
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
LABEL_HEIGHT = 22  # [px] text strip above each GIF panel
END_HOLD_MS = 1500  # [ms] the final picture stays this long before the GIF loops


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


def _families(evals: Sequence[EvalResult]) -> list[str]:
    """The evaluated families, in envs order, then any others by name."""
    seen = {f for e in evals for f in e.results}
    return [f for f in FAMILIES if f in seen] + sorted(seen - set(FAMILIES))


def results_table(evals: Sequence[EvalResult], labels: Mapping[str, str]) -> str:
    """Markdown, one row per (family, planner): families in envs order, planners as given."""
    families = _families(evals)
    header = "| family | planner | " + " | ".join(h for _, h in TABLE_COLUMNS) + " | episodes |"
    rule = "|---" * (len(TABLE_COLUMNS) + 3) + "|"
    rows = []
    for family in families:
        for e in evals:
            if family in e.results:
                r = e.results[family]
                cells = " | ".join(f"{float(r[k]):.1f}" for k, _ in TABLE_COLUMNS)
                rows.append(f"| {family} | {labels[e.planner]} | {cells} | {int(r['episodes'])} |")
    return "\n".join([header, rule, *rows])


def plot_success(evals: Sequence[EvalResult], labels: Mapping[str, str], path: Path) -> None:
    """Grouped bars: success rate [%] per family, one bar per planner."""
    families = _families(evals)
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


def _match(pattern: str, tags: Sequence[str]) -> list[str]:
    if pattern.endswith("*"):
        return sorted(t for t in tags if t.startswith(pattern[:-1]))
    return [pattern] if pattern in tags else []


def _smooth(values: np.ndarray) -> np.ndarray:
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
        tags = [t for p in patterns for t in _match(p, list(scalars))]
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
                ax.plot(steps, _smooth(values), color=line.get_color(), label=tag)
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


@dataclass(frozen=True)
class RecordedEpisode:
    """A planner's rendered episode: label, control-step frames (H, W, 3), metrics."""

    label: str
    frames: list[np.ndarray]
    metrics: EpisodeMetrics


def outcome(m: EpisodeMetrics) -> str:
    """How an episode ended, in words."""
    if m.success:
        return f"success in {m.duration:.1f} s"
    if m.collided:
        return f"collision at {m.duration:.1f} s"
    if m.offroad:
        return f"off road at {m.duration:.1f} s"
    return f"timeout at {m.duration:.1f} s (route {m.route_completion:.0f}%)"


def compose_frames(episodes: Sequence[RecordedEpisode], times: Sequence[int]) -> list[np.ndarray]:
    """One picture per control-step index in ``times``: the episodes' frames stacked top to
    bottom, each under a strip with its label and clock; a finished episode holds its last frame
    and shows its outcome. -> frames (n * (LABEL_HEIGHT + H), W, 3) uint8."""
    font = ImageFont.load_default(size=14)
    height, width = episodes[0].frames[0].shape[:2]
    dt = 1.0 / CONTROL_FREQUENCY  # [s] one control step
    out = []
    for t in times:
        canvas = Image.new("RGB", (width, len(episodes) * (LABEL_HEIGHT + height)), (25, 25, 25))
        draw = ImageDraw.Draw(canvas)
        for k, e in enumerate(episodes):
            i = min(t, len(e.frames) - 1)
            top = k * (LABEL_HEIGHT + height)
            text = f"{e.label}    t = {i * dt:4.1f} s"
            if i == len(e.frames) - 1:
                text += f"    {outcome(e.metrics)}"
            draw.text((6, top + 3), text, fill=(240, 240, 240), font=font)
            canvas.paste(Image.fromarray(e.frames[i]), (0, top + LABEL_HEIGHT))
        out.append(np.asarray(canvas))
    return out


def gif_times(lengths: Sequence[int]) -> list[int]:
    """Control-step indices the GIF shows: every GIF_EVERY-th, and the longest episode's last
    frame always, so every outcome appears."""
    last = max(lengths) - 1
    times = list(range(0, last + 1, GIF_EVERY))
    return times if times[-1] == last else [*times, last]


def choose_seed(
    planners: Sequence[Planner],
    family: str,
    candidates: Sequence[int],
    control_steps: int,
    improved: tuple[int, int] | None = None,
) -> tuple[int, str]:
    """(seed, why) of the episode the report shows, by the first rule that any candidate meets:

    1. with ``improved = (i, j)`` (planner i pretrained, planner j fine-tuned from it): the first
       candidate on which planner i fails and planner j succeeds, the change the table reports;
    2. the first candidate on which the planners' outcomes (success or not) differ;
    3. the first candidate.
    """
    if len(planners) < 2 or len(candidates) < 2:
        return candidates[0], f"the first evaluation seed of {family}"
    first = f"the first of the first {len(candidates)} evaluation seeds of {family}"
    differ = None
    env = make_plan_env(family, control_steps)
    try:
        for seed in candidates:
            success = [run_episode(env, p, seed, family).success for p in planners]
            if improved is not None and not success[improved[0]] and success[improved[1]]:
                return (
                    seed,
                    f"{first} on which the pretrained planner fails and the fine-tuned succeeds",
                )
            if differ is None and len(set(success)) > 1:
                if improved is None:
                    return seed, f"{first} on which the planners' outcomes differ"
                differ = seed
    finally:
        env.close()
    if differ is not None:
        return differ, (
            f"{first} on which the planners' outcomes differ (on none of them does the "
            "pretrained planner fail where the fine-tuned one succeeds)"
        )
    return candidates[0], (
        f"the first evaluation seed of {family}; the planners' outcomes agree on the first "
        f"{len(candidates)}"
    )


@dataclass(frozen=True)
class EpisodeGif:
    """What ``episode_gif`` wrote: the GIF, a still, the seed and why, each planner's outcome."""

    gif: Path
    still: Path
    family: str
    seed: int
    why: str
    outcomes: list[tuple[str, str]]


@contextlib.contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    """One plan at a time is fastest on one thread here; more oversubscribe the cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def episode_gif(
    planners: Sequence[tuple[str, str]],
    out_dir: str | Path,
    family: str = "oncoming",  # a name or a scenario YAML path
    seed: int | None = None,
    search: int = 10,
    control_steps: int = 5,
    improved: tuple[int, int] | None = None,
) -> EpisodeGif:
    """Record every (label, planner spec) on one evaluation seed and write the stacked GIF.

    seed: an explicit seed; else ``choose_seed`` over the first ``search`` evaluation seeds
    (envs.seeds "eval"), the episodes scripts/evaluate.py runs first; improved: indices of a
    pretrained planner and the one fine-tuned from it, for choose_seed's first rule.
    """
    out_dir = Path(out_dir)
    with _torch_threads(1):
        instances = [make_planner(spec) for _, spec in planners]
        if seed is None:
            seed, why = choose_seed(
                instances, family, seed_list("eval", max(search, 1)), control_steps, improved
            )
        else:
            why = "chosen by the caller"
        episodes = []
        for (label, _), planner in zip(planners, instances, strict=True):
            frames, metrics = record_episode(planner, family, seed, control_steps)
            episodes.append(RecordedEpisode(label, frames, metrics))
    lengths = [len(e.frames) for e in episodes]
    name = family_name(family)
    gif = out_dir / f"episode_{name}_{seed}.gif"
    write_gif(gif, compose_frames(episodes, gif_times(lengths)), every=1, last_ms=END_HOLD_MS)
    still = gif.with_suffix(".png")
    Image.fromarray(compose_frames(episodes, [min(lengths) - 1])[0]).save(still)
    return EpisodeGif(
        gif, still, name, seed, why, [(e.label, outcome(e.metrics)) for e in episodes]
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
    lines += ["", "![success rate per family](success.png)", ""]

    if gif_specs:
        ordered = by_kind(gif_specs, kinds)
        g = episode_gif(
            [(labels[s], s) for s in ordered],
            out_dir,
            gif_family,
            gif_seed,
            gif_search,
            control_steps,
            _improvement(ordered, kinds),
        )
        playback = "Played at twice real time."
        if len(ordered) > 1:
            playback = "Planners top to bottom, in sync, played at twice real time."
        lines += [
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
    if curves:
        lines += ["## Learning curves", "", *(c + "\n" for c in curves)]

    report = out_dir / "report.md"
    report.write_text("\n".join(lines).rstrip() + "\n")
    return report


def evaluation_report(
    result: EvalResult, out_dir: str | Path, gif_family: str = "oncoming", control_steps: int = 5
) -> Path:
    """The report at the end of one evaluation: its table, the curves of the runs behind the
    planner and a GIF of the planner beside the one it was fine-tuned from (``lineage``)."""
    specs = lineage(result.planner)
    runs = [r for s in specs if (r := run_dir(s)) is not None]
    return build_report(out_dir, [result], runs, specs, gif_family, control_steps=control_steps)
