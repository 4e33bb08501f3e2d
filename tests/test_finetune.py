"""Choosing best.pt: only the training families count, never the held-out one."""

from __future__ import annotations

from rl_bridge.train.finetune import selection_score


def test_held_out_family_never_chooses_the_checkpoint():
    results = {
        "clear": {"success_rate": 100.0},
        "oncoming": {"success_rate": 90.0},
        "oncoming-hard": {"success_rate": 0.0},
    }
    assert selection_score(results, ["oncoming", "clear", "parked"]) == 95.0
    results["oncoming-hard"]["success_rate"] = 100.0
    assert selection_score(results, ["oncoming", "clear", "parked"]) == 95.0
