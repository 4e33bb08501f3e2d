"""Metric definitions on hand-made episodes, and collision kinds in closed loop."""

import math
from collections.abc import Callable

import numpy as np
import pytest

from envs.baselines import eager_planner
from envs.metrics import (
    KIND_RATE_KEYS,
    ONCOMING_TIME_LIMIT,
    SUMMARY_KEYS,
    TTC_CAP,
    EpisodeAccumulator,
    EpisodeMetrics,
    aggregate,
    classify_collision,
    driving_score,
    markdown_table,
    time_to_collision,
)
from envs.rollout import evaluate
from envs.wrappers import fallback_plan


def _info(**overrides):
    info = dict(
        success=True,
        collided=False,
        offroad=False,
        timeout=False,
        route_completion=100.0,
        driving_score=100.0,
        efficiency=80.0,
        comfort=90.0,
        oncoming_time=5.0,
        min_ttc=3.0,
        elapsed=40.0,
        plans_nonfinite=0,
        plans_clipped=0,
    )
    info.update(overrides)
    return info


def test_driving_score_penalties():
    assert driving_score(100.0, False, False, 1.0) == 100.0
    assert driving_score(50.0, True, False, 0.0) == pytest.approx(30.0)
    assert driving_score(50.0, False, True, 0.0) == pytest.approx(32.5)
    assert driving_score(80.0, True, True, ONCOMING_TIME_LIMIT + 1) == pytest.approx(
        80.0 * 0.6 * 0.65 * 0.7
    )


def test_aggregate_hand_made_episodes():
    eps = [
        EpisodeMetrics.from_info(_info(), "clear", 1),
        EpisodeMetrics.from_info(
            _info(
                success=False,
                collided=True,
                route_completion=40.0,
                driving_score=24.0,
                plans_clipped=2,
            ),
            "clear",
            2,
        ),
        EpisodeMetrics.from_info(
            _info(success=False, timeout=True, route_completion=60.0, driving_score=60.0),
            "clear",
            3,
        ),
        EpisodeMetrics.from_info(_info(plans_nonfinite=1), "clear", 4),
    ]
    assert eps[1].plans_sanitized == 2 and eps[3].plans_sanitized == 1
    agg = aggregate(eps)
    assert agg["episodes"] == 4
    assert agg["success_rate"] == 50.0
    assert agg["collision_rate"] == 25.0 and agg["timeout_rate"] == 25.0
    assert agg["route_completion"] == pytest.approx(75.0)
    assert agg["driving_score"] == pytest.approx(71.0)
    table = markdown_table({"clear": agg})
    assert table.count("\n") == 2 and "| clear | 50.0 |" in table
    assert math.isnan(aggregate([])["success_rate"])


def test_accumulator_comfort_efficiency_and_oncoming_time():
    acc = EpisodeAccumulator(speed_limit=20.0)
    acc.update(0.1, 20.0, 1.0, 0.0, 0.0, False, 5.0)
    acc.update(0.1, 10.0, -6.0, 0.0, 0.0, True, 2.0)  # brakes too hard
    acc.update(0.1, 10.0, 0.0, 20.0, 0.0, True, 7.0)  # jerk too high
    acc.update(0.1, 10.0, 0.0, 0.0, 1.2, False, 9.0)  # yaw rate too high
    assert acc.comfort == pytest.approx(25.0)
    assert acc.efficiency == pytest.approx(62.5)
    assert acc.oncoming_time == pytest.approx(0.2)
    assert acc.min_ttc == 2.0


def test_time_to_collision():
    ego = np.array([0.0, 4.0, 20.0, 0.0])
    others = np.array(
        [
            [35.0, 4.0, 10.0, 0.0],  # same lane, closing at 10 m/s, gap 30 m -> 3 s
            [20.0, 0.0, -20.0, 0.0],  # other lane: no lateral overlap
            [-20.0, 4.0, 30.0, 0.0],  # behind
        ]
    )
    assert time_to_collision(ego, others, 5.0, 2.0) == pytest.approx(3.0)
    assert time_to_collision(ego, others[1:], 5.0, 2.0) == TTC_CAP


def _straight_ahead() -> Callable:
    """A planner that never steers or brakes: it drives into whatever is ahead in its lane."""
    return lambda obs, env: fallback_plan(25.0)


def test_collisions_are_told_apart_by_kind():
    """Driving blind into the oncoming lane is head-on; never braking behind a lead, rear-end."""
    eager = evaluate(eager_planner, ["oncoming"], episodes=4, workers=1)["oncoming"]
    assert eager["collision_rate"] == eager["head_on_rate"] == 100.0
    blind = evaluate(_straight_ahead, ["parked"], episodes=3, workers=1)["parked"]
    assert blind["collision_rate"] == blind["rear_end_rate"] == 100.0
    for summary in (eager, blind):
        kinds = sum(summary[k] for k in KIND_RATE_KEYS.values())
        assert kinds == summary["collision_rate"]


def test_classify_collision():
    assert classify_collision(100.0, True, 110.0, oncoming=True) == "head_on"
    assert classify_collision(100.0, True, 106.0, oncoming=False) == "rear_end"
    # cutting back in on a lead that is still beside or behind the ego's centre
    assert classify_collision(100.0, True, 98.0, oncoming=False) == "other"
    assert classify_collision(100.0, False, 103.0, oncoming=False) == "other"


def test_results_without_kind_rates_still_print():
    old = {"clear": {k: 1.0 for k in SUMMARY_KEYS if k not in KIND_RATE_KEYS.values()}}
    assert "| clear | 1.0 | 1.0 | 1.0 | 1.0 | - | - | - |" in markdown_table(old)
