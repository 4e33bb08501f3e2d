"""A sweep's results over seeds: a table of means with 95 % intervals, the per-seed values, the
cost of each variant, and learning curves with a band over seeds (Markdown, JSON, PNG).

Intervals: a two-level bootstrap over seeds and episodes, percentile method, 10,000 draws from a
generator of the cell's own, seeded from its variant, planner, family and metric, so a cell's
interval does not depend on which other cells the sweep holds or their order. Each draw resamples
the seeds with replacement and then, for a rate (success, collision), each drawn seed's episodes:
k ~ Binomial(n, p_seed) of its n episodes. The JSONs hold rates per seed, and those are all the
episodes' outcomes a rate needs. The driving score is a mean of per-episode scores the JSONs do
not keep, so its interval resamples seeds only. With 3 seeds the seed level dominates; the
interval says how far another 3 seeds could land, not a standard error of the episodes alone.
"""

from __future__ import annotations

import json
import os
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from envs import FAMILIES
from rl_bridge.errors import UserError
from rl_bridge.report.sweep_runs import RunResult, load_runs

# episode fractions [%]: two-level bootstrap; the collisions by kind are what issue 35's
# targets bound (rear-end and head-on, each at most 1 %)
RATES = ("success_rate", "collision_rate", "rear_end_rate", "head_on_rate")
MEANS = ("driving_score",)  # per-episode means: seeds-only bootstrap
DRAWS = 10_000
HEADERS = {
    "success_rate": "success [%]",
    "collision_rate": "collision [%]",
    "rear_end_rate": "rear-end [%]",
    "head_on_rate": "head-on [%]",
    "driving_score": "driving score",
}


def cell_rng(*names: str) -> np.random.Generator:
    """A cell's own generator: its interval is the same whatever else the sweep holds."""
    return np.random.default_rng(zlib.crc32("/".join(names).encode()))


def bootstrap_interval(
    values: Sequence[float],
    episodes: Sequence[int] | None,
    rng: np.random.Generator,
    draws: int = DRAWS,
) -> tuple[float, float]:
    """95 % percentile interval of the mean over seeds; ``values`` per seed, in % for a rate
    (with its ``episodes`` per seed: episodes are resampled too) or any mean (``None``)."""
    pick = rng.integers(0, len(values), size=(draws, len(values)))
    lo, hi = np.percentile(resampled(values, episodes, pick, rng).mean(axis=1), [2.5, 97.5])
    return float(lo), float(hi)


