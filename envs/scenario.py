"""Scenario parameters of the overtaking families, loaded from ``configs/scenarios/<name>.yaml``.

Geometry shared by every family (world frame of highway-env, y grows to the ego's right, so the
oncoming lane is drawn above the ego lane as in ``TwoWayEnv``)::

    y = -2  ───────────── road edge
    y =  0   <-- oncoming lane (also the strip the ego overtakes in)
    y = +2  - - - - - - - centre line
    y = +4   --> ego lane (ego and the slow leads drive in +x)
    y = +6  ───────────── road edge

The ego starts at x = ``EGO_START_X`` and succeeds once its centre passes
x = ``EGO_START_X + route_length`` within ``time_limit`` without collision or leaving the road.

Every range ``(low, high)`` below is sampled uniformly from the episode seed (integer ranges
inclusive). A YAML file overrides any subset of the defaults; an unknown key is an error that names
the key. ``validate`` rejects a scenario in which a planner that never overtakes could still finish
the route, so "overtaking is needed" is a checked property of every family.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path

from omegaconf import OmegaConf

LANE_WIDTH = 4.0  # [m]
EGO_LANE_Y = 4.0  # [m] centre of the ego lane
ONCOMING_LANE_Y = 0.0  # [m] centre of the oncoming lane
ROAD_Y_MIN = ONCOMING_LANE_Y - LANE_WIDTH / 2  # [m] left road edge (seen from the ego)
ROAD_Y_MAX = EGO_LANE_Y + LANE_WIDTH / 2  # [m] right road edge
CENTRE_LINE_Y = (EGO_LANE_Y + ONCOMING_LANE_Y) / 2  # [m] ego centre beyond it: in oncoming lane
EGO_START_X = 50.0  # [m]
VEHICLE_LENGTH = 5.0  # [m] highway-env's Vehicle.LENGTH
COMFORT_DECEL = 4.0  # [m/s^2] braking every start must allow
STOP_MARGIN = 5.0  # [m]
FAMILIES = ("clear", "parked", "oncoming", "oncoming-hard")
SCENARIO_DIR = Path(__file__).resolve().parents[1] / "configs" / "scenarios"


def _help(text: str) -> dict[str, str]:
    return {"help": text}


@dataclass
class RewardConfig:
    """Reward (RL) weights: reward = sum_k weight_k * term_k, terms in ``info["rewards"]``.

    Terms per control step: ``progress`` [100 m] forward progress along the route;
    ``collision`` / ``offroad`` 1 on the terminal step; ``oncoming_lane`` [s] time spent with the
    ego centre beyond the centre line; ``jerk`` [s] (jerk / 8.37 m/s^3)^2 * dt; ``completion`` 1 on
    the step the route is completed. A clean 800 m episode earns about 8 + 5 minus small penalties.
    """

    progress: float = field(default=1.0, metadata=_help("weight per 100 m of route progress"))
    collision: float = field(default=-10.0, metadata=_help("weight of a collision (terminal)"))
    offroad: float = field(default=-10.0, metadata=_help("weight of leaving the road (terminal)"))
    oncoming_lane: float = field(
        default=-0.05, metadata=_help("weight per second in the oncoming lane")
    )
    jerk: float = field(default=-0.01, metadata=_help("weight of squared normalised jerk x dt"))
    completion: float = field(default=5.0, metadata=_help("bonus for completing the route"))


@dataclass
class ScenarioConfig:
    """One scenario family: road, traffic and perturbation ranges (units in each help text)."""

    name: str = field(default="clear", metadata=_help("family name"))
    route_length: float = field(default=800.0, metadata=_help("[m] distance to the goal"))
    time_limit: float = field(default=50.0, metadata=_help("[s] episode truncated after it"))
    speed_limit: float = field(
        default=25.0, metadata=_help("[m/s] cruise speed; efficiency reference")
    )
    ego_speed: tuple[float, float] = field(
        default=(18.0, 25.0), metadata=_help("[m/s] initial ego speed")
    )
    ego_lateral_offset: float = field(
        default=0.0, metadata=_help("[m] max |initial lateral offset| (timing perturbation)")
    )
    ego_heading_error: float = field(
        default=0.0, metadata=_help("[rad] max |initial heading error| (timing perturbation)")
    )
    lead_count: tuple[int, int] = field(default=(1, 2), metadata=_help("slow/parked leads"))
    lead_speed: tuple[float, float] = field(
        default=(6.0, 10.0), metadata=_help("[m/s] speed shared by the lead column (0: parked)")
    )
    lead_gap: tuple[float, float] = field(
        default=(60.0, 100.0), metadata=_help("[m] ego centre to first lead centre at start")
    )
    lead_spacing: tuple[float, float] = field(
        default=(12.0, 20.0), metadata=_help("[m] centre to centre between consecutive leads")
    )
    oncoming_count: tuple[int, int] = field(default=(0, 2), metadata=_help("oncoming vehicles"))
    oncoming_speed: tuple[float, float] = field(
        default=(15.0, 25.0), metadata=_help("[m/s] oncoming speeds (each vehicle its own)")
    )
    oncoming_first_meet: tuple[float, float] = field(
        default=(16.0, 25.0),
        metadata=_help(
            "[s] when the first oncoming vehicle meets an ego that keeps its start speed"
        ),
    )
    oncoming_gap: tuple[float, float] = field(
        default=(30.0, 150.0), metadata=_help("[m] centre to centre between oncoming vehicles")
    )
    reward: RewardConfig = field(default_factory=RewardConfig, metadata=_help("reward weights"))

    def __post_init__(self) -> None:
        # omegaconf hands tuples back as lists; restore them so configs compare and hash equal.
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list):
                setattr(self, f.name, tuple(value))
        validate(self)

    @property
    def road_length(self) -> float:
        """[m] long enough to hold the route and every spawned oncoming vehicle."""
        reach = (self.ego_speed[1] + self.oncoming_speed[1]) * self.oncoming_first_meet[1]
        tail = self.oncoming_count[1] * self.oncoming_gap[1]
        return EGO_START_X + max(self.route_length + 200.0, reach + tail + 100.0)


def _check_range(name: str, value: tuple[float, float], minimum: float = 0.0) -> None:
    if len(value) != 2 or not (minimum <= value[0] <= value[1]):
        raise ValueError(f"{name} must be a range (low, high) with {minimum} <= low <= high")


def validate(cfg: ScenarioConfig) -> None:
    """Raise ValueError when a scenario is malformed or could be finished without overtaking."""
    for f in fields(cfg):
        if isinstance(getattr(cfg, f.name), tuple):
            _check_range(f.name, getattr(cfg, f.name))
    if cfg.lead_count[0] < 1:
        raise ValueError("lead_count low must be >= 1: every family has a lead to overtake")
    if cfg.lead_spacing[0] < 2 * VEHICLE_LENGTH:
        raise ValueError("lead_spacing low must leave room between leads (>= 10 m)")
    if cfg.route_length <= 0 or cfg.time_limit <= 0 or cfg.speed_limit <= 0:
        raise ValueError("route_length, time_limit and speed_limit must be positive")
    # A stop behind the lead must be possible at a comfortable deceleration, whatever is sampled.
    stop = (cfg.ego_speed[1] - cfg.lead_speed[0]) ** 2 / (2 * COMFORT_DECEL) + STOP_MARGIN
    if cfg.lead_gap[0] - VEHICLE_LENGTH < stop:
        raise ValueError(
            f"scenario {cfg.name!r}: lead_gap low {cfg.lead_gap[0]} m leaves no room to stop "
            f"behind the lead (needs >= {stop + VEHICLE_LENGTH:.0f} m)"
        )
    # Never overtaking: the ego ends at least one vehicle length behind the first lead.
    best_keep = cfg.lead_gap[1] + cfg.lead_speed[1] * cfg.time_limit - VEHICLE_LENGTH
    if best_keep >= cfg.route_length:
        raise ValueError(
            f"scenario {cfg.name!r}: a planner that never overtakes could reach {best_keep:.0f} m "
            f"of the {cfg.route_length:.0f} m route; slow the leads or shorten time_limit"
        )
    if math.isnan(cfg.ego_lateral_offset) or cfg.ego_lateral_offset > LANE_WIDTH / 2:
        raise ValueError("ego_lateral_offset must stay inside the ego lane (<= 2 m)")


def load_scenario(name_or_path: str | Path) -> ScenarioConfig:
    """Load a family by name (``configs/scenarios/<name>.yaml``) or from a YAML path."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"no scenario file {path} (families: {', '.join(FAMILIES)})")
    merged = OmegaConf.merge(OmegaConf.structured(ScenarioConfig), OmegaConf.load(path))
    return OmegaConf.to_object(merged)
