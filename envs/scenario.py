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
inclusive). A YAML file overrides any subset of the defaults; an unknown key, a bad range or an
unsolvable setting is a ``ScenarioError`` whose one line names the file and the field.
``validate`` rejects a scenario in which a planner that never overtakes could still finish the
route, so "overtaking is needed" is a checked property of every family.

Families are discovered: every YAML at the top level of ``configs/scenarios/`` is a family named by
its file stem, and ``FAMILIES`` lists them by role (``ROLES`` order), then by name. Anywhere a
family is named, a path to a YAML file works as well (``resolve_family``, ``family_name``). A
family's ``role`` says how the pipeline may use it: ``demo`` families give demonstrations (and may
be trained on), ``train`` families are trained on but never demonstrated, ``held_out`` families
are only evaluated. How to write one: docs/scenarios.md.
"""

from __future__ import annotations

import copy
import functools
import io
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

from envs.geometry import CENTRE_LINE_Y as CENTRE_LINE_Y
from envs.geometry import EGO_LANE_Y as EGO_LANE_Y
from envs.geometry import EGO_START_X as EGO_START_X
from envs.geometry import LANE_WIDTH as LANE_WIDTH
from envs.geometry import ONCOMING_LANE_Y as ONCOMING_LANE_Y
from envs.geometry import ROAD_Y_MAX as ROAD_Y_MAX
from envs.geometry import ROAD_Y_MIN as ROAD_Y_MIN
from envs.geometry import VEHICLE_LENGTH as VEHICLE_LENGTH
from envs.scenario_checks import BOUNDS as BOUNDS
from envs.scenario_checks import ROLES as ROLES
from envs.scenario_checks import TRAFFIC_MODELS as TRAFFIC_MODELS
from envs.scenario_checks import ScenarioError as ScenarioError
from envs.scenario_checks import validate as validate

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
class TrafficConfig:
    """How the other vehicles drive, per role: ``scripted`` at constant speed along their lane,
    or ``idm``, highway-env's ``IDMVehicle`` (no lane changes) keeping its gap to whatever is
    ahead in its lane, the ego included: leads brake for an ego that cuts in, oncoming drivers
    brake for an ego in their lane."""

    leads: str = field(default="scripted", metadata=_help("scripted | idm"))
    oncoming: str = field(default="scripted", metadata=_help("scripted | idm"))
    lead_speed_period: float = field(
        default=0.0,
        metadata=_help(
            "[s] idm leads: the first lead draws a new desired speed from lead_speed this often "
            "(0: it keeps one), so the column speeds up and slows down"
        ),
    )


@dataclass
class ScenarioConfig:
    """One scenario family: road, traffic and perturbation ranges (units in each help text)."""

    name: str = field(default="clear", metadata=_help("family name (a file's: its stem)"))
    role: str = field(default="train", metadata=_help("demo | train | held_out"))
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
    ego_pull_out: tuple[float, float] = field(
        default=(0.0, 0.0),
        metadata=_help(
            "[m] the ego starts this far left of its lane centre, an overtake already begun "
            "(0: in its lane; 2: on the centre line; 4: in the oncoming lane)"
        ),
    )
    ego_pull_out_heading: tuple[float, float] = field(
        default=(0.0, 0.0),
        metadata=_help("[rad] with ego_pull_out: the ego's initial heading towards the left"),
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
    lead_stop: bool = field(
        default=False,
        metadata=_help(
            "the lead column brakes to a standstill once, stands, and moves off again "
            "(scripted leads; every lead at once, so the column keeps its spacing)"
        ),
    )
    lead_stop_at: tuple[float, float] = field(
        default=(5.0, 20.0), metadata=_help("[s] lead_stop: when the column starts braking")
    )
    lead_stop_duration: tuple[float, float] = field(
        default=(2.0, 8.0), metadata=_help("[s] lead_stop: how long it stands")
    )
    lead_stop_decel: float = field(
        default=3.0, metadata=_help("[m/s^2] lead_stop: its braking to the standstill")
    )
    lead_start_accel: float = field(
        default=1.5, metadata=_help("[m/s^2] lead_stop: its acceleration back to lead_speed")
    )
    oncoming_surge: tuple[float, float] = field(
        default=(0.0, 0.0),
        metadata=_help(
            "[m/s] speed every oncoming vehicle adds once the ego pulls out (0: none); the "
            "expert's constant-speed prediction turns unsafe mid-manoeuvre"
        ),
    )
    oncoming_surge_accel: float = field(
        default=4.0, metadata=_help("[m/s^2] oncoming_surge: the oncoming vehicles' acceleration")
    )
    oncoming_surge_trigger: float = field(
        default=2.0,
        metadata=_help(
            "[m] oncoming_surge: starts once the ego's centre is this far left of its lane "
            "centre (2: on the centre line)"
        ),
    )
    traffic: TrafficConfig = field(
        default_factory=TrafficConfig, metadata=_help("driver models of leads and oncoming")
    )
    reward: RewardConfig = field(default_factory=RewardConfig, metadata=_help("reward weights"))

    def __post_init__(self) -> None:
        # omegaconf hands tuples back as lists; restore them so configs compare and hash equal.
        for f in fields(self):
            value = getattr(self, f.name)
            value = tuple(value) if isinstance(value, list) else value
            setattr(self, f.name, _positive_zero(value))
        validate(self)

    @property
    def road_length(self) -> float:
        """[m] long enough to hold the route and every spawned oncoming vehicle."""
        reach = (self.ego_speed[1] + self.oncoming_speed[1]) * self.oncoming_first_meet[1]
        tail = self.oncoming_count[1] * self.oncoming_gap[1]
        return EGO_START_X + max(self.route_length + 200.0, reach + tail + 100.0)


def _positive_zero(value: object) -> object:
    """-0.0 -> 0.0, in a range too. A file may write -0.0, which passes every bound, but numpy's
    uniform rejects the range (0.0, -0.0) and the symmetric draw of -0.0 (it reads the sign bit
    of high - low)."""
    if isinstance(value, float):
        return value + 0.0
    if isinstance(value, tuple):
        return tuple(v + 0.0 if isinstance(v, float) else v for v in value)
    return value


def _is_path(spec: str | Path) -> bool:
    return Path(spec).suffix in (".yaml", ".yml")


def _read(path: Path) -> ScenarioConfig:
    """The scenario of one YAML file, named by its stem; errors name the file and the field."""
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    return copy.deepcopy(_parse(path, text))  # a caller may change its copy


# Kept by the file's text, so an edited file is read anew (errors are never kept): omegaconf's
# schema merge costs about 40 ms a file (0.2 ms a cached read), and planning a sweep reads the
# same few files hundreds of times, since a stage key holds its families' definitions.
@functools.lru_cache(maxsize=256)
def _parse(path: Path, text: str) -> ScenarioConfig:
    """``_read`` of ``text``, the contents of ``path``."""
    try:
        raw = OmegaConf.load(io.StringIO(text))
        if not isinstance(raw, DictConfig) or not raw:
            raise ScenarioError(
                "must be a mapping of scenario fields (docs/scenarios.md), got "
                + ("an empty file" if not raw else type(OmegaConf.to_object(raw)).__name__)
            )
        if raw.get("name", path.stem) != path.stem:
            raise ScenarioError(f"field 'name': {raw.name!r} differs from the file name")
        raw.name = path.stem
        merged = OmegaConf.merge(OmegaConf.structured(ScenarioConfig), raw)
        return OmegaConf.to_object(merged)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        reason = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{path}:{where}: not valid YAML ({reason})") from None
    except ConfigKeyError as exc:
        parent = exc.full_key.rpartition(".")[0]
        known = [f.name for f in fields(_nested(parent))]
        raise ScenarioError(
            f"{path}: field '{exc.full_key}': unknown; allowed: {', '.join(known)}"
        ) from None
    except OmegaConfBaseException as exc:
        reason = str(exc).splitlines()[0]
        key = exc.full_key or _culprit(raw)
        raise ScenarioError(f"{path}: field '{key}': {reason}") from None
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def _culprit(raw: DictConfig) -> str:
    """The top-level field a failed merge came from (omegaconf names none when a whole group,
    or a range, is given a value of the wrong shape)."""
    schema = OmegaConf.structured(ScenarioConfig)
    for key in raw:
        try:
            OmegaConf.merge(schema, {key: raw[key]})
        except OmegaConfBaseException:
            return str(key)
    return ""


def _nested(key: str) -> type:
    """The dataclass that holds fields under ``key`` ("" -> ScenarioConfig)."""
    return {"": ScenarioConfig, "traffic": TrafficConfig, "reward": RewardConfig}.get(
        key, ScenarioConfig
    )


def discover(directory: Path = SCENARIO_DIR) -> dict[str, Path]:
    """Family name -> YAML for every file at the top level of ``directory``, ordered by role
    (demo, train, held_out, then malformed files), then name."""
    roles = discover_roles(directory)
    found = sorted(directory.glob("*.yaml"))
    rank = {p.stem: ROLES.index(roles[p.stem]) if p.stem in roles else len(ROLES) for p in found}
    return {p.stem: p for p in sorted(found, key=lambda p: (rank[p.stem], p.stem))}


def discover_roles(directory: Path = SCENARIO_DIR) -> dict[str, str]:
    """Family name -> role of every well-formed file in ``directory``. A malformed file is left
    out here and refused, with its error, only where its family is used: it fails no other
    script."""
    roles = {}
    for path in sorted(directory.glob("*.yaml")):
        try:
            roles[path.stem] = _read(path).role
        except ScenarioError:
            continue
    return roles


FAMILY_ROLES = discover_roles()
FAMILY_FILES = discover()
FAMILIES = tuple(FAMILY_FILES)


def resolve_family(spec: str | Path) -> Path:
    """The YAML of a family given by name or by path; a path named like a built-in family but
    elsewhere is refused, so a name always means one scenario."""
    if not _is_path(spec):
        if spec not in FAMILY_FILES:
            raise ScenarioError(
                f"unknown family {spec!r}; allowed: {', '.join(FAMILIES)} or a path to a "
                "scenario YAML"
            )
        return FAMILY_FILES[spec]
    path = Path(spec)
    known = FAMILY_FILES.get(path.stem)
    if known is not None and path.resolve() != known.resolve():
        raise ScenarioError(
            f"{path}: the name {path.stem!r} is a built-in family's ({known}); rename the file"
        )
    return path


def family_name(spec: str | Path) -> str:
    """A family's name: the spec itself, or a YAML path's stem."""
    return Path(spec).stem if _is_path(spec) else str(spec)


def with_reward(cfg: ScenarioConfig, overrides: dict[str, float]) -> ScenarioConfig:
    """The scenario with some reward weights replaced (a run's ``env.reward`` overrides)."""
    known = [f.name for f in fields(RewardConfig)]
    unknown = [k for k in overrides if k not in known]
    if unknown:
        raise ScenarioError(f"reward terms {unknown} are unknown; allowed: {', '.join(known)}")
    return replace(cfg, reward=replace(cfg.reward, **overrides))


def load_scenario(spec: str | Path) -> ScenarioConfig:
    """Load a family by name (``configs/scenarios/<name>.yaml``) or from a YAML path."""
    return _read(resolve_family(spec))
