"""The other vehicles of the overtaking scenes: scripted drivers (constant speed, a column's one
stop, an oncoming surge) and highway-env's IDM driver held to its lane.

Only pairs with the ego are checked for collisions, so no vehicle here checks its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from envs.scenario import ScenarioConfig


@dataclass(frozen=True)
class StopProfile:
    """A cruise at ``speed`` that brakes to a standstill at ``at`` [s], stands ``duration`` [s]
    and moves off again: speed(t) [m/s], piecewise linear in t (decel, accel [m/s^2])."""

    speed: float
    at: float
    duration: float
    decel: float
    accel: float

    @classmethod
    def sample(cls, rng: np.random.Generator, cfg: ScenarioConfig, speed: float) -> StopProfile:
        """A column's stop drawn from the scenario (every lead brakes at once, so the column
        keeps its spacing)."""
        return cls(
            speed,
            float(rng.uniform(*cfg.lead_stop_at)),
            float(rng.uniform(*cfg.lead_stop_duration)),
            cfg.lead_stop_decel,
            cfg.lead_start_accel,
        )

    def __call__(self, t: float) -> float:
        stopped = self.at + self.speed / self.decel
        moving = stopped + self.duration
        if t < stopped:
            return max(self.speed - self.decel * max(t - self.at, 0.0), 0.0)
        return min(self.accel * max(t - moving, 0.0), self.speed)


class ScriptedVehicle(Vehicle):
    """A vehicle along its heading at constant speed, or at the speed of a ``StopProfile``: no
    decisions, no lane lookup per step."""

    def __init__(
        self,
        road: Road,
        position: np.ndarray,
        heading: float,
        speed: float,
        profile: StopProfile | None = None,
    ) -> None:
        super().__init__(road, position, heading, speed)
        self.check_collisions = False  # only pairs with the ego are checked
        self._direction = np.array([np.cos(heading), np.sin(heading)])
        self._velocity = speed * self._direction  # [m/s]
        self._profile, self._time = profile, 0.0
        self._surge: tuple[float, float] | None = None  # (target speed, acceleration)

    def speed_up(self, target: float, accel: float) -> None:
        """Accelerate at ``accel`` [m/s^2] to ``target`` [m/s] and hold it (an oncoming surge)."""
        self._surge = (target, accel)

    @property
    def velocity(self) -> np.ndarray:
        return self._velocity

    def act(self, action: dict | str | None = None) -> None:
        """Scripted: ignores actions."""

    def step(self, dt: float) -> None:
        if self._profile is not None:  # trapezoid: exact within a ramp, close across a kink
            v0, v1 = self.speed, self._profile(self._time + dt)
            self.position = self.position + 0.5 * (v0 + v1) * dt * self._direction
            self._time += dt
            self.speed, self._velocity = v1, v1 * self._direction
            self.action["acceleration"] = (v1 - v0) / dt
        elif self._surge is not None:
            target, accel = self._surge
            v0 = self.speed
            v1 = min(v0 + accel * dt, target)
            self.position = self.position + 0.5 * (v0 + v1) * dt * self._direction
            self.speed, self._velocity = v1, v1 * self._direction
            self.action["acceleration"] = (v1 - v0) / dt
        else:
            self.position = self.position + self._velocity * dt
        self.impact = None


class ReactiveVehicle(IDMVehicle):
    """highway-env's IDM driver held to its lane: no lane changes, no turn at the road's end."""

    def __init__(self, road: Road, position: np.ndarray, heading: float, speed: float) -> None:
        super().__init__(
            road, position, heading, speed, target_speed=speed, enable_lane_change=False
        )
        self.check_collisions = False  # only pairs with the ego are checked

    def follow_road(self) -> None:
        """Keeps its lane past the road's end (highway-env would route it into a U-turn)."""


def traffic_vehicle(
    model: str,
    road: Road,
    position: np.ndarray,
    heading: float,
    speed: float,
    profile: StopProfile | None = None,
) -> Vehicle:
    """A vehicle of the traffic model; a stop profile is scripted (``validate`` refuses idm)."""
    if model == "idm":
        return ReactiveVehicle(road, position, heading, speed)
    return ScriptedVehicle(road, position, heading, speed, profile)
