"""Tracking controller: exact curvature inversion, convergence onto a path, saturation."""

import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

from envs.control import ControllerConfig, PlanTracker, lookahead_point, steering_for_curvature
from envs.plan import PATH_ARC, join_plan


def _drive(tracker: PlanTracker, vehicle: Vehicle, steps: int, dt: float = 0.1) -> None:
    for _ in range(steps):
        accel, steer = tracker.control(vehicle.position, vehicle.heading, vehicle.speed, dt)
        vehicle.act({"acceleration": accel, "steering": steer})
        vehicle.step(dt)


@pytest.mark.parametrize("kappa", [-0.05, -0.01, 0.0, 0.02, 0.08])
def test_steering_gives_requested_curvature(kappa):
    delta = steering_for_curvature(kappa)
    beta = np.arctan(np.tan(delta) / 2)
    assert np.sin(beta) / (Vehicle.LENGTH / 2) == pytest.approx(kappa, abs=1e-9)


def test_tracker_converges_to_straight_path_and_speed():
    # Ego 1.5 m to the left of a straight path (world y grows to the right), plan at 20 m/s.
    vehicle = Vehicle(None, np.array([0.0, 2.5]), heading=0.0, speed=15.0)
    tracker = PlanTracker()
    for _ in range(8):
        # Replan every 0.5 s along world y = 4 (as the expert does for the ego lane).
        rel = np.stack([PATH_ARC, np.full(10, vehicle.position[1] - 4.0)], axis=-1)
        tracker.set_plan(join_plan(rel, 20.0), vehicle.position.copy(), 0.0)
        _drive(tracker, vehicle, 5)
    assert vehicle.position[1] == pytest.approx(4.0, abs=0.15)
    assert abs(vehicle.heading) < 0.02
    assert vehicle.speed == pytest.approx(20.0, abs=0.3)


def test_commands_are_saturated():
    cfg = ControllerConfig()
    tracker = PlanTracker(cfg)
    sharp_left = np.stack([PATH_ARC, np.full(10, 20.0)], axis=-1)
    tracker.set_plan(join_plan(sharp_left, 40.0), np.zeros(2), 0.0)
    accels = []
    for _ in range(5):
        accel, steer = tracker.control(np.zeros(2), 0.0, 5.0, 0.1)
        accels.append(accel)
        assert abs(steer) <= cfg.steering_max + 1e-12
        assert steer < 0.0  # left turn is negative highway-env steering
    assert max(accels) <= cfg.accel_max
    assert np.diff([0.0, *accels]).max() <= cfg.jerk_max * 0.1 + 1e-9  # jerk-limited ramp
    action = tracker.action(np.zeros(2), 0.0, 5.0, 0.1)
    assert action.dtype == np.float32 and np.all(np.abs(action) <= 1.0)


def test_never_brakes_into_reverse():
    tracker = PlanTracker()
    tracker.set_plan(join_plan(np.stack([PATH_ARC, np.zeros(10)], -1), 0.0), np.zeros(2), 0.0)
    for _ in range(10):
        accel, _ = tracker.control(np.zeros(2), 0.0, 0.05, 0.1)
    assert accel >= -0.05 / 0.1


def test_lookahead_point_handles_short_and_degenerate_paths():
    short = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 1.0]])
    target = lookahead_point(short, 10.0)
    assert np.hypot(*target) == pytest.approx(10.0)
    assert target[1] > 1.0  # extends the last segment's direction
    degenerate = np.zeros((11, 2))
    np.testing.assert_allclose(lookahead_point(degenerate, 8.0), [8.0, 0.0])
