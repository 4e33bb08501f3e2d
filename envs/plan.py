"""Plan layout and ego-frame geometry shared by the controller, the expert and the wrappers.

A plan is a float32 vector of ``PLAN_DIM = 21`` numbers ``[x1, y1, ..., x10, y10, v]``: ten path
points in the ego frame at arc lengths 5, 10, ..., 50 m from the ego, then the target speed [m/s].
Ego frame: origin at the ego centre, x forward along its heading, y to its LEFT (towards the
oncoming lane), metres. highway-env's world frame has y to the right of +x (screen coordinates,
heading grows clockwise), so the left axis of a vehicle with heading h is (sin h, -cos h).

The temporal variant (ablation) is ``N_TEMPORAL = 10`` ego-frame points every ``TEMPORAL_DT`` =
0.25 s, speed implicit.

Shapes: P = N_PATH_POINTS, D = 2 (x, y).
"""

from __future__ import annotations

import numpy as np

N_PATH_POINTS = 10
PATH_SPACING = 5.0  # [m] arc length between consecutive path points
PLAN_DIM = 2 * N_PATH_POINTS + 1
N_TEMPORAL = 10
TEMPORAL_DT = 0.25  # [s]
PATH_ARC = PATH_SPACING * np.arange(1, N_PATH_POINTS + 1)  # [m] (P,)


def split_plan(plan: np.ndarray) -> tuple[np.ndarray, float]:
    """plan: (21,) -> path (P, 2) in the ego frame [m], target speed [m/s]."""
    return plan[:-1].reshape(N_PATH_POINTS, 2), float(plan[-1])


def join_plan(path: np.ndarray, speed: float) -> np.ndarray:
    """path: (P, 2) ego frame [m], speed [m/s] -> plan (21,) float32."""
    return np.concatenate([path.reshape(-1), [speed]]).astype(np.float32)


def world_to_ego(points: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    """points: (..., 2) world [m] -> (..., 2) in the frame of a vehicle at origin (2,), heading."""
    c, s = np.cos(heading), np.sin(heading)
    d = points - origin
    x, y = d[..., 0], d[..., 1]
    out = np.empty_like(d)  # filled in place: np.stack costs as much as the maths here
    out[..., 0] = x * c + y * s
    out[..., 1] = x * s - y * c
    return out


def ego_to_world(points: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    """points: (..., 2) ego frame [m] -> (..., 2) world [m]; inverse of ``world_to_ego``."""
    c, s = np.cos(heading), np.sin(heading)
    x, y = points[..., 0], points[..., 1]
    return np.stack([origin[0] + x * c + y * s, origin[1] + x * s - y * c], axis=-1)


def resample_polyline(polyline: np.ndarray, arc: np.ndarray) -> np.ndarray:
    """polyline: (M, 2) -> (len(arc), 2) points at the given arc lengths from polyline[0].

    Beyond the polyline's end the last segment is extended straight, so a short path still yields
    every requested point.
    """
    seg = np.diff(polyline, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    x = np.interp(arc, cum, polyline[:, 0])
    y = np.interp(arc, cum, polyline[:, 1])
    beyond = arc > cum[-1]
    if beyond.any() and seg_len[-1] > 1e-9:
        direction = seg[-1] / seg_len[-1]
        extra = arc[beyond] - cum[-1]
        x[beyond] = polyline[-1, 0] + extra * direction[0]
        y[beyond] = polyline[-1, 1] + extra * direction[1]
    return np.stack([x, y], axis=-1)


def lane_change_path(
    position: np.ndarray, heading: float, target_y: float, length: float
) -> np.ndarray:
    """Ego-frame path (P, 2) from the ego pose to the lane centre ``target_y`` (world) [m].

    A cubic Hermite lateral profile over ``length`` metres of road starts with the ego's own
    heading and ends parallel to the (straight, +x) road, so the path is smooth whatever the ego's
    current offset and heading error.
    """
    u = np.linspace(0.0, PATH_ARC[-1] + 10.0, 61)  # [m] along the road
    tau = np.clip(u / length, 0.0, 1.0)
    e0 = position[1] - target_y
    slope0 = np.tan(np.clip(heading, -1.0, 1.0))
    h00 = 2 * tau**3 - 3 * tau**2 + 1
    h10 = tau**3 - 2 * tau**2 + tau
    y = target_y + e0 * h00 + slope0 * length * h10
    world = np.stack([position[0] + u, y], axis=-1)
    return resample_polyline(world_to_ego(world, position, heading), PATH_ARC)


def temporal_waypoints(
    plan: np.ndarray,
    speed: float,
    gain: float,
    accel_limits: tuple[float, float],
) -> np.ndarray:
    """The plan re-timed: (N_TEMPORAL, 2) ego-frame points every TEMPORAL_DT seconds.

    Speed follows the controller's law (proportional gain [1/s], saturated to accel_limits
    [m/s^2]) from ``speed`` towards the plan's target speed, and distance is laid along the path.
    """
    path, target = split_plan(plan)
    steps_per_point = 5
    dt = TEMPORAL_DT / steps_per_point
    v, s = speed, 0.0
    arc = np.empty(N_TEMPORAL)
    for k in range(N_TEMPORAL * steps_per_point):
        a = min(max(gain * (target - v), accel_limits[0]), accel_limits[1])
        v_next = max(v + a * dt, 0.0)
        s += 0.5 * (v + v_next) * dt
        v = v_next
        if (k + 1) % steps_per_point == 0:
            arc[k // steps_per_point] = s
    polyline = np.concatenate([np.zeros((1, 2)), path], axis=0)
    return resample_polyline(polyline, arc).astype(np.float32)
