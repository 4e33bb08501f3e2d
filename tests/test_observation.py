"""Token observation layout: ego row, ego-frame signs, sorting, range, padding."""

import numpy as np
import pytest

from envs.observation import (
    A_SCALE,
    N_FEATURES,
    N_TOKENS,
    RANGE_AHEAD,
    V_SCALE,
    X_SCALE,
    Y_SCALE,
    encode,
)
from envs.scenario import EGO_LANE_Y, ONCOMING_LANE_Y

EGO = np.array([100.0, EGO_LANE_Y, 20.0, 0.0, 0.0, 1.0])  # x, y, vx, vy, heading, accel


def test_shape_dtype_and_ego_row():
    obs = encode(EGO, np.zeros((0, 5)), route_left=0.75, time_left=0.5)
    assert obs.shape == (N_TOKENS, N_FEATURES) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[0], [1, 20 / V_SCALE, 1, 0, 0, 0.75, 0.5, 0.2, 0], atol=1e-6)
    assert not obs[1:].any()


def test_vehicle_rows_in_ego_frame_left_positive():
    lead = [130.0, EGO_LANE_Y, 8.0, 0.0, 0.0]
    oncoming = [200.0, ONCOMING_LANE_Y, -25.0, 0.0, np.pi]
    obs = encode(EGO, np.array([oncoming, lead]), 1.0, 1.0)
    # nearest first: the lead
    np.testing.assert_allclose(
        obs[1], [1, 30 / X_SCALE, 0, -12 / V_SCALE, 0, 1, 0, 0, 0], atol=1e-6
    )
    row = obs[2]
    assert row[1] == pytest.approx(100 / X_SCALE)
    assert row[2] == pytest.approx(4.0 / Y_SCALE)  # the oncoming lane is to the ego's left
    assert row[3] == pytest.approx(-45 / V_SCALE)
    assert row[5] == pytest.approx(-1.0) and row[7] == 1.0


def test_heading_and_offset_signs():
    # Heading -0.1 rad in highway-env (counter-clockwise on screen) is a left heading.
    ego = np.array([0.0, EGO_LANE_Y - 1.0, 20.0, 0.0, -0.1, 0.0])
    obs = encode(ego, np.zeros((0, 5)), 1.0, 1.0)
    assert obs[0, 3] == pytest.approx(np.sin(0.1), abs=1e-6)
    assert obs[0, 4] == pytest.approx(0.25)


def test_range_and_capacity():
    xs = [100.0 + 20.0 * i for i in range(14)] + [100.0 + RANGE_AHEAD + 1.0]
    others = np.array([[x, EGO_LANE_Y, 10.0, 0.0, 0.0] for x in xs])
    obs = encode(EGO, others, 1.0, 1.0)
    assert obs[:, 0].sum() == N_TOKENS  # ego + 10 slots, the rest dropped
    np.testing.assert_allclose(obs[1:, 1], [20.0 * i / X_SCALE for i in range(10)], atol=1e-6)
    far_only = encode(EGO, others[-1:], 1.0, 1.0)
    assert far_only[1:, 0].sum() == 0.0


def test_brake_lights_follow_the_rows_sorting():
    """Each vehicle row carries its own acceleration, also after sorting and range cuts."""
    far = [300.0, EGO_LANE_Y, 10.0, 0.0, 0.0]
    near = [130.0, EGO_LANE_Y, 4.0, 0.0, 0.0]
    gone = [100.0 + RANGE_AHEAD + 1.0, EGO_LANE_Y, 10.0, 0.0, 0.0]
    obs = encode(EGO, np.array([far, gone, near]), 1.0, 1.0, accels=np.array([1.5, 9.0, -1.0]))
    np.testing.assert_allclose(obs[1:3, 8], [-1.0 / A_SCALE, 1.5 / A_SCALE], atol=1e-6)
    assert not obs[3:, 8].any() and obs[0, 8] == 0.0


def test_env_observes_a_braking_column():
    """stop-and-go: while the column brakes, the observation shows the deceleration."""
    from envs.expert import Expert
    from envs.seeds import seeds
    from envs.wrappers import make_plan_env

    env, expert = make_plan_env("stop-and-go"), Expert()
    obs, _ = env.reset(seed=seeds("eval", 1)[0])
    base, done, braking = env.unwrapped, False, 0
    while not done:
        lead = base.other_accelerations().min()
        if lead < -0.5:  # a vehicle in range brakes: some row shows it
            braking += 1
            assert np.isclose(obs[1:, 8], lead / A_SCALE, atol=1e-6).any()
        obs, _, terminated, truncated, _ = env.step(expert(obs, env))
        done = terminated or truncated
    assert braking > 0
