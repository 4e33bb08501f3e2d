"""What makes a scenario well formed: physical bounds, ranges, choices and solvability.

``validate`` raises a ``ScenarioError`` naming the field; ``ScenarioConfig`` runs it whenever one
is built (from a file, a replace or code), so no malformed scene reaches an env.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Protocol

from envs.geometry import LANE_WIDTH, VEHICLE_LENGTH


class _Traffic(Protocol):
    leads: str
    oncoming: str


class ScenarioFields(Protocol):
    """What the checks read of a scenario (``ScenarioConfig``, a dataclass, whose every field
    ``_check_bounds`` walks): named here so this module need not import the one that runs it."""

    role: str
    route_length: float
    time_limit: float
    speed_limit: float
    ego_speed: tuple[float, float]
    ego_lateral_offset: float
    ego_pull_out: tuple[float, float]
    lead_speed: tuple[float, float]
    lead_gap: tuple[float, float]
    lead_stop: bool
    oncoming_surge: tuple[float, float]
    traffic: _Traffic


COMFORT_DECEL = 4.0  # [m/s^2] braking every start must allow
STOP_MARGIN = 5.0  # [m]
ROLES = ("demo", "train", "held_out")
TRAFFIC_MODELS = ("scripted", "idm")
# Physical bounds of every number, [low, high] inclusive (a range's both ends): they keep an
# episode small and finite (at most 10 vehicles per role, 5 simulated minutes) and its scene
# drivable, and they refuse NaN and inf.
BOUNDS: dict[str, tuple[float, float]] = {
    "route_length": (50.0, 5_000.0),
    "time_limit": (1.0, 300.0),
    "speed_limit": (1.0, 40.0),
    "ego_speed": (0.0, 40.0),
    "ego_lateral_offset": (0.0, LANE_WIDTH / 2),
    "ego_heading_error": (0.0, 0.3),
    "ego_pull_out": (0.0, LANE_WIDTH),
    "ego_pull_out_heading": (0.0, 0.5),
    "lead_count": (1, 10),
    "lead_speed": (0.0, 40.0),
    "lead_gap": (0.0, 1_000.0),
    "lead_spacing": (2 * VEHICLE_LENGTH, 500.0),
    "oncoming_count": (0, 10),
    "oncoming_speed": (0.0, 40.0),
    "oncoming_first_meet": (0.0, 300.0),
    "oncoming_gap": (2 * VEHICLE_LENGTH, 1_000.0),
    "lead_stop_at": (0.0, 300.0),
    "lead_stop_duration": (0.0, 300.0),
    "lead_stop_decel": (0.1, 10.0),
    "lead_start_accel": (0.1, 10.0),
    "oncoming_surge": (0.0, 20.0),
    "oncoming_surge_accel": (0.1, 10.0),
    "oncoming_surge_trigger": (0.1, LANE_WIDTH),
    "traffic.lead_speed_period": (0.0, 300.0),
    **{
        f"reward.{k}": (-1_000.0, 1_000.0)
        for k in ("progress", "collision", "offroad", "oncoming_lane", "jerk", "completion")
    },
}


class ScenarioError(ValueError):
    """A scenario file or config is malformed; the message names the file (if any) and field."""


def _check_range(name: str, value: tuple[float, float], minimum: float = 0.0) -> None:
    if len(value) != 2 or not (minimum <= value[0] <= value[1]):
        raise ScenarioError(
            f"field '{name}': must be a range [low, high] with {minimum} <= low <= high, "
            f"got {list(value)}"
        )


def _check_choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ScenarioError(f"field '{name}': {value!r} is not one of {', '.join(allowed)}")


def _check_bounds(cfg: ScenarioFields) -> None:
    """Every number is a finite value (or range) within its physical bounds."""
    for key, (low, high) in BOUNDS.items():
        value = cfg
        for part in key.split("."):
            value = getattr(value, part)
        values = value if isinstance(value, tuple) else (value,)
        kind = int if isinstance(low, int) else float
        for v in values:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not low <= v <= high:
                raise ScenarioError(
                    f"field '{key}': must be within [{low}, {high}] ({kind.__name__}), "
                    f"got {list(values) if isinstance(value, tuple) else value}"
                )
            if kind is int and v != int(v):
                raise ScenarioError(f"field '{key}': must be whole numbers, got {list(values)}")


def validate(cfg: ScenarioFields) -> None:
    """Raise ScenarioError when a scenario is malformed or could be finished without overtaking."""
    for f in fields(cfg):
        if isinstance(getattr(cfg, f.name), tuple):
            _check_range(f.name, getattr(cfg, f.name))
    _check_bounds(cfg)
    _check_choice("role", cfg.role, ROLES)
    _check_choice("traffic.leads", cfg.traffic.leads, TRAFFIC_MODELS)
    _check_choice("traffic.oncoming", cfg.traffic.oncoming, TRAFFIC_MODELS)
    _check_traffic(cfg)
    _check_solvable(cfg)
    _check_start(cfg)


def _check_traffic(cfg: ScenarioFields) -> None:
    """The driver models and their options fit together."""
    if cfg.traffic.leads == "idm" and cfg.lead_speed[0] <= 0:
        raise ScenarioError(
            "field 'traffic.leads': idm leads need lead_speed low > 0 (parked leads are scripted)"
        )
    if cfg.lead_stop:
        if cfg.traffic.leads != "scripted":
            raise ScenarioError("field 'lead_stop': a stopping column is scripted (traffic.leads)")
        if cfg.lead_speed[0] <= 0:
            raise ScenarioError("field 'lead_stop': needs a moving column, lead_speed low > 0")
    if cfg.oncoming_surge[1] > 0 and cfg.traffic.oncoming != "scripted":
        raise ScenarioError("field 'oncoming_surge': surging drivers are scripted")


def _check_solvable(cfg: ScenarioFields) -> None:
    """Every sampled scene can be solved, and only by overtaking."""
    if cfg.lead_speed[1] > cfg.speed_limit:
        raise ScenarioError(
            f"field 'lead_speed': high {cfg.lead_speed[1]} m/s exceeds speed_limit "
            f"{cfg.speed_limit} m/s, so there would be nothing to overtake"
        )
    # A stop behind the lead must be possible at a comfortable deceleration, whatever is sampled.
    stop = (cfg.ego_speed[1] - cfg.lead_speed[0]) ** 2 / (2 * COMFORT_DECEL) + STOP_MARGIN
    if cfg.lead_gap[0] - VEHICLE_LENGTH < stop:
        raise ScenarioError(
            f"field 'lead_gap': low {cfg.lead_gap[0]} m leaves no room to stop behind the lead "
            f"from ego_speed high {cfg.ego_speed[1]} m/s (needs >= {stop + VEHICLE_LENGTH:.0f} m)"
        )
    # Never overtaking: the ego ends at least one vehicle length behind the first lead.
    best_keep = cfg.lead_gap[1] + cfg.lead_speed[1] * cfg.time_limit - VEHICLE_LENGTH
    if best_keep >= cfg.route_length:
        raise ScenarioError(
            f"field 'route_length': a planner that never overtakes could reach {best_keep:.0f} m "
            f"of the {cfg.route_length:.0f} m route; slow the leads or shorten time_limit"
        )


def _check_start(cfg: ScenarioFields) -> None:
    """The ego starts on the road: in its lane, or pulled out no further than the oncoming lane."""
    if cfg.ego_lateral_offset + cfg.ego_pull_out[1] > LANE_WIDTH:
        raise ScenarioError(
            "field 'ego_pull_out': high plus ego_lateral_offset must stay on the road, at most "
            f"the oncoming lane's centre (<= {LANE_WIDTH:.0f} m)"
        )
