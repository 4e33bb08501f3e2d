"""Scenario files are checked when loaded: types, signs, physical bounds, YAML shape and syntax,
each refused in one line naming the file and the field; a fuzz test over the whole field space."""

from __future__ import annotations

import math
import time
from dataclasses import fields
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from envs.expert import Expert
from envs.scenario import (
    BOUNDS,
    ScenarioConfig,
    ScenarioError,
    discover,
    discover_roles,
    load_scenario,
    with_reward,
)
from envs.wrappers import make_plan_env

BAD = {
    "empty": ("", "an empty file"),
    "a list": ("- 1\n- 2\n", "got list"),
    "a syntax error": ("role: demo\nlead_count: [1, 2\nlead_gap: 3\n", "line 3: not valid YAML"),
    "10,000 oncoming vehicles": ("oncoming_count: [10000, 10000]\n", "field 'oncoming_count'"),
    "10,000 leads": ("lead_count: [1, 10000]\n", "field 'lead_count'"),
    "a heading error of 3 rad": ("ego_heading_error: 3.0\n", "field 'ego_heading_error'"),
    "a negative heading error": ("ego_heading_error: -0.1\n", "field 'ego_heading_error'"),
    "a negative lateral offset": ("ego_lateral_offset: -1.0\n", "field 'ego_lateral_offset'"),
    "an endless episode": ("time_limit: .inf\n", "field 'time_limit'"),
    "a NaN period": (
        "traffic:\n  leads: idm\n  lead_speed_period: .nan\n",
        "field 'traffic.lead_speed_period'",
    ),
    "a speed limit of 1e9": ("speed_limit: 1.0e9\n", "field 'speed_limit'"),
    "a NaN reward": ("reward:\n  collision: .nan\n", "field 'reward.collision'"),
    "an infinite reward": ("reward:\n  progress: .inf\n", "field 'reward.progress'"),
    "a fractional count": ("lead_count: [1.5, 2]\n", "field 'lead_count[0]'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_files_are_refused_in_one_line_naming_file_and_field(tmp_path, case):
    text, expected = BAD[case]
    path = tmp_path / "mine.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message and expected in message, message


def test_a_negative_zero_is_zero(tmp_path):
    """-0.0 passes every bound, but numpy's uniform rejects the range (0.0, -0.0) and the
    symmetric draw of -0.0 (it once crashed the env's reset): a file's -0.0 loads as 0.0."""
    path = tmp_path / "zeros.yaml"
    path.write_text(
        yaml.safe_dump({**BASE, "ego_lateral_offset": -0.0, "ego_pull_out": [0.0, -0.0]})
    )
    cfg = load_scenario(path)
    assert math.copysign(1.0, cfg.ego_lateral_offset) == 1.0
    assert [math.copysign(1.0, v) for v in cfg.ego_pull_out] == [1.0, 1.0]
    make_plan_env(path).reset(seed=0)


def test_a_reward_override_is_checked_like_the_file():
    with pytest.raises(ScenarioError, match=r"field 'reward\.collision'"):
        with_reward(load_scenario("clear"), {"collision": float("nan")})


def test_a_malformed_file_fails_only_where_its_family_is_used(tmp_path):
    (tmp_path / "good.yaml").write_text("role: demo\n")
    (tmp_path / "broken.yaml").write_text("time_limit: [oops\n")
    assert discover_roles(tmp_path) == {"good": "demo"}
    assert list(discover(tmp_path)) == ["good", "broken"]  # listed last, read where it is used
    with pytest.raises(ScenarioError, match=r"broken\.yaml: line 2: not valid YAML"):
        load_scenario(tmp_path / "broken.yaml")


def test_every_built_in_family_lies_within_the_bounds():
    for path in discover().values():
        load_scenario(path)  # raises if a bound were too tight for a shipped family


# --- fuzz: a built-in family with some fields replaced by anything, legal or not --------------

BASE = {
    k: list(v) if isinstance(v, tuple) else v
    for k, v in vars(load_scenario("clear")).items()
    if k not in ("name", "traffic", "reward")
}
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.floats(-5.0, 60.0),
    st.integers(-3, 12),
    st.sampled_from([0, 1, 10, 11, 300, 10_000, 1e9, -1.0]),
)
VALUES = st.one_of(
    NUMBERS,
    st.lists(NUMBERS, min_size=0, max_size=3),
    st.sampled_from(["abc", True, None, {"x": 1}]),
)
TOP = [f.name for f in fields(ScenarioConfig) if f.name not in ("name", "traffic", "reward")]
NESTED = [k for k in BOUNDS if "." in k] + ["traffic.leads", "traffic.oncoming"]


def _legal(key: str) -> st.SearchStrategy:
    """A value within the field's bounds: a number, or a sorted pair for a range."""
    low, high = BOUNDS[key]
    one = st.integers(low, high) if isinstance(low, int) else st.floats(low, high)
    if isinstance(BASE.get(key), list):
        return st.lists(one, min_size=2, max_size=2).map(sorted)
    return one


@st.composite
def scenario_texts(draw) -> str:
    kind = draw(st.sampled_from(["mutated", "mutated", "mutated", "empty", "list", "garbage"]))
    if kind == "empty":
        return ""
    if kind == "list":
        return yaml.safe_dump(draw(st.lists(NUMBERS, max_size=3)))
    if kind == "garbage":
        return draw(st.sampled_from(["{", "a: [1,", ": :", "lead_gap: [1, 2]]"]))
    data: dict = dict(BASE)
    for key in draw(st.lists(st.sampled_from(TOP + NESTED), min_size=1, max_size=3)):
        value = draw(_legal(key) if key in BOUNDS and draw(st.booleans()) else VALUES)
        if "." in key:
            group, name = key.split(".")
            data.setdefault(group, {})[name] = value
        else:
            data[key] = value
    if draw(st.booleans()):  # a legal value of a field that needs another to be set
        data.setdefault("traffic", {})["leads"] = draw(st.sampled_from(["idm", "scripted"]))
    return yaml.safe_dump(data)


def _numbers(cfg: object) -> list[float]:
    out = []
    for value in vars(cfg).values():
        if hasattr(value, "__dataclass_fields__"):
            out += _numbers(value)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out.append(value)
        elif isinstance(value, tuple):
            out += list(value)
    return out


@example(text="")  # once run as an all-defaults family
@example(text=yaml.safe_dump({**BASE, "oncoming_count": [10_000, 10_000]}))  # once hung
@example(text=yaml.safe_dump({**BASE, "reward": {"collision": math.nan}}))  # once trained on NaN
@example(text=yaml.safe_dump({**BASE, "ego_lateral_offset": -0.0, "ego_pull_out": [0.0, -0.0]}))
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(text=scenario_texts())
def test_fuzzed_files_load_and_end_in_time_or_fail_in_one_line(tmp_path: Path, text: str):
    path = tmp_path / "fuzzed.yaml"
    path.write_text(text)
    try:
        cfg = load_scenario(path)
    except ScenarioError as exc:
        message = str(exc)
        assert "\n" not in message and str(path) in message, message
        assert "field '" in message or "mapping" in message or "YAML" in message, message
        return
    assert text.strip() and isinstance(yaml.safe_load(text), dict)  # empty or non-mapping: refused
    assert all(math.isfinite(v) for v in _numbers(cfg)), cfg  # NaN / inf: refused
    env, expert = make_plan_env(path), Expert()
    obs, _ = env.reset(seed=0)
    start, plans, done = time.perf_counter(), 0, False
    while not done:
        obs, _, terminated, truncated, _ = env.step(expert(obs, env))
        plans += 1
        done = terminated or truncated
    assert plans <= cfg.time_limit * 2 + 1  # the episode ends by its time limit (2 plans/s)
    assert time.perf_counter() - start < 30.0  # and a small scene keeps it quick
