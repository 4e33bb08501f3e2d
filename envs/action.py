"""The ego's action: highway-env's ``ContinuousAction`` with its checks paid only when needed."""

from __future__ import annotations

import numpy as np
from highway_env import utils
from highway_env.envs.common.action import ContinuousAction


class CheckedContinuousAction(ContinuousAction):
    """highway-env's ``ContinuousAction``, the same accelerations and steering angles.

    Its ``get_action`` checks the whole array for NaNs and clips it to [-1, 1] at every control
    step (a tenth of a plan's env time, under cProfile). A pair of floats already in [-1, 1],
    as every ``PlanTracker`` action is, passes both unchanged, so it goes straight to
    highway-env's own linear maps, on the same scalars; any other action takes highway-env's
    path, errors included.
    """

    def get_action(self, action: np.ndarray) -> dict[str, float]:
        plain = self.clip and self.longitudinal and self.lateral and not self.speed_range
        if not (plain and _unit_pair(action)):
            return super().get_action(action)
        return {
            "acceleration": utils.lmap(action[0], [-1, 1], self.acceleration_range),
            "steering": utils.lmap(action[1], [-1, 1], self.steering_range),
        }


def _unit_pair(action: np.ndarray) -> bool:
    """A float array of two values, both in [-1, 1] (so neither is NaN nor infinite)."""
    if not (isinstance(action, np.ndarray) and action.shape == (2,)):
        return False
    if action.dtype not in (np.float32, np.float64):
        return False
    a, b = action.tolist()
    return -1.0 <= a <= 1.0 and -1.0 <= b <= 1.0
