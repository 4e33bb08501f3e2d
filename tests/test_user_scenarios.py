"""A family is any scenario YAML: discovered or given by path, its role declared and checked,
its traffic scripted or reactive (IDM)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from cli import run_script as _run

from envs.expert import Expert
from envs.mixture import FamilyMixEnv
from envs.overtaking import OvertakingEnv
from envs.scenario import (
    EGO_LANE_Y,
    FAMILIES,
    ScenarioError,
    TrafficConfig,
    discover,
    family_name,
    load_scenario,
)
from envs.seeds import seeds
from envs.traffic import ReactiveVehicle, ScriptedVehicle
from envs.wrappers import PlanEnv
from rl_bridge.data import DemoDataset
from rl_bridge.errors import ConfigError
from rl_bridge.families import load_families

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "configs" / "scenarios" / "examples" / "country-road.yaml"
FAMILY_YAML = """\
role: demo
lead_count: [1, 1]
lead_speed: [7.0, 9.0]
oncoming_count: [1, 2]
oncoming_first_meet: [8.0, 20.0]
oncoming_gap: [100.0, 200.0]
traffic:
  leads: idm
  oncoming: idm
reward:
  completion: 7.0
"""


def _write(directory: Path, name: str, text: str) -> Path:
    path = directory / f"{name}.yaml"
    path.write_text(text)
    return path


def test_the_built_in_families_are_discovered_in_role_order():
    assert FAMILIES == (
        "clear", "parked", "stop-and-go", "abort", "abort-wide", "oncoming", "abort-hard",
        "oncoming-hard",
    )  # fmt: skip
    roles = [load_scenario(f).role for f in FAMILIES]
    assert roles == ["demo"] * 3 + ["train"] * 3 + ["held_out"] * 2


def test_discovery_lists_any_yaml_by_role_then_name(tmp_path):
    _write(tmp_path, "zeta", "role: demo\n")
    _write(tmp_path, "alpha", "role: held_out\n")
    _write(tmp_path, "mid", "role: train\n")
    assert list(discover(tmp_path)) == ["zeta", "mid", "alpha"]


def test_a_family_by_path_is_named_by_its_file(tmp_path):
    path = _write(tmp_path, "my-road", FAMILY_YAML)
    scenario = load_scenario(str(path))
    assert scenario.name == family_name(str(path)) == "my-road"
    assert scenario.traffic == TrafficConfig("idm", "idm", 0.0)
    assert scenario.reward.completion == 7.0 and scenario.reward.collision == -10.0


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("lead_cuont: [1, 2]\n", "lead_cuont"),
        ("traffic:\n  leeds: idm\n", "traffic.leeds"),
        ("lead_gap: [100.0, 60.0]\n", "lead_gap"),
        ("route_length: fast\n", "route_length"),
        ("role: teacher\n", "role"),
        ("traffic:\n  oncoming: human\n", "traffic.oncoming"),
        ("lead_gap: [20.0, 30.0]\n", "lead_gap"),  # no room to stop behind the lead
        ("lead_speed: [20.0, 24.0]\n", "route_length"),  # finishes without overtaking
        ("lead_speed: [0.0, 0.0]\ntraffic:\n  leads: idm\n", "traffic.leads"),
        ("lead_stop: true\ntraffic:\n  leads: idm\n", "lead_stop"),  # a stop is scripted
        ("lead_stop: true\nlead_stop_decel: 0.0\n", "lead_stop_decel"),
        ("lead_stop: true\nlead_stop_at: [9.0, 3.0]\n", "lead_stop_at"),
        ("oncoming_surge: [5.0, 8.0]\ntraffic:\n  oncoming: idm\n", "oncoming_surge"),
        ("oncoming_surge: [5.0, 8.0]\noncoming_surge_accel: 0.0\n", "oncoming_surge_accel"),
        ("oncoming_surge: [5.0, 8.0]\noncoming_surge_trigger: 6.0\n", "oncoming_surge_trigger"),
        ("ego_pull_out: [3.0, 5.0]\n", "ego_pull_out"),  # off the road
        ("ego_pull_out_heading: [0.2, 0.9]\n", "ego_pull_out_heading"),
    ],
)
def test_a_bad_yaml_fails_in_one_line_naming_file_and_field(tmp_path, text, field):
    path = _write(tmp_path, "broken", text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    message = str(info.value)
    assert "\n" not in message and str(path) in message and f"field '{field}'" in message
    cli = _run("evaluate.py", "--policy", "expert", "--scenarios", str(path), ok=False)
    assert cli.returncode == 2
    assert cli.stderr.count("\n") == 1 and str(path) in cli.stderr and field in cli.stderr


def test_a_file_is_read_anew_once_edited_and_each_load_is_its_own(tmp_path):
    # scenarios are kept by their text (planning a sweep reads each file hundreds of times)
    path = _write(tmp_path, "edited", "reward:\n  collision: -5.0\n")
    first = load_scenario(str(path))
    first.reward.collision = 123.0  # a caller's change stays in its own copy
    assert load_scenario(str(path)).reward.collision == -5.0
    path.write_text("reward:\n  collision: -6.0\n")  # the same size, within one clock tick
    assert load_scenario(str(path)).reward.collision == -6.0
    path.write_bytes(b"reward:\n  collision: \xff\n")
    with pytest.raises(ScenarioError, match=f"^{path}: not UTF-8 text"):
        load_scenario(str(path))


def test_a_path_may_not_reuse_a_built_in_name(tmp_path):
    with pytest.raises(ScenarioError, match="built-in family"):
        load_scenario(str(_write(tmp_path, "clear", "role: demo\n")))


def test_roles_decide_what_may_be_demonstrated_and_trained_on(tmp_path):
    path = str(_write(tmp_path, "mine", FAMILY_YAML.replace("role: demo", "role: train")))
    with pytest.raises(ConfigError, match="'mine' has role train; demonstrations come only"):
        load_families(["clear", path], "families", roles=("demo",))
    with pytest.raises(ConfigError, match="'oncoming-hard' has role held_out"):
        load_families(["oncoming-hard"], "env.families", roles=("demo", "train"))
    assert [s.name for s in load_families(["clear", path], "env.families")] == ["clear", "mine"]


def test_fine_tuning_a_held_out_family_is_refused_in_one_line():
    result = _run(
        "finetune_rl.py",
        "--config",
        "configs/tiny/finetune.yaml",
        "env.families=[clear,oncoming-hard]",
        "env.weights=[1,1]",
        ok=False,
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "'oncoming-hard' has role held_out" in result.stderr


def _drive(env: OvertakingEnv, seed: int, steps: int, steering: float) -> list[list[float]]:
    """Speeds of the other vehicles over ``steps`` control steps of a fixed action."""
    env.reset(seed=seed)
    speeds = []
    for _ in range(steps):
        env.step(np.array([0.0, steering]))
        speeds.append([float(v.speed) for v in env.others])
        if env.vehicle.crashed:
            break
    return speeds


def test_idm_oncoming_drivers_brake_for_an_ego_in_their_lane_scripted_ones_do_not():
    base = replace(load_scenario("oncoming"), oncoming_count=(1, 1), oncoming_first_meet=(4.0, 4.0))
    for model, brakes in (("scripted", False), ("idm", True)):
        scenario = replace(base, traffic=TrafficConfig("scripted", model))
        env = OvertakingEnv(scenario)
        speeds = _drive(env, seed=1, steps=40, steering=-0.05)  # drift into the oncoming lane
        oncoming = [s[-1] for s in speeds]
        assert env.vehicle.position[1] < 2.0  # the ego is in the oncoming lane
        assert isinstance(env.others[-1], ReactiveVehicle if brakes else ScriptedVehicle)
        assert (min(oncoming) < oncoming[0] - 3.0) is brakes


def test_idm_leads_vary_their_speed_and_the_expert_still_drives():
    scenario = replace(
        load_scenario("clear"),
        oncoming_count=(0, 0),
        traffic=TrafficConfig("idm", "scripted", lead_speed_period=2.0),
    )
    env = PlanEnv(OvertakingEnv(scenario))
    expert = Expert()
    obs, _ = env.reset(seed=4)
    lead_speeds, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(expert(obs, env))
        lead_speeds.append(float(env.unwrapped.others[0].speed))
        done = terminated or truncated
    assert info["success"]
    assert max(lead_speeds) - min(lead_speeds) > 1.0  # it sped up and slowed down


def test_the_traffic_model_draws_nothing_from_the_seed():
    """Scripted and IDM traffic start from the same scene for a seed: the option changes how the
    other vehicles drive, not which scene the seed gives (so the four families' episodes stay)."""
    scripted = OvertakingEnv("clear")
    idm = OvertakingEnv(replace(load_scenario("clear"), traffic=TrafficConfig("idm", "idm")))
    for seed in range(5):
        scripted.reset(seed=seed)
        idm.reset(seed=seed)
        assert all(isinstance(v, ScriptedVehicle) for v in scripted.others)
        assert all(isinstance(v, ReactiveVehicle) for v in idm.others)
        np.testing.assert_allclose(scripted.vehicle_states()[1], idm.vehicle_states()[1])
        np.testing.assert_array_equal(scripted.vehicle_states()[0], idm.vehicle_states()[0])


def test_the_mixture_numbers_families_in_its_own_order_and_overrides_rewards(tmp_path):
    path = str(_write(tmp_path, "mine", FAMILY_YAML))
    mix = FamilyMixEnv([path, "clear"], [0.5, 0.5], reward={"collision": -25.0})
    assert [e.unwrapped.scenario.reward.collision for e in mix.envs] == [-25.0, -25.0]
    assert mix.envs[0].unwrapped.scenario.reward.completion == 7.0  # the family's own weight
    seen = set()
    for seed in range(12):
        _, info = mix.reset(seed=seed)
        seen.add(info["family_id"])
        assert (
            mix.envs[info["family_id"]].unwrapped.scenario.name
            == ("mine", "clear")[info["family_id"]]
        )
    assert seen == {0, 1}
    with pytest.raises(ScenarioError, match="reward terms"):
        FamilyMixEnv(["clear"], [1.0], reward={"speeding": -1.0})


def test_example_family_loads_with_reactive_traffic():
    scenario = load_scenario(str(EXAMPLE))
    assert scenario.role == "train" and scenario.traffic.leads == scenario.traffic.oncoming == "idm"
    assert scenario.name not in FAMILIES


def test_a_family_by_path_is_collected_fine_tuned_and_evaluated(tmp_path):
    path = str(_write(tmp_path, "my-road", FAMILY_YAML))
    demos, pre, ft = tmp_path / "demos", tmp_path / "pre", tmp_path / "ft"
    _run("collect_demos.py", "--config", "configs/tiny/collect.yaml", f"families=[{path}]",
         f"out={demos}")  # fmt: skip
    data = DemoDataset.load(demos)
    assert data.meta["family_names"][len(FAMILIES)] == "my-road"
    assert set(data.frames["family"].tolist()) == {len(FAMILIES)}
    _run("pretrain_il.py", "--config", "configs/tiny/pretrain.yaml", f"data={demos}", f"out={pre}")
    _run(
        "finetune_rl.py",
        "--config",
        "configs/tiny/finetune.yaml",
        f"init={pre}/checkpoints/best.pt",
        f"out={ft}",
        f"env.families=[{path},clear]",
        "env.weights=[0.5,0.5]",
        "env.reward.collision=-30",
        f"eval.families=[{path}]",
    )
    assert "collision: -30.0" in (ft / "config.yaml").read_text()
    out = tmp_path / "eval.json"
    _run("evaluate.py", "--checkpoint", f"{ft}/checkpoints/best.pt", "--scenarios", path,
         "--episodes", "2", "--out", str(out), "--no-report")  # fmt: skip
    results = json.loads(out.read_text())["results"]
    assert list(results) == ["my-road"] and results["my-road"]["episodes"] == 2


def test_oncoming_drivers_surge_once_the_ego_pulls_out():
    """abort-hard's surge: no change while the ego keeps its lane; once its centre crosses the
    trigger, every oncoming vehicle speeds up by the episode's surge and holds it."""
    scenario = replace(
        load_scenario("abort-hard"), ego_pull_out=(0.0, 0.0), ego_pull_out_heading=(0.0, 0.0)
    )
    env = OvertakingEnv(scenario)
    seed = seeds("eval", 1)[0]
    kept = _drive(env, seed, 20, 0.0)
    assert kept[-1][env._n_leads :] == kept[0][env._n_leads :]  # constant speed in its lane
    first = kept[0][env._n_leads :]
    env.reset(seed=seed)
    for step in range(50):  # steer left into the oncoming lane, then straight on
        env.step(np.array([0.0, -0.3 if step < 6 else 0.0]))
    assert env._surged
    grown = np.array([v.speed for v in env.others[env._n_leads :]]) - np.array(first)
    assert grown == pytest.approx(np.full_like(grown, env._surge_speed), abs=1e-6)
    assert 5.0 <= env._surge_speed <= 10.0


def test_a_pull_out_start_puts_the_ego_left_of_its_lane_heading_out():
    env = OvertakingEnv("abort-hard")
    cfg = env.scenario
    for seed in seeds("eval", 5):
        env.reset(seed=seed)
        offset = EGO_LANE_Y - env.vehicle.position[1]
        assert cfg.ego_pull_out[0] <= offset <= cfg.ego_pull_out[1]
        assert -cfg.ego_pull_out_heading[1] <= env.vehicle.heading <= -cfg.ego_pull_out_heading[0]