def resampled(
    values: Sequence[float],
    episodes: Sequence[int] | None,
    pick: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """(draws, seeds) values of the seeds drawn in ``pick``; for a rate (with its ``episodes``)
    each drawn seed's episodes drawn again: k ~ Binomial(n, p_seed)."""
    v = np.asarray(values, dtype=np.float64)
    if episodes is None:
        return v[pick]
    n = np.asarray(episodes)[pick]
    return 100.0 * rng.binomial(n, np.clip(v[pick] / 100.0, 0.0, 1.0)) / n


def _families(runs: Sequence[RunResult]) -> list[str]:
    seen = {f for r in runs for ev in r.evals.values() for f in ev}
    return [f for f in FAMILIES if f in seen] + sorted(seen - set(FAMILIES))


def aggregate_runs(runs: Sequence[RunResult]) -> dict:
    """variant -> {"seeds", "planners": {planner: {family: {metric: {mean, ci, per_seed}},
    "episodes"}}, "sources": {planner: evaluation file per seed}, "finetune_wall_s",
    "finetune_plans"}, variants in first-seen order."""
    out: dict = {}
    for variant in dict.fromkeys(r.variant for r in runs):
        mine = sorted((r for r in runs if r.variant == variant), key=lambda r: r.seed)
        planners: dict = {}
        for planner in dict.fromkeys(p for r in mine for p in r.evals):
            with_it = [r for r in mine if planner in r.evals]
            table = {}
            for family in _families(with_it):
                if any(family not in r.evals[planner] for r in with_it):
                    continue  # a family some seeds were not evaluated on
                rows = [(r.seed, r.evals[planner][family]) for r in with_it]
                episodes = [int(s["episodes"]) for _, s in rows]
                cell: dict = {"episodes_per_seed": episodes}
                for metric in (*RATES, *MEANS):
                    values = [float(s[metric]) for _, s in rows]
                    ci = bootstrap_interval(
                        values,
                        episodes if metric in RATES else None,
                        cell_rng(variant, planner, family, metric),
                    )
                    cell[metric] = {
                        "mean": float(np.mean(values)),
                        "ci95": list(ci),
                        "per_seed": {str(seed): s[metric] for seed, s in rows},
                    }
                table[family] = cell
            planners[planner] = table
        walls = [r.finetune_wall_s for r in mine if r.finetune_wall_s is not None]
        plans = [r.finetune_plans for r in mine if r.finetune_plans is not None]
        out[variant] = {
            "seeds": [r.seed for r in mine],
            "planners": planners,
            "sources": {p: [r.sources[p] for r in mine if p in r.sources] for p in planners},
            "finetune_wall_s": float(np.mean(walls)) if walls else None,
            "finetune_plans": int(np.mean(plans)) if plans else None,
        }
    return out


def _cell(stat: dict) -> str:
    lo, hi = stat["ci95"]
    seeds = ", ".join(f"{v:.1f}" for v in stat["per_seed"].values())
    return f"{stat['mean']:.1f} [{lo:.1f}, {hi:.1f}] ({seeds})"


def _table_families(agg: dict) -> list[str]:
    return list(
        dict.fromkeys(f for v in agg.values() for table in v["planners"].values() for f in table)
    )


def sweep_table(agg: dict) -> str:
    """Markdown: one row per (family, variant, planner); mean [95 % CI] (each seed's value)."""
    metrics = (*RATES, *MEANS)
    header = "| family | variant | planner | " + " | ".join(HEADERS[m] for m in metrics)
    header += " | seeds x episodes |"
    rows = [header, "|---" * (len(metrics) + 4) + "|"]
    families = _table_families(agg)
    for family in families:
        for variant, v in agg.items():
            for planner, table in v["planners"].items():
                if family not in table:
                    continue
                cell = table[family]
                stats = " | ".join(_cell(cell[m]) for m in metrics)
                eps = cell["episodes_per_seed"]
                rows.append(
                    f"| {family} | {variant} | {planner} | {stats} | {len(eps)} x {eps[0]} |"
                )
    return "\n".join(rows)


def planner_rows(agg: dict) -> list[tuple[list[str], str, dict, int]]:
    """One row per planner of ``aggregate_runs``: (the variants that share it, the planner's
    name, its {family: cell} table, its number of seeds). Variants that share a planner's
    evaluation files (the bridge variants' one imitation planner per seed) share its row."""
    rows: dict[tuple, tuple[list[str], str, dict, int]] = {}
    for variant, v in agg.items():
        for planner, table in v["planners"].items():
            key = (planner, tuple(v["sources"][planner]))
            if key in rows:
                rows[key][0].append(variant)
            else:
                rows[key] = ([variant], planner, table, len(v["seeds"]))
    return list(rows.values())


def summary_table(agg: dict, metric: str = "success_rate", per_seed: bool = False) -> str:
    """Markdown: one row per planner (``planner_rows``), one column per family, "mean [95 % CI]"
    of ``metric`` (and each seed's value, with ``per_seed``)."""
    if metric not in HEADERS:
        raise UserError(f"metric {metric!r}: allowed {', '.join(HEADERS)}")
    families = _table_families(agg)
    lines = [
        f"| planner | seeds | {' | '.join(families)} |",
        "|---" * (len(families) + 2) + "|",
    ]
    for variants, planner, table, n_seeds in planner_rows(agg):
        texts = []
        for family in families:
            if family in table and per_seed:
                texts.append(_cell(table[family][metric]))
            elif family in table:
                lo, hi = table[family][metric]["ci95"]
                texts.append(f"{table[family][metric]['mean']:.1f} [{lo:.1f}, {hi:.1f}]")
            else:
                texts.append("-")
        lines.append(f"| {' = '.join(variants)}, {planner} | {n_seeds} | {' | '.join(texts)} |")
    return "\n".join(lines)


def cost_table(agg: dict) -> str:
    rows = [
        "| variant | seeds | fine-tuning plans | fine-tuning wall time [s] |",
        "|---|---|---|---|",
    ]
    for variant, v in agg.items():
        wall = f"{v['finetune_wall_s']:.0f}" if v["finetune_wall_s"] is not None else "-"
        plans = f"{v['finetune_plans']:,}" if v["finetune_plans"] is not None else "-"
        rows.append(f"| {variant} | {', '.join(map(str, v['seeds']))} | {plans} | {wall} |")
    return "\n".join(rows)


def plot_sweep_success(agg: dict, planner: str, path: Path) -> None:
    """Bars: mean success per family and variant, 95 % interval as error bars, seeds as dots."""
    variants = [v for v in agg if planner in agg[v]["planners"]]
    families = list(dict.fromkeys(f for v in variants for f in agg[v]["planners"][planner]))
    fig = Figure(figsize=(max(5.0, 1.2 + 0.45 * len(families) * (len(variants) + 1)), 3.4))
    ax = fig.subplots()
    width = 0.8 / max(len(variants), 1)
    x = np.arange(len(families))
    for i, variant in enumerate(variants):
        table = agg[variant]["planners"][planner]
        offset = x + (i - (len(variants) - 1) / 2) * width
        stats = [table[f]["success_rate"] if f in table else None for f in families]
        means = [s["mean"] if s else np.nan for s in stats]
        err = np.array([[s["mean"] - s["ci95"][0], s["ci95"][1] - s["mean"]] if s else [0, 0]
                        for s in stats]).T  # fmt: skip
        ax.bar(offset, means, width, yerr=err, capsize=2, label=variant)
        for xo, s in zip(offset, stats, strict=True):
            if s:
                ax.plot([xo] * len(s["per_seed"]), list(s["per_seed"].values()), "k.", ms=3)
    ax.set_xticks(x, families)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success [%]")
    ax.set_title(f"{planner}: mean over seeds, 95 % bootstrap interval, dots = seeds", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    fig.savefig(path, dpi=120, bbox_inches="tight")


def seed_curves(runs: Sequence[RunResult], tag: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """variant -> (plans, values (seeds, points)) of one TensorBoard tag of the fine-tuning runs,
    on the plan counts every seed logged."""
    out = {}
    for variant in dict.fromkeys(r.variant for r in runs):
        series = []
        for r in runs:
            if r.variant == variant and tag in r.curves:
                series.append(dict(zip(*r.curves[tag], strict=True)))
        if not series:
            continue
        steps = sorted(set.intersection(*(set(s) for s in series)))
        out[variant] = (np.array(steps), np.array([[s[t] for t in steps] for s in series]))
    return out


def plot_sweep_curves(runs: Sequence[RunResult], families: Sequence[str], path: Path) -> bool:
    """Validation success during fine-tuning per family: mean over seeds, band = min..max."""
    panels = [(f, seed_curves(runs, f"eval/success_rate_{f}")) for f in families]
    panels = [(f, c) for f, c in panels if c]
    if not panels:
        return False
    fig = Figure(figsize=(4.2 * len(panels), 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (family, curves) in zip(axes, panels, strict=True):
        for variant, (steps, values) in curves.items():
            (line,) = ax.plot(steps, values.mean(0), label=f"{variant} ({len(values)} seeds)")
            ax.fill_between(steps, values.min(0), values.max(0), color=line.get_color(), alpha=0.2)
        ax.set_title(f"validation success, {family} [%]", fontsize=9)
        ax.set_xlabel("plans collected", fontsize=8)
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7)
    fig.savefig(path, dpi=110)
    return True


def sweep_cost_s(runs: Sequence[RunResult]) -> float:
    """[s] wall time of every stage and evaluation the finished runs used, each shared one counted
    once (its longest time, where two sessions ran it). From the runs' ``run.json``, so stages
    kept outside the sweep directory (``stages:``) and runs restored from a ledger count."""
    costs: dict[str, float] = {}
    for run in runs:
        for name, wall in run.costs.items():
            costs[name] = max(wall, costs.get(name, 0.0))
    return sum(costs.values())


def _episodes_note(agg: dict) -> str:
    counts = {
        n
        for v in agg.values()
        for table in v["planners"].values()
        for cell in table.values()
        for n in cell["episodes_per_seed"]
    }
    return f"{' or '.join(map(str, sorted(counts)))} episodes per family and seed"


def write_sweep_report(sweep_dir: str | Path, out_dir: str | Path | None = None) -> Path:
    """results.md, results.json, success_<planner>.png and curves.png for a sweep directory."""
    runs = load_runs(sweep_dir)
    out = Path(out_dir) if out_dir is not None else Path(sweep_dir) / "report"
    out.mkdir(parents=True, exist_ok=True)
    agg = aggregate_runs(runs)
    (out / "results.json").write_text(json.dumps(agg, indent=2) + "\n")
    planners = list(dict.fromkeys(p for v in agg.values() for p in v["planners"]))
    lines = [
        f"# Sweep {Path(sweep_dir)}",
        "",
        "Mean over seeds [95 % interval] (each seed's value). Success and collision: a bootstrap "
        "over seeds and episodes; driving score: over seeds (rl_bridge/report/sweep.py). "
        "Evaluation seeds, deterministic planners.",
        "",
        f"Success [%], mean over seeds [95 % interval], {_episodes_note(agg)}:",
        "",
        summary_table(agg),
        "",
        "Every metric with each seed's value:",
        "",
        sweep_table(agg),
        "",
        "## Cost",
        "",
        cost_table(agg),
        "",
        f"The whole sweep so far: {sweep_cost_s(runs) / 3600:.2f} h of wall time, as the "
        f"sessions that ran its stages timed them (this machine has {os.cpu_count()} CPUs; every "
        "stage uses all of them), shared stages counted once.",
        "",
    ]
    for planner in planners:
        png = out / f"success_{planner}.png"
        plot_sweep_success(agg, planner, png)
        lines += [f"![success, {planner}]({png.name})", ""]
    if plot_sweep_curves(runs, _families(runs), out / "curves.png"):
        lines += [
            "## Fine-tuning curves",
            "",
            "![validation success during fine-tuning](curves.png)",
            "",
            "Lines: mean over seeds; bands: the lowest to the highest seed.",
        ]
    report = out / "results.md"
    report.write_text("\n".join(lines).rstrip() + "\n")
    return report
