"""Plan tracking: pure pursuit on the path, proportional speed control, saturated.

The expert and every learned policy drive through this controller, so plans are compared on equal
terms. A plan arrives in the ego frame of the moment it was made; ``PlanTracker.set_plan`` fixes
it in the world frame, and each control step pursues it from the ego's current pose, so the path
stays valid while the ego moves along it for ``control_steps`` steps.

Vehicle model (highway-env ``Vehicle``): kinematic bicycle about the centre, slip angle
beta = atan(tan(delta) / 2), yaw rate = v sin(beta) / (L / 2). A path curvature kappa therefore
needs sin(beta) = kappa L / 2, which ``steering_for_curvature`` inverts exactly.
Steering in highway-env is clockwise (rightward) positive; the ego frame is left positive.

Shapes: P = number of path points (10 for a plan), D = 2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from envs.plan import ego_to_world, split_plan, world_to_ego
from envs.scenario import VEHICLE_LENGTH


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and saturation limits of the tracking controller."""

    speed_gain: float = field(default=1.5, metadata={"help": "[1/s] accel = gain * speed error"})
    accel_min: float = field(default=-6.0, metadata={"help": "[m/s^2] hardest braking"})
    accel_max: float = field(default=3.0, metadata={"help": "[m/s^2] strongest acceleration"})
    jerk_max: float = field(default=15.0, metadata={"help": "[m/s^3] accel rate limit"})
    steering_max: float = field(default=0.5, metadata={"help": "[rad] |front wheel angle|"})
    lookahead_time: float = field(default=0.6, metadata={"help": "[s] lookahead = time * speed"})
    lookahead_min: float = field(default=6.0, metadata={"help": "[m] shortest lookahead"})
    lookahead_max: float = field(default=20.0, metadata={"help": "[m] longest lookahead"})
    accel_range: float = field(
        default=6.0, metadata={"help": "[m/s^2] env action +-1 maps to +-this acceleration"}
    )
    steering_range: float = field(
        default=np.pi / 4, metadata={"help": "[rad] env action +-1 maps to +-this steering"}
    )


def _clamp(x: float, low: float, high: float) -> float:
    """np.clip for one number, with np.clip's result, at a tenth of its cost (it runs 5 times a
    control step)."""
    return min(max(float(x), low), high)


def steering_for_curvature(kappa: float, length: float = VEHICLE_LENGTH) -> float:
    """Front-wheel angle [rad, left +] whose steady turn has curvature kappa [1/m, left +]."""
    sin_beta = _clamp(kappa * length / 2, -0.99, 0.99)
    beta = np.arcsin(sin_beta)
    return float(np.arctan(2 * np.tan(beta)))


def lookahead_point(path: np.ndarray, distance: float) -> np.ndarray:
    """path: (P, 2) in the current ego frame, first point the plan's origin -> target (2,).

    The first point ahead of the ego (x > 0) at least ``distance`` away, interpolated on the
    segment that crosses the lookahead circle; past the path's end, its last segment extended.
    A path with nothing ahead yields a point straight ahead (keep the current heading).
    """
    d = np.hypot(path[:, 0], path[:, 1])
    ahead = np.flatnonzero((d >= distance) & (path[:, 0] > 0.0))
    if ahead.size:
        i = int(ahead[0])
        if i == 0:
            return path[0]
        p0, p1 = path[i - 1], path[i]
        d0, d1 = d[i - 1], d[i]
        w = 0.0 if d1 - d0 < 1e-9 else _clamp((distance - d0) / (d1 - d0), 0.0, 1.0)
        return p0 + w * (p1 - p0)
    seg = path[-1] - path[-2]
    seg_len = float(np.hypot(*seg))
    if seg_len < 1e-6 or path[-1, 0] <= 0.0:
        return np.array([distance, 0.0])
    # Extend the last segment to the lookahead circle.
    direction = seg / seg_len
    b = float(path[-1] @ direction)
    extra = -b + np.sqrt(max(b * b - (d[-1] ** 2 - distance**2), 0.0))
    return path[-1] + extra * direction


class PlanTracker:
    """Turns the latest plan into highway-env ContinuousAction values, per control step."""

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config or ControllerConfig()
        self._world_path = np.zeros((1, 2))
        self._target_speed = 0.0
        self._last_accel = 0.0

    def reset(self) -> None:
        """Forget the acceleration history (a new episode)."""
        self._last_accel = 0.0

    def set_plan(self, plan: np.ndarray, position: np.ndarray, heading: float) -> None:
        """plan: (21,) ego frame at the pose (position (2,) world [m], heading [rad])."""
        path, speed = split_plan(np.asarray(plan, dtype=np.float64))
        origin = np.zeros((1, 2))
        self._world_path = ego_to_world(np.concatenate([origin, path]), position, heading)
        self._target_speed = speed

    def control(
        self, position: np.ndarray, heading: float, speed: float, dt: float
    ) -> tuple[float, float]:
        """-> (acceleration [m/s^2], steering [rad, highway-env sign]) for one step of dt [s]."""
        cfg = self.config
        path = world_to_ego(self._world_path, position, heading)
        lookahead = _clamp(cfg.lookahead_time * speed, cfg.lookahead_min, cfg.lookahead_max)
        target = lookahead_point(path, lookahead)
        kappa = 2.0 * target[1] / max(float(target @ target), 1e-6)
        steer_left = _clamp(steering_for_curvature(kappa), -cfg.steering_max, cfg.steering_max)

        accel = cfg.speed_gain * (self._target_speed - speed)
        accel = _clamp(accel, cfg.accel_min, cfg.accel_max)
        step = cfg.jerk_max * dt
        accel = _clamp(accel, self._last_accel - step, self._last_accel + step)
        accel = max(accel, -speed / dt)  # brake to a stop, never into reverse
        self._last_accel = accel
        return accel, -float(steer_left)

    def action(self, position: np.ndarray, heading: float, speed: float, dt: float) -> np.ndarray:
        """The same command normalised to highway-env's ContinuousAction [-1, 1]^2 (float32)."""
        accel, steer = self.control(position, heading, speed, dt)
        cfg = self.config
        # clamped before the cast, as np.clip after it would: +-1 are exact in float32
        return np.array(
            [
                _clamp(accel / cfg.accel_range, -1.0, 1.0),
                _clamp(steer / cfg.steering_range, -1.0, 1.0),
            ],
            dtype=np.float32,
        )
