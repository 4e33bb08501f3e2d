"""Privileged rule-based expert: gap keeping, safe overtakes, same plan format as the policy.

The expert reads every vehicle's true state from the ``OvertakingEnv`` (it is privileged) and
replans at every plan step:
- follow: stay in (or return to) the ego lane; target speed from IDM on the nearest lead, turned
  into a speed set-point the tracking controller reaches (v + a_IDM / speed_gain);
- overtake: when a slower lead is close, pull into the oncoming lane at the speed limit, but only
  if a constant-acceleration prediction of the whole manoeuvre (pass the lead column, cut back in
  ``return_gap`` ahead of its last vehicle, finish the lane change) leaves every oncoming vehicle
  ``distance_margin`` away ``time_margin`` after its end. Leads closer together than
  ``column_gap`` are passed in one go. An overtake never starts closer than ``pull_out_gap``
  to the lead (the lane change would clip its rear): stopped that close behind a standing
  column, the expert waits until it moves off. Nor does one start while the first lead brakes
  harder than ``braking_lead`` (a column that is stopping): the expert follows it down. If the
  prediction turns unsafe before the ego is alongside the first lead (oncoming drivers that
  speed up, an episode that starts mid-manoeuvre), the expert aborts and returns behind it;
- return: once the column is passed, back to the ego lane.
Plans go through the same ``PlanTracker`` as every learned policy. ``plan_with_temporal`` also
gives the plan re-timed as 10 points every 0.25 s (the temporal ablation). After each plan,
``held_back`` says whether the oncoming-traffic check changed the decision (an overtake it would
have started or continued was held back or aborted): demonstrations measure it, and in the
default ones it never happens.

``ExpertConfig(check_oncoming=False)`` is the "eager" baseline (overtakes as soon as the lead is
slower, blind to oncoming traffic) and ``allow_overtake=False`` the "keep" baseline
(envs.baselines).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from envs.control import ControllerConfig
from envs.overtaking import OvertakingEnv
from envs.plan import join_plan, lane_change_path, temporal_waypoints
from envs.scenario import CENTRE_LINE_Y, EGO_LANE_Y, LANE_WIDTH, ONCOMING_LANE_Y, VEHICLE_LENGTH

L = VEHICLE_LENGTH


def _help(text: str) -> dict[str, str]:
    return {"help": text}


@dataclass(frozen=True)
class ExpertConfig:
    """Decision rules of the expert (and, through two switches, of the eager/keep baselines)."""

    allow_overtake: bool = field(default=True, metadata=_help("False: never overtake (keep)"))
    check_oncoming: bool = field(
        default=True, metadata=_help("False: ignore oncoming traffic, never abort (eager)")
    )
    trigger_gap: float = field(default=30.0, metadata=_help("[m] start overtaking within gap"))
    trigger_time: float = field(default=3.0, metadata=_help("[s] ... or within this time gap"))
    eager_range: float = field(default=200.0, metadata=_help("[m] eager: overtake leads this near"))
    slower_by: float = field(default=2.0, metadata=_help("[m/s] overtake leads this much slower"))
    column_gap: float = field(default=40.0, metadata=_help("[m] pass leads closer than this"))
    return_gap: float = field(default=12.0, metadata=_help("[m] gap ahead of a lead to cut in"))
    pass_accel: float = field(default=2.5, metadata=_help("[m/s^2] assumed when predicting"))
    lane_change_time: float = field(default=2.5, metadata=_help("[s] duration of a lane change"))
    time_margin: float = field(default=1.5, metadata=_help("[s] safety margin after manoeuvre"))
    distance_margin: float = field(default=25.0, metadata=_help("[m] oncoming margin"))
    idm_accel: float = field(default=2.0, metadata=_help("[m/s^2] IDM maximum acceleration"))
    idm_brake: float = field(default=3.0, metadata=_help("[m/s^2] IDM comfortable braking"))
    idm_headway: float = field(default=1.2, metadata=_help("[s] IDM time headway"))
    idm_min_gap: float = field(default=18.0, metadata=_help("[m] IDM jam distance"))
    pull_out_gap: float = field(
        default=12.0, metadata=_help("[m] start an overtake only with this bumper gap to the lead")
    )
    braking_lead: float = field(
        default=0.5,
        metadata=_help("[m/s^2] start no overtake while the first lead brakes harder than this"),
    )


def _base_env(env: gym.Env) -> OvertakingEnv:
    base = env.unwrapped
    if not isinstance(base, OvertakingEnv):
        raise TypeError(f"the expert needs an OvertakingEnv, got {type(base).__name__}")
    return base


class Expert:
    """Planner ``(obs, env) -> plan (21,)``; stateful per episode (overtake or not)."""

    def __init__(
        self, config: ExpertConfig | None = None, controller: ControllerConfig | None = None
    ) -> None:
        self.config = config or ExpertConfig()
        self.controller = controller or ControllerConfig()
        self._road = None
        self._overtaking = False
        self.held_back = False  # the last plan: oncoming traffic changed the decision

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return self.plan_with_temporal(env)[0]

    def plan_with_temporal(self, env: gym.Env) -> tuple[np.ndarray, np.ndarray]:
        """-> plan (21,) and the same plan as temporal waypoints (10, 2), both float32."""
        base = _base_env(env)
        ego = base.vehicle
        if base.road is not self._road:  # a new episode; one that starts out in the oncoming
            self._road = base.road  # lane starts mid-overtake (committed, so it may abort)
            self._overtaking = bool(ego.position[1] < CENTRE_LINE_Y)
        pos, heading, speed = ego.position, float(ego.heading), float(ego.speed)
        v_max = base.scenario.speed_limit
        _, others = base.vehicle_states()
        same_dir = others[:, 2] >= 0.0
        in_lane = same_dir & (np.abs(others[:, 1] - EGO_LANE_Y) < LANE_WIDTH / 2)
        order = np.argsort(others[in_lane, 0])
        leads = others[in_lane][order]
        lead_accels = base.other_accelerations()[in_lane][order]
        oncoming = others[~same_dir]
        column = self._column(leads, pos[0])
        not_passed = pos[0] - leads[:, 0] < L + self.config.return_gap
        braking = bool(not_passed.any()) and (
            lead_accels[not_passed][0] < -self.config.braking_lead
        )

        self._decide(pos, speed, v_max, column, oncoming, braking)
        if self._overtaking:
            target_y, target_v = ONCOMING_LANE_Y, v_max
        else:
            target_y = EGO_LANE_Y
            target_v = self._follow_speed(pos[0], speed, v_max, leads)
        length = max(speed * self.config.lane_change_time, 20.0)  # [m]
        plan = join_plan(lane_change_path(pos, heading, target_y, length), target_v)
        c = self.controller
        temporal = temporal_waypoints(plan, speed, c.speed_gain, (c.accel_min, c.accel_max))
        return plan, temporal

    def _column(self, leads: np.ndarray, x_ego: float) -> np.ndarray:
        """Leads still to pass, (K, 5): the first one not yet passed and those close behind it."""
        ahead = leads[x_ego - leads[:, 0] < L + self.config.return_gap]
        if not len(ahead):
            return ahead
        gaps = np.diff(ahead[:, 0]) - L
        end = (
            1 + int(np.argmax(gaps >= self.config.column_gap))
            if (gaps >= self.config.column_gap).any()
            else len(ahead)
        )
        return ahead[:end]

    def _decide(
        self,
        pos: np.ndarray,
        speed: float,
        v_max: float,
        column: np.ndarray,
        oncoming: np.ndarray,
        braking: bool,
    ) -> None:
        cfg = self.config
        self.held_back = False
        if not cfg.allow_overtake or not len(column):
            self._overtaking = False
            return
        first, last = column[0], column[-1]
        gap = first[0] - pos[0] - L  # [m] bumper to bumper, negative once alongside
        safe = not cfg.check_oncoming or self._manoeuvre_safe(pos, speed, v_max, last, oncoming)
        if self._overtaking:
            if not safe and gap > 0.0:
                self._overtaking = False  # abort: not alongside yet, return behind the lead
                self.held_back = True
            return
        slower = first[2] < v_max - cfg.slower_by
        if not cfg.check_oncoming:
            self._overtaking = slower and gap < cfg.eager_range
            return
        closing = max(speed - first[2], 0.1)
        near = gap < cfg.trigger_gap or gap / closing < cfg.trigger_time
        in_lane = pos[1] > CENTRE_LINE_Y - 1.0  # start from (about) the ego lane
        room = gap >= cfg.pull_out_gap  # closer, the lane change would clip the lead's rear
        would_start = slower and near and in_lane and room and not braking
        self._overtaking = would_start and safe
        self.held_back = would_start and not safe

    def _manoeuvre_safe(
        self,
        pos: np.ndarray,
        speed: float,
        v_max: float,
        last: np.ndarray,
        oncoming: np.ndarray,
    ) -> bool:
        """Whether passing up to ``last`` (5,) now keeps every oncoming vehicle (M, 5) clear."""
        cfg = self.config
        t = np.arange(0.0, 40.0, 0.1)  # [s]
        t_acc = max(v_max - speed, 0.0) / cfg.pass_accel
        ta = np.minimum(t, t_acc)
        x_ego = pos[0] + speed * ta + 0.5 * cfg.pass_accel * ta**2 + v_max * (t - ta)
        passed = x_ego - (last[0] + last[2] * t) >= L + cfg.return_gap
        if not passed.any():
            return False
        t_pass = t[int(np.argmax(passed))]
        t_end = t_pass + 0.75 * cfg.lane_change_time + cfg.time_margin
        i_end = min(round(t_end / 0.1), len(t) - 1)
        relevant = oncoming[oncoming[:, 0] > pos[0] - L]
        if not len(relevant):
            return True
        x_onc_end = relevant[:, 0] + relevant[:, 2] * t[i_end]  # vx < 0 for oncoming
        return bool((x_onc_end - x_ego[i_end] >= cfg.distance_margin).all())

    def _follow_speed(self, x_ego: float, speed: float, v_max: float, leads: np.ndarray) -> float:
        """IDM on the nearest lead ahead, as a speed set-point for the P speed controller."""
        cfg = self.config
        ahead = leads[leads[:, 0] > x_ego]
        accel = cfg.idm_accel * (1.0 - (speed / v_max) ** 4)
        if len(ahead):
            gap = max(ahead[0, 0] - x_ego - L, 0.1)
            dv = speed - ahead[0, 2]
            s_star = cfg.idm_min_gap + max(
                speed * cfg.idm_headway + speed * dv / (2 * np.sqrt(cfg.idm_accel * cfg.idm_brake)),
                0.0,
            )
            accel -= cfg.idm_accel * (s_star / gap) ** 2
        accel = max(accel, self.controller.accel_min)
        return float(np.clip(speed + accel / self.controller.speed_gain, 0.0, v_max))
