"""Episode seed ranges, fixed in one place so demos, RL training and evaluation never share a seed.

``reset(seed=s)`` with the same scenario gives the same episode; these ranges decide which ``s``
each stage may use. ``check_disjoint`` runs at import, so an edit that makes ranges overlap fails
loudly instead of leaking evaluation episodes into training.
"""

from __future__ import annotations

import itertools

SEED_RANGES: dict[str, range] = {
    "demo": range(0, 100_000),
    "rl_train": range(100_000, 200_000),
    "validation": range(500_000, 600_000),  # fine-tuning's own evaluations: they choose best.pt
    "eval": range(1_000_000, 1_100_000),
}


def check_disjoint(ranges: dict[str, range]) -> None:
    """Raise ValueError naming the first pair of overlapping seed ranges."""
    items = sorted(ranges.items(), key=lambda kv: kv[1].start)
    for (name_a, a), (name_b, b) in itertools.pairwise(items):
        if a.stop > b.start:
            raise ValueError(f"seed ranges {name_a!r} {a} and {name_b!r} {b} overlap")


def seeds(stage: str, count: int, offset: int = 0) -> list[int]:
    """The first ``count`` seeds (after ``offset``) of a stage's range; raises past its end."""
    if stage not in SEED_RANGES:
        raise KeyError(f"unknown seed stage {stage!r}; stages: {', '.join(SEED_RANGES)}")
    r = SEED_RANGES[stage]
    if offset < 0 or count < 0 or offset + count > len(r):
        raise ValueError(f"{count} seeds at offset {offset} do not fit the {stage!r} range {r}")
    return list(r[offset : offset + count])


check_disjoint(SEED_RANGES)
