"""Fixed-shape numpy observation: the ego token and the nearest other vehicles, in the ego frame.

Layout: float32 array (N_TOKENS, N_FEATURES) = (11, 9). Row 0 is the ego, rows 1..10 the nearest
other vehicles within range (sorted by Euclidean distance, nearest first), zero rows when absent.
Feature 0 is always presence (1.0 / 0.0; the ego row is always 1).

Ego row:      presence, speed / V_SCALE, cos psi, sin psi, lateral offset / LANE_WIDTH,
              remaining route / route_length, remaining time / time_limit, acceleration / A_SCALE,
              0 (feature 8 is the vehicle rows')
Vehicle rows: presence, dx / X_SCALE, dy / Y_SCALE, dvx / V_SCALE, dvy / V_SCALE,
              cos dpsi, sin dpsi, oncoming flag (1.0 if it drives against the ego's direction),
              acceleration / A_SCALE (its brake lights)

psi is the ego heading relative to the road, lateral offset is measured from the ego lane centre
(+1 = centred in the oncoming lane), dx/dy/dvx/dvy are relative position/velocity in the ego frame
(x forward, y left) and dpsi the relative heading, all angles counter-clockwise (left) positive.
Vehicles count when -RANGE_BEHIND <= dx <= RANGE_AHEAD: 500 m ahead covers an oncoming vehicle
closing at 55 m/s for the ~9 s a full overtake from behind a slow lead can take.
A vehicle's acceleration is observed because the expert's choice depends on it: it follows a
column that is braking to a stop and passes one that stands or moves off (issue 35). Without it a
column at 3 m/s looked the same whether the expert followed or passed it, and the imitator crept
behind parked cars. Every value is clipped to [-OBS_BOUND, OBS_BOUND] so the space is bounded.

Computed with numpy from the vehicles' states: highway-env's Kinematics observation builds a pandas
DataFrame every step, which dominates its step time.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.observation import ObservationType

from envs.scenario import EGO_LANE_Y, LANE_WIDTH

N_TOKENS = 11
N_FEATURES = 9
X_SCALE = 100.0  # [m]
Y_SCALE = 10.0  # [m]
V_SCALE = 30.0  # [m/s]
A_SCALE = 5.0  # [m/s^2]
RANGE_AHEAD = 500.0  # [m]
RANGE_BEHIND = 60.0  # [m]
OBS_BOUND = 10.0
EGO_SPEED = 1  # ego-row feature: speed / V_SCALE
EGO_LATERAL = 4  # ego-row feature: lateral offset from the ego lane centre [lane widths]
EGO_ACCEL = 7  # ego-row feature: acceleration / A_SCALE


def encode(
    ego: np.ndarray,
    others: np.ndarray,
    route_left: float,
    time_left: float,
    accels: np.ndarray | None = None,
) -> np.ndarray:
    """Build the observation from raw states.

    ego: (6,) world [x, y, vx, vy, heading, acceleration] in m, m/s, rad, m/s^2.
    others: (M, 5) world [x, y, vx, vy, heading] of the other vehicles.
    route_left, time_left: remaining fractions of the route and of the time limit.
    accels: (M,) their accelerations along their headings [m/s^2] (None: zeros).
    Returns (N_TOKENS, N_FEATURES) float32.
    """
    obs = np.zeros((N_TOKENS, N_FEATURES), dtype=np.float32)
    x, y, vx, vy, h, acc = ego
    c, s = np.cos(h), np.sin(h)
    obs[0, :8] = (
        1.0,
        np.hypot(vx, vy) / V_SCALE,
        c,
        -s,
        (EGO_LANE_Y - y) / LANE_WIDTH,
        route_left,
        time_left,
        acc / A_SCALE,
    )
    if len(others):
        dx_w, dy_w = others[:, 0] - x, others[:, 1] - y
        dx = dx_w * c + dy_w * s
        dy = dx_w * s - dy_w * c
        keep = (dx >= -RANGE_BEHIND) & (dx <= RANGE_AHEAD)
        if keep.any():
            order = np.argsort(np.hypot(dx, dy)[keep], kind="stable")[: N_TOKENS - 1]
            sel = others[keep][order]
            dvx_w, dvy_w = sel[:, 2] - vx, sel[:, 3] - vy
            dh = sel[:, 4] - h
            n = len(sel)
            obs[1 : n + 1, 0] = 1.0
            obs[1 : n + 1, 1] = dx[keep][order] / X_SCALE
            obs[1 : n + 1, 2] = dy[keep][order] / Y_SCALE
            obs[1 : n + 1, 3] = (dvx_w * c + dvy_w * s) / V_SCALE
            obs[1 : n + 1, 4] = (dvx_w * s - dvy_w * c) / V_SCALE
            obs[1 : n + 1, 5] = np.cos(dh)
            obs[1 : n + 1, 6] = -np.sin(dh)
            obs[1 : n + 1, 7] = np.cos(sel[:, 4]) * c + np.sin(sel[:, 4]) * s < 0.0
            if accels is not None:
                obs[1 : n + 1, 8] = accels[keep][order] / A_SCALE
    np.clip(obs, -OBS_BOUND, OBS_BOUND, out=obs)
    return obs


def observation_space() -> spaces.Box:
    """The Box every project observation lives in."""
    return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(N_TOKENS, N_FEATURES), dtype=np.float32)


class ObservedScene(Protocol):
    """What the observation reads of an env (``OvertakingEnv`` offers it), so this module need
    not import the env that imports it."""

    def vehicle_states(self) -> tuple[np.ndarray, np.ndarray]: ...
    def route_left_fraction(self) -> float: ...
    def time_left_fraction(self) -> float: ...
    def other_accelerations(self) -> np.ndarray: ...


class TokenObservation(ObservationType):
    """highway-env observation type wrapping ``encode`` for an env that offers ``ObservedScene``."""

    def __init__(self, env: ObservedScene, **kwargs: object) -> None:
        super().__init__(env)

    def space(self) -> spaces.Box:
        return observation_space()

    def observe(self) -> np.ndarray:
        env = self.env
        ego, others = env.vehicle_states()
        return encode(
            ego,
            others,
            env.route_left_fraction(),
            env.time_left_fraction(),
            env.other_accelerations(),
        )
