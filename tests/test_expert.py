"""The expert succeeds on every family; eager crashes into oncoming traffic; keep times out."""

import numpy as np
import pytest

from envs.baselines import eager_planner, keep_planner
from envs.expert import Expert
from envs.plan import N_TEMPORAL, TEMPORAL_DT
from envs.rollout import run_episode
from envs.scenario import FAMILIES
from envs.seeds import seeds
from envs.wrappers import make_plan_env


@pytest.mark.parametrize("family", FAMILIES)
def test_expert_succeeds(family):
    env = make_plan_env(family)
    expert = Expert()
    for seed in seeds("eval", 2):
        m = run_episode(env, expert, seed, family)
        assert m.success, m
        assert m.plans_sanitized == 0


def test_eager_crashes_on_oncoming_and_keep_times_out_on_clear():
    eager = run_episode(make_plan_env("oncoming"), eager_planner(), seeds("eval", 1)[0], "oncoming")
    assert eager.collided and not eager.success
    keep = run_episode(make_plan_env("clear"), keep_planner(), seeds("eval", 1)[0], "clear")
    assert keep.timeout and not keep.collided and keep.route_completion < 100.0


def test_temporal_waypoints_follow_the_plan():
    env = make_plan_env("clear")
    env.reset(seed=5)
    plan, temporal = Expert().plan_with_temporal(env)
    assert plan.shape == (21,) and plan.dtype == np.float32
    assert temporal.shape == (N_TEMPORAL, 2) and temporal.dtype == np.float32
    steps = np.diff(np.vstack([[0.0, 0.0], temporal]), axis=0)
    travelled = np.hypot(steps[:, 0], steps[:, 1])
    speed = env.unwrapped.vehicle.speed
    assert np.all(travelled > 0.0)
    assert travelled[0] == pytest.approx(speed * TEMPORAL_DT, rel=0.2)
