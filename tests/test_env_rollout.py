"""Multi-process evaluation gives per-family summaries independent of the worker count."""

import pytest

from envs.baselines import keep_planner
from envs.metrics import SUMMARY_KEYS
from envs.rollout import evaluate


@pytest.mark.expensive
def test_evaluate_two_workers_matches_one(tmp_path):
    families = ["clear", "parked"]
    one = evaluate(keep_planner, families, episodes=2, workers=1)
    two = evaluate(keep_planner, families, episodes=2, workers=2, video_dir=tmp_path)
    assert one == two
    assert set(one["clear"]) == set(SUMMARY_KEYS) and one["clear"]["episodes"] == 2
    assert one["clear"]["success_rate"] == 0.0
    assert (tmp_path / "clear.gif").stat().st_size > 0


def test_evaluate_in_process():
    result = evaluate(keep_planner, ["clear"], episodes=1, workers=1)
    assert result["clear"]["episodes"] == 1 and result["clear"]["timeout_rate"] == 100.0
