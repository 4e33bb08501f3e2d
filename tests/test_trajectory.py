"""Plan layout, normalisation and geometric <-> temporal waypoint conversion."""

from __future__ import annotations

import math

import pytest
import torch

from rl_bridge.trajectory import (
    ARC_LENGTHS,
    N_POINTS,
    PLAN_DIM,
    Normalizer,
    geometric_to_temporal,
    join_plan,
    split_plan,
    temporal_to_geometric,
)


def _straight(batch: tuple[int, ...] = ()) -> torch.Tensor:
    x = torch.tensor(ARC_LENGTHS)
    return torch.stack([x, torch.zeros_like(x)], -1).expand(*batch, N_POINTS, 2)


def test_layout_constants() -> None:
    assert (N_POINTS, PLAN_DIM) == (10, 21)
    assert ARC_LENGTHS[0] == 5.0 and ARC_LENGTHS[-1] == 50.0


def test_split_and_join_round_trip() -> None:
    plan = torch.randn(4, 3, PLAN_DIM)
    path, speed = split_plan(plan)
    assert path.shape == (4, 3, N_POINTS, 2) and speed.shape == (4, 3)
    assert torch.equal(path[..., 0, :], plan[..., :2]) and torch.equal(speed, plan[..., -1])
    assert torch.equal(join_plan(path, speed), plan)
    with pytest.raises(ValueError):
        split_plan(torch.zeros(4, 20))


def test_normalizer_round_trip_floor_and_state_dict() -> None:
    gen = torch.Generator().manual_seed(0)
    plans = 3.0 + 2.0 * torch.randn(500, PLAN_DIM, generator=gen)
    plans[:, 0] = 5.0  # a coordinate that never varies
    norm = Normalizer.fit(plans, min_std=0.1)
    assert norm.std[0] == pytest.approx(0.1)
    z = norm.normalize(plans)
    assert z[:, 1:].mean(0).abs().max() < 1e-4 and (z[:, 1:].std(0) - 1).abs().max() < 1e-4
    torch.testing.assert_close(norm.denormalize(z), plans)
    restored = Normalizer.from_state_dict(norm.state_dict())
    assert torch.equal(restored.mean, norm.mean) and torch.equal(restored.std, norm.std)
    assert all(isinstance(v, torch.Tensor) for v in norm.state_dict().values())


def test_straight_path_at_constant_speed() -> None:
    waypoints = geometric_to_temporal(_straight((2,)), torch.tensor([10.0, 30.0]))
    times = 0.25 * torch.arange(1, 11)
    torch.testing.assert_close(waypoints[0, :, 0], 10.0 * times)
    torch.testing.assert_close(waypoints[1, :, 0], 30.0 * times)  # beyond 50 m: extrapolated
    assert bool((waypoints[..., 1] == 0).all())
    path, speed = temporal_to_geometric(waypoints)
    torch.testing.assert_close(path, _straight((2,)))
    torch.testing.assert_close(speed, torch.tensor([10.0, 30.0]))


def test_bent_path_round_trip_when_the_horizon_covers_it() -> None:
    """A path of 5 m segments that turns by 30 deg, driven at 20 m/s (50 m in 2.5 s)."""
    heading = torch.tensor([0.0] * 5 + [math.pi / 6] * 5)
    steps = 5.0 * torch.stack([heading.cos(), heading.sin()], -1)
    path = steps.cumsum(0)
    waypoints = geometric_to_temporal(path, torch.tensor(20.0))
    torch.testing.assert_close(waypoints, path)
    back, speed = temporal_to_geometric(waypoints)
    torch.testing.assert_close(back, path)
    assert float(speed) == pytest.approx(20.0)
    slow = geometric_to_temporal(path, torch.tensor(8.0))  # 2 m every 0.25 s
    torch.testing.assert_close(slow[:5, 0], 2.0 * torch.arange(1.0, 6.0))


def test_stationary_vehicle_gives_a_forward_path_and_zero_speed() -> None:
    path, speed = temporal_to_geometric(torch.zeros(3, N_POINTS, 2))
    torch.testing.assert_close(path, _straight((3,)))
    assert bool((speed == 0).all())
    waypoints = geometric_to_temporal(_straight(), torch.tensor(0.0))
    assert bool((waypoints == 0).all())
