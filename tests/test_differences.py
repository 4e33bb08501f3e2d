"""Paired differences between a sweep's planners (rl_bridge/report/differences.py), against
closed forms: the normal approximation of two binomials, and the degenerate interval of pairs
that differ by the same amount on every seed."""

from __future__ import annotations

import numpy as np
import pytest

from rl_bridge.errors import UserError
from rl_bridge.report.differences import difference_table, paired_difference


def _cell(metric: str, per_seed: dict[str, float], episodes: int = 200) -> dict:
    return {
        "episodes_per_seed": [episodes] * len(per_seed),
        metric: {"mean": float(np.mean(list(per_seed.values()))), "per_seed": per_seed},
    }


def test_one_seed_interval_is_two_binomials_errors():
    ref, other = _cell("success_rate", {"0": 90.0}), _cell("success_rate", {"0": 50.0})
    diff = paired_difference(ref, other, "success_rate", np.random.default_rng(0))
    half = 1.96 * 100 * np.sqrt((0.9 * 0.1 + 0.5 * 0.5) / 200)  # 8.1 points
    assert diff["mean"] == 40.0 and diff["per_seed"] == {"0": 40.0}
    lo, hi = diff["ci95"]
    assert lo == pytest.approx(40 - half, abs=1.0) and hi == pytest.approx(40 + half, abs=1.0)


def test_pairs_keep_the_seeds_together():
    """Seeds far apart but each 10 points ahead: paired, no spread at all (unpaired, the seeds'
    spread would swamp it); a seed only one side has is left out."""
    ref = _cell("driving_score", {"0": 80.0, "1": 90.0, "2": 100.0})
    other = _cell("driving_score", {"0": 70.0, "1": 80.0, "2": 90.0, "3": 0.0})
    diff = paired_difference(ref, other, "driving_score", np.random.default_rng(0))
    assert diff["ci95"] == [10.0, 10.0] and list(diff["per_seed"]) == ["0", "1", "2"]
    assert (
        paired_difference(
            ref, _cell("driving_score", {"5": 1.0}), "driving_score", np.random.default_rng(0)
        )
        is None
    )


def test_table_rows_and_a_bad_reference():
    def variant(seeds, planners):
        return {
            "seeds": seeds,
            "planners": {p: {"abort": _cell("success_rate", v)} for p, v in planners.items()},
            "sources": {p: [f"{p}-{s}.json" for s in seeds] for p in planners},
        }

    agg = {
        "bridge": variant([0, 1], {"finetuned": {"0": 96.0, "1": 92.0}}),
        "dagger": variant([0], {"pretrained": {"0": 85.0}}),
    }
    table = difference_table(agg, "bridge:finetuned").splitlines()
    assert table[0] == "| bridge, finetuned minus | paired seeds | abort |"
    assert table[2].startswith("| dagger, pretrained | 1 | +11.0 [") and table[2].endswith(
        "(+11.0) |"
    )
    assert len(table) == 3
    with pytest.raises(UserError, match=r"reference 'bridge:bc': allowed bridge:finetuned, dag"):
        difference_table(agg, "bridge:bc")
