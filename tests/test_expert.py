"""The expert succeeds on every family; eager crashes into oncoming traffic; keep times out."""

import numpy as np
import pytest

from envs.baselines import eager_planner, keep_planner
from envs.expert import Expert
from envs.plan import N_TEMPORAL, TEMPORAL_DT
from envs.rollout import run_episode
from envs.scenario import FAMILIES, VEHICLE_LENGTH
from envs.seeds import seeds
from envs.traffic import StopProfile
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


def test_a_stopping_column_brakes_stands_and_moves_off():
    profile = StopProfile(speed=8.0, at=3.0, duration=4.0, decel=2.0, accel=1.0)
    assert [profile(t) for t in (0.0, 3.0, 5.0, 7.0, 9.0, 11.0, 13.0, 30.0)] == [
        8.0, 8.0, 4.0, 0.0, 0.0, 0.0, 2.0, 8.0]  # fmt: skip
    env = make_plan_env("stop-and-go")
    env.reset(seed=seeds("eval", 1)[0])
    base = env.unwrapped
    lead = base._others[0]
    start, dt, steps = lead.position[0], base.dt, 0
    speeds = []
    while base._control_steps * dt < 40.0:
        env.unwrapped.step(np.zeros(2))  # the ego brakes to a stop; only the traffic matters
        speeds.append(lead.speed)
        steps += 1
    p = lead._profile
    assert min(speeds) == 0.0 and speeds[-1] == p.speed  # it stood, then drove off again
    # distance: the cruise, both ramps and the standstill (the steps' trapezoids are exact but
    # for the few steps that straddle a kink of the speed curve)
    t = steps * dt
    ramp_down, ramp_up = p.speed / p.decel, p.speed / p.accel
    cruise = t - ramp_down - p.duration - ramp_up
    expected = p.speed * (cruise + 0.5 * ramp_down + 0.5 * ramp_up)
    assert lead.position[0] - start == pytest.approx(expected, abs=0.01)
    assert {v.speed for v in base._others[: base._n_leads]} == {lead.speed}  # one column


def test_the_expert_pulls_out_only_with_room_behind_the_lead():
    """stop-and-go: it stops far enough behind a standing column (IDM jam distance) to pass it
    at once, and never starts a lane change closer than pull_out_gap to the lead."""
    env, expert = make_plan_env("stop-and-go"), Expert()
    cfg = expert.config
    assert cfg.idm_min_gap > cfg.pull_out_gap
    for seed in seeds("eval", 3):
        env.reset(seed=seed)
        base, done = env.unwrapped, False
        while not done:
            was = expert._overtaking
            plan = expert(None, env)
            if expert._overtaking and not was:
                ego, lead = base.vehicle, base.others[0]
                assert lead.position[0] - ego.position[0] - VEHICLE_LENGTH >= cfg.pull_out_gap
            _, _, terminated, truncated, info = env.step(plan)
            done = terminated or truncated
        assert info["success"]


@pytest.mark.parametrize("family", ["clear", "parked", "stop-and-go"])
def test_oncoming_traffic_never_changes_a_demonstration(family):
    """The demo families' oncoming vehicles meet the ego long after its manoeuvre."""
    env, expert = make_plan_env(family), Expert()
    for seed in seeds("demo", 3):
        env.reset(seed=seed)
        done = False
        while not done:
            plan = expert(None, env)
            assert not expert.held_back
            _, _, terminated, truncated, _ = env.step(plan)
            done = terminated or truncated


@pytest.mark.parametrize("family", ["abort", "abort-hard"])
def test_abort_starts_mid_overtake_the_expert_aborts_and_eager_collides(family):
    seed = seeds("eval", 1)[0]
    env, expert = make_plan_env(family), Expert()
    obs, _ = env.reset(seed=seed)
    assert obs[0, 4] > 0.2  # the ego starts out of its lane (lateral offset in lane widths)
    plan = expert(None, env)
    assert expert.held_back and plan[-1] < env.unwrapped.vehicle.speed  # brakes and returns
    assert run_episode(env, Expert(), seed, family).success
    eager = run_episode(make_plan_env(family), eager_planner(), seed, family)
    assert eager.collided and eager.collision_kind == "head_on"


def test_the_expert_starts_no_overtake_while_the_column_brakes():
    """stop-and-go: the column brakes while the ego closes in; the expert follows it down."""
    env, expert = make_plan_env("stop-and-go"), Expert()
    for seed in seeds("eval", 4):
        env.reset(seed=seed)
        base, done = env.unwrapped, False
        while not done:
            braking = base.other_accelerations()[0] < -expert.config.braking_lead
            was = expert._overtaking
            plan = expert(None, env)
            if braking and not was:
                assert not expert._overtaking
            _, _, terminated, truncated, _ = env.step(plan)
            done = terminated or truncated
