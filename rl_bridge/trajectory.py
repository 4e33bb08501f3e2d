"""The plan tensor: layout, per-coordinate normalisation, geometric <-> temporal waypoints.

Shapes:
    ...: any leading batch dimensions.
    plan: (..., PLAN_DIM) = (..., 21), flat [x1, y1, ..., x10, y10, v], ego frame
          (x forward, y left) in metres, target speed v in m/s.
    path: (..., N_POINTS, 2) = (..., 10, 2), points at arc length 5, 10, ..., 50 m along the path.
    speed: (...,) in m/s.
    waypoints: (..., N_POINTS, 2), temporal variant (ablation): position every DT_TEMPORAL s;
          flat (..., 20) as the temporal planner generates it (``PLAN_SPACES``).
The ego sits at the origin at time 0 and arc length 0; neither is stored in the plan.
"""

from __future__ import annotations

import torch
from torch import Tensor

N_POINTS = 10  # path points per plan
POINT_SPACING = 5.0  # [m] arc length between path points
PLAN_DIM = 2 * N_POINTS + 1  # flat plan: 10 (x, y) points and the target speed
DT_TEMPORAL = 0.25  # [s] time between temporal waypoints
ARC_LENGTHS = tuple(POINT_SPACING * (i + 1) for i in range(N_POINTS))  # [m] 5, ..., 50
PLAN_SPACES = {"geometric": PLAN_DIM, "temporal": 2 * N_POINTS}  # what a planner generates


def split_plan(plan: Tensor) -> tuple[Tensor, Tensor]:
    """plan (..., 21) -> (path (..., 10, 2), speed (...,)); views, no copy."""
    if plan.shape[-1] != PLAN_DIM:
        raise ValueError(f"a plan has {PLAN_DIM} numbers in its last dimension, got {plan.shape}")
    return plan[..., : 2 * N_POINTS].unflatten(-1, (N_POINTS, 2)), plan[..., -1]


def join_plan(path: Tensor, speed: Tensor) -> Tensor:
    """(path (..., 10, 2), speed (...,)) -> plan (..., 21)."""
    if path.shape[-2:] != (N_POINTS, 2):
        raise ValueError(f"a path is ({N_POINTS}, 2) points, got {tuple(path.shape)}")
    return torch.cat([path.flatten(-2), speed.unsqueeze(-1)], dim=-1)


class Normalizer:
    """Per-coordinate z-score of plans (D numbers each, 21 geometric or 20 temporal): the bridge
    noise (c_t up to ~0.51) on the data's scale.

    A coordinate that barely varies in the data (e.g. x of a straight path) gets its std floored
    at `min_std` (metres or m/s): tiny deviations there must not become large normalised values.
    """

    def __init__(self, mean: Tensor, std: Tensor) -> None:
        if mean.ndim != 1 or mean.shape != std.shape:
            raise ValueError(f"mean and std must be (D,) alike, got {mean.shape}, {std.shape}")
        if not bool((std > 0).all()):
            raise ValueError("normaliser std must be positive")
        self.mean = mean.float()
        self.std = std.float()

    @classmethod
    def fit(cls, plans: Tensor, min_std: float = 0.1) -> Normalizer:
        """Fit on raw plans (N, D)."""
        if plans.ndim != 2 or plans.shape[0] < 2:
            raise ValueError(f"fit needs at least 2 plans of shape (N, D), got {plans.shape}")
        plans = plans.double()
        return cls(plans.mean(0), plans.std(0).clamp_min(min_std))

    @classmethod
    def identity(cls, dim: int = PLAN_DIM) -> Normalizer:
        """Mean 0, std 1: for random-weight benchmarks and tests."""
        return cls(torch.zeros(dim), torch.ones(dim))

    def normalize(self, plan: Tensor) -> Tensor:
        """Raw plan (..., D) -> normalised plan (..., D)."""
        return (plan - self.mean.to(plan)) / self.std.to(plan)

    def denormalize(self, plan: Tensor) -> Tensor:
        """Normalised plan (..., D) -> raw plan (..., D) in metres and m/s."""
        return plan * self.std.to(plan) + self.mean.to(plan)

    def state_dict(self) -> dict[str, Tensor]:
        return {"mean": self.mean.clone(), "std": self.std.clone()}

    @classmethod
    def from_state_dict(cls, state: dict[str, Tensor]) -> Normalizer:
        return cls(state["mean"], state["std"])


