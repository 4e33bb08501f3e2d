"""Paired differences between a sweep's planners: is one ahead of another by more than the seeds
and the episodes explain?

Two overlapping intervals do not say two planners tie, and two disjoint ones overstate the
evidence less than they seem to; the interval of the difference itself is the one to read. Per
family, over the seeds both planners have: the mean of (reference - other), with a 95 %
percentile interval from the two-level bootstrap of rl_bridge/report/sweep.py applied to pairs.
Each draw resamples the common seeds with replacement, one index for both sides (a seed's data
and pretraining are shared by the variants of that seed), and then, for a rate, each side's
episodes binomially. An interval above 0 says the reference is ahead.
"""

from __future__ import annotations

import numpy as np

from rl_bridge.errors import UserError
from rl_bridge.report.sweep import DRAWS, HEADERS, RATES, cell_rng, planner_rows, resampled


def paired_difference(
    reference: dict, other: dict, metric: str, rng: np.random.Generator, draws: int = DRAWS
) -> dict | None:
    """{"mean", "ci95", "per_seed"} of reference - other, two cells of ``aggregate_runs`` (one
    family each), over their common seeds; None when they have none."""
    ref, oth = _by_seed(reference, metric), _by_seed(other, metric)
    seeds = sorted(set(ref) & set(oth), key=int)
    if not seeds:
        return None
    pick = rng.integers(0, len(seeds), size=(draws, len(seeds)))
    a, b = ([side[s][0] for s in seeds] for side in (ref, oth))
    sa = resampled(a, _episodes(ref, seeds, metric), pick, rng)
    sb = resampled(b, _episodes(oth, seeds, metric), pick, rng)
    lo, hi = np.percentile((sa - sb).mean(axis=1), [2.5, 97.5])
    return {
        "mean": float(np.mean(np.subtract(a, b))),
        "ci95": [float(lo), float(hi)],
        "per_seed": {s: x - y for s, x, y in zip(seeds, a, b, strict=True)},
    }


def _by_seed(cell: dict, metric: str) -> dict[str, tuple[float, int]]:
    """seed -> (value, episodes) of one cell; the episodes are listed in the seeds' order."""
    values = cell[metric]["per_seed"]
    episodes = cell["episodes_per_seed"]
    return {seed: (float(v), n) for (seed, v), n in zip(values.items(), episodes, strict=True)}


def _episodes(side: dict, seeds: list[str], metric: str) -> list[int] | None:
    """The seeds' episode counts for a rate (its episodes are resampled too), else None."""
    return [side[s][1] for s in seeds] if metric in RATES else None


def difference_table(agg: dict, reference: str, metric: str = "success_rate") -> str:
    """Markdown: one row per planner (``planner_rows``) other than ``reference``
    ("VARIANT:PLANNER", e.g. "bridge:finetuned"), one column per family of the reference:
    reference - row, mean [95 % CI] (each common seed's difference); "-" where the two share no
    seed or the row lacks the family."""
    if metric not in HEADERS:
        raise UserError(f"metric {metric!r}: allowed {', '.join(HEADERS)}")
    rows = planner_rows(agg)
    named = {f"{v}:{planner}": table for variants, planner, table, _ in rows for v in variants}
    if reference not in named:
        raise UserError(f"reference {reference!r}: allowed {', '.join(named)}")
    ref_table = named[reference]
    families = list(ref_table)
    lines = [
        f"| {reference.replace(':', ', ')} minus | paired seeds | {' | '.join(families)} |",
        "|---" * (len(families) + 2) + "|",
    ]
    for variants, planner, table, _ in rows:
        if table is ref_table:
            continue
        cells, seeds = [], set()
        for family in families:
            rng = cell_rng(reference, variants[0], planner, family, metric, "difference")
            diff = (
                paired_difference(ref_table[family], table[family], metric, rng)
                if family in table
                else None
            )
            if diff is None:
                cells.append("-")
                continue
            seeds |= set(diff["per_seed"])
            lo, hi = diff["ci95"]
            each = ", ".join(f"{v:+.1f}" for v in diff["per_seed"].values())
            cells.append(f"{diff['mean']:+.1f} [{lo:+.1f}, {hi:+.1f}] ({each})")
        lines.append(f"| {' = '.join(variants)}, {planner} | {len(seeds)} | {' | '.join(cells)} |")
    return "\n".join(lines)
