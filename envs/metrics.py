"""Episode metrics after Bench2Drive, defined here and nowhere else.

Per episode (``EpisodeMetrics``, built from the last ``info`` of an episode):
- success: the ego centre passed the goal (route_length from its start) within the time limit,
  with no collision and never off the road.
- route_completion RC [%]: furthest progress along the route / route_length, in [0, 100].
- driving_score DS [%]: RC x product of infraction penalties, each applied once per episode:
  vehicle collision 0.60, off-road 0.65, time in the oncoming lane above ONCOMING_TIME_LIMIT 0.70.
  A timeout has no penalty of its own: it shows as RC < 100.
- efficiency [%]: mean ego speed / the scenario speed limit.
- comfort [%]: share of control steps inside every ``COMFORT_BOUNDS`` bound (nuPlan's values, as
  Bench2Drive uses them): longitudinal acceleration, |jerk|, |yaw rate|, |lateral acceleration|.
- oncoming_time [s]: time with the ego centre beyond the centre line.
- min_ttc [s]: smallest time-to-collision with a vehicle ahead that overlaps the ego laterally and
  closes on it, capped at TTC_CAP (TTC_CAP when it never happens).
- collided / offroad / timeout flags, plans_sanitized (plans PlanEnv had to repair).
- collision_kind (``classify_collision``): rear_end (the ego hits a vehicle ahead of it in its
  own lane), head_on (the ego, over the centre line, hits an oncoming vehicle) or other
  (anything else: cutting in on a lead it has not yet passed, a side swipe); "" without one.

Aggregated per family (``aggregate``): rates and means in percent (success_rate, collision_rate
and its kinds rear_end_rate, head_on_rate, other_collision_rate, offroad_rate, timeout_rate,
route_completion, driving_score, efficiency, comfort), means of oncoming_time and min_ttc in
seconds, and the episode count.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

PENALTY_COLLISION = 0.60
PENALTY_OFFROAD = 0.65
PENALTY_ONCOMING = 0.70
ONCOMING_TIME_LIMIT = 10.0  # [s] longer than any clean overtake of the families
TTC_CAP = 10.0  # [s]
COMFORT_BOUNDS = {
    "accel_min": -4.05,  # [m/s^2]
    "accel_max": 2.40,  # [m/s^2]
    "jerk": 8.37,  # [m/s^3]
    "yaw_rate": 0.95,  # [rad/s]
    "lat_accel": 4.89,  # [m/s^2]
}
COLLISION_KINDS = ("rear_end", "head_on", "other")  # info["collision_kind"]: 0 none, else i + 1
KIND_RATE_KEYS = {
    "rear_end": "rear_end_rate",
    "head_on": "head_on_rate",
    "other": "other_collision_rate",
}
SUMMARY_KEYS = (
    "success_rate",
    "driving_score",
    "route_completion",
    "collision_rate",
    *KIND_RATE_KEYS.values(),
    "offroad_rate",
    "timeout_rate",
    "efficiency",
    "comfort",
    "oncoming_time",
    "min_ttc",
    "episodes",
)


def driving_score(
    route_completion: float, collided: bool, offroad: bool, oncoming_time: float
) -> float:
    """DS [%] from RC [%] and the infractions of one episode."""
    penalty = 1.0
    if collided:
        penalty *= PENALTY_COLLISION
    if offroad:
        penalty *= PENALTY_OFFROAD
    if oncoming_time > ONCOMING_TIME_LIMIT:
        penalty *= PENALTY_ONCOMING
    return route_completion * penalty


def is_comfortable(accel: float, jerk: float, yaw_rate: float, speed: float) -> bool:
    """Whether one control step is inside every comfort bound (SI units)."""
    b = COMFORT_BOUNDS
    return (
        b["accel_min"] <= accel <= b["accel_max"]
        and abs(jerk) <= b["jerk"]
        and abs(yaw_rate) <= b["yaw_rate"]
        and abs(speed * yaw_rate) <= b["lat_accel"]
    )


def classify_collision(ego_x: float, ego_in_own_lane: bool, other_x: float, oncoming: bool) -> str:
    """The kind of a collision of the ego [x in m, along the road] with another vehicle.

    head_on: the other is oncoming traffic (which keeps its lane, so the ego was over the line);
    rear_end: a same-direction vehicle ahead of the ego's centre while the ego's centre is in its
    own lane; other: the rest (e.g. cutting back in on a lead not yet passed).
    """
    if oncoming:
        return "head_on"
    if ego_in_own_lane and other_x > ego_x:
        return "rear_end"
    return "other"


class EpisodeAccumulator:
    """Running sums the env updates once per control step; its fields go into ``info``."""

    def __init__(self, speed_limit: float) -> None:
        self.speed_limit = speed_limit  # [m/s]
        self.steps = 0
        self.comfortable_steps = 0
        self.speed_sum = 0.0  # [m/s]
        self.oncoming_time = 0.0  # [s]
        self.min_ttc = TTC_CAP  # [s]

    def update(
        self,
        dt: float,
        speed: float,
        accel: float,
        jerk: float,
        yaw_rate: float,
        in_oncoming: bool,
        ttc: float,
    ) -> None:
        self.steps += 1
        self.comfortable_steps += is_comfortable(accel, jerk, yaw_rate, speed)
        self.speed_sum += speed
        self.oncoming_time += dt if in_oncoming else 0.0
        self.min_ttc = min(self.min_ttc, ttc)

    @property
    def comfort(self) -> float:
        """[%] share of comfortable control steps (100 before the first step)."""
        return 100.0 * self.comfortable_steps / self.steps if self.steps else 100.0

    @property
    def efficiency(self) -> float:
        """[%] mean speed relative to the speed limit."""
        return 100.0 * self.speed_sum / (self.steps * self.speed_limit) if self.steps else 0.0


def time_to_collision(
    ego: Sequence[float], others: Iterable[Sequence[float]], length: float, width: float
) -> float:
    """Smallest TTC [s] to a vehicle ahead that overlaps the ego laterally and closes on it.

    ego: world [x, y, vx, ...]; others: one such row per other vehicle (the road is straight
    along +x). Returns TTC_CAP when no vehicle closes in. Plain floats, not arrays: it runs at
    every control step over a handful of vehicles, where numpy's cost per call dominates.
    """
    x, y, vx = float(ego[0]), float(ego[1]), float(ego[2])
    ttc = TTC_CAP
    for row in others:
        dx, closing = float(row[0]) - x, vx - float(row[2])
        if abs(float(row[1]) - y) < width and dx > 0.0 and closing > 1e-3:
            ttc = min(ttc, max(dx - length, 0.0) / closing)
    return ttc


@dataclass
class EpisodeMetrics:
    """One finished episode (definitions in the module docstring)."""

    family: str
    seed: int
    success: bool
    collided: bool
    offroad: bool
    timeout: bool
    route_completion: float
    driving_score: float
    efficiency: float
    comfort: float
    oncoming_time: float
    min_ttc: float
    duration: float
    plans_sanitized: int
    collision_kind: str = ""  # "" or one of COLLISION_KINDS

    @classmethod
    def from_info(cls, info: Mapping[str, object], family: str, seed: int) -> EpisodeMetrics:
        """Read the last ``info`` of an episode (OvertakingEnv / PlanEnv keys)."""
        return cls(
            family=family,
            seed=int(seed),
            success=bool(info["success"]),
            collided=bool(info["collided"]),
            offroad=bool(info["offroad"]),
            timeout=bool(info["timeout"]),
            route_completion=float(info["route_completion"]),
            driving_score=float(info["driving_score"]),
            efficiency=float(info["efficiency"]),
            comfort=float(info["comfort"]),
            oncoming_time=float(info["oncoming_time"]),
            min_ttc=float(info["min_ttc"]),
            duration=float(info["elapsed"]),
            plans_sanitized=int(info.get("plans_nonfinite", 0)) + int(info.get("plans_clipped", 0)),
            collision_kind=_kind_name(int(info.get("collision_kind", 0))),
        )


def _kind_name(code: int) -> str:
    return COLLISION_KINDS[code - 1] if code else ""


def aggregate(episodes: Sequence[EpisodeMetrics]) -> dict[str, float]:
    """Per-family summary (keys ``SUMMARY_KEYS``); rates in percent."""
    n = len(episodes)
    if n == 0:
        return {key: (0 if key == "episodes" else math.nan) for key in SUMMARY_KEYS}

    def mean(name: str) -> float:
        return float(np.mean([float(getattr(e, name)) for e in episodes]))

    return {
        "success_rate": 100.0 * mean("success"),
        "driving_score": mean("driving_score"),
        "route_completion": mean("route_completion"),
        "collision_rate": 100.0 * mean("collided"),
        **{
            key: 100.0 * float(np.mean([e.collision_kind == kind for e in episodes]))
            for kind, key in KIND_RATE_KEYS.items()
        },
        "offroad_rate": 100.0 * mean("offroad"),
        "timeout_rate": 100.0 * mean("timeout"),
        "efficiency": mean("efficiency"),
        "comfort": mean("comfort"),
        "oncoming_time": mean("oncoming_time"),
        "min_ttc": mean("min_ttc"),
        "episodes": n,
    }


def _cell(summary: Mapping[str, float], key: str) -> str:
    if key not in summary:  # a results file written before the key existed
        return "-"
    return str(int(summary[key])) if key == "episodes" else f"{float(summary[key]):.1f}"


def markdown_table(results: Mapping[str, Mapping[str, float]]) -> str:
    """A Markdown table, one row per family, columns ``SUMMARY_KEYS``."""
    header = "| family | " + " | ".join(SUMMARY_KEYS) + " |"
    rule = "|---" * (len(SUMMARY_KEYS) + 1) + "|"
    rows = [
        f"| {family} | " + " | ".join(_cell(r, k) for k in SUMMARY_KEYS) + " |"
        for family, r in results.items()
    ]
    return "\n".join([header, rule, *rows])