def _polyline(points: Tensor) -> tuple[Tensor, Tensor]:
    """Prepend the origin to points (..., M, 2); return vertices (..., M+1, 2), arc (..., M+1)."""
    origin = points.new_zeros((*points.shape[:-2], 1, 2))
    vertices = torch.cat([origin, points], dim=-2)
    seg = (vertices[..., 1:, :] - vertices[..., :-1, :]).norm(dim=-1)
    arc = torch.cat([seg.new_zeros((*seg.shape[:-1], 1)), seg.cumsum(-1)], dim=-1)
    return vertices, arc


def _interpolate(vertices: Tensor, arc: Tensor, query: Tensor) -> Tensor:
    """Points at arc lengths query (..., Q) along vertices (..., M+1, 2) with arc (..., M+1).

    Beyond the last vertex the last segment is extended: a short polyline still yields a full
    plan pointing where the vehicle was heading. A polyline of zero length points along +x.
    """
    n_seg = arc.shape[-1] - 1
    idx = (torch.searchsorted(arc.contiguous(), query.contiguous(), right=True) - 1).clamp(
        0, n_seg - 1
    )
    start = vertices.gather(-2, idx.unsqueeze(-1).expand(*idx.shape, 2))
    end = vertices.gather(-2, (idx + 1).unsqueeze(-1).expand(*idx.shape, 2))
    seg_len = arc.gather(-1, idx + 1) - arc.gather(-1, idx)
    direction = (end - start) / seg_len.clamp_min(1e-9).unsqueeze(-1)
    degenerate = (seg_len <= 1e-9).unsqueeze(-1)
    if bool(degenerate.any()):
        # Fall back on the whole polyline's last direction, then on +x.
        last = vertices[..., -1:, :].expand_as(start) - vertices[..., :1, :].expand_as(start)
        last_len = last.norm(dim=-1, keepdim=True)
        forward = torch.zeros_like(start)
        forward[..., 0] = 1.0
        fallback = torch.where(last_len > 1e-9, last / last_len.clamp_min(1e-9), forward)
        direction = torch.where(degenerate, fallback, direction)
    return start + direction * (query - arc.gather(-1, idx)).unsqueeze(-1)


def geometric_to_temporal(path: Tensor, speed: Tensor) -> Tensor:
    """Path (..., 10, 2) driven at constant speed (...,) -> positions every 0.25 s (..., 10, 2).

    Arc lengths are measured along the actual polyline (origin, then the points), so paths
    whose points are not exactly 5 m apart (network outputs) are still followed faithfully.
    """
    vertices, arc = _polyline(path)
    times = DT_TEMPORAL * torch.arange(1, N_POINTS + 1, dtype=path.dtype, device=path.device)
    query = speed.clamp_min(0.0).unsqueeze(-1) * times
    return _interpolate(vertices, arc, query)


def temporal_to_geometric(waypoints: Tensor) -> tuple[Tensor, Tensor]:
    """Positions every 0.25 s (..., 10, 2) -> (path (..., 10, 2), speed (...,)).

    The speed is the mean speed over the horizon (path length / 2.5 s), the one constant speed
    that covers the same distance; the path is resampled at arc length 5, ..., 50 m.
    """
    vertices, arc = _polyline(waypoints)
    query = torch.tensor(ARC_LENGTHS, dtype=waypoints.dtype, device=waypoints.device)
    query = query.expand(*waypoints.shape[:-2], N_POINTS)
    speed = arc[..., -1] / (DT_TEMPORAL * N_POINTS)
    return _interpolate(vertices, arc, query), speed


def to_geometric(plan: Tensor, space: str) -> Tensor:
    """A raw plan of ``space`` (..., PLAN_SPACES[space]) -> the geometric plan (..., 21) that the
    controller tracks: a temporal plan becomes its path and mean speed (``temporal_to_geometric``).
    """
    if space == "geometric":
        return plan
    if space != "temporal":
        raise ValueError(f"plan space must be one of {', '.join(PLAN_SPACES)}, got {space!r}")
    path, speed = temporal_to_geometric(plan.unflatten(-1, (N_POINTS, 2)))
    return join_plan(path, speed)
