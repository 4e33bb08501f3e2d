"""OvertakingEnv / PlanEnv: API checks, scenario configs, seeds, determinism, bad plans."""

import functools
import itertools
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from highway_env.envs.common.action import ContinuousAction
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from tensordict import TensorDictBase
from torchrl.envs import GymWrapper, RewardSum, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

import envs
from envs.action import CheckedContinuousAction
from envs.batch import PlanEnvBatch
from envs.expert import Expert
from envs.mixture import FamilyMixEnv
from envs.overtaking import OvertakingEnv
from envs.road import AxisLaneNetwork, two_lane_road
from envs.scenario import FAMILIES, ScenarioConfig, load_scenario
from envs.seeds import SEED_RANGES, check_disjoint, seeds
from envs.wrappers import (
    INFO_SPEC_KEYS,
    REWARD_TERMS,
    InfoReader,
    fallback_plan,
    make_plan_env,
    make_torchrl_env,
)


@pytest.mark.parametrize("family", FAMILIES)
def test_gymnasium_check_env(family):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # check_env's advice on non-normalised Box bounds
        check_env(gym.make(envs.ENV_IDS[family]).unwrapped, skip_render_check=True)
        check_env(gym.make(envs.PLAN_ENV_IDS[family]).env.env, skip_render_check=True)


@pytest.mark.parametrize("family", FAMILIES)
def test_torchrl_check_env_specs(family):
    env = make_torchrl_env(family, seed=0)
    check_env_specs(env)
    td = env.rollout(3, break_when_any_done=False)
    for key in INFO_SPEC_KEYS:
        assert ("next", key) in td.keys(include_nested=True)
    assert td["observation"].shape == (3, 11, 9) and td["action"].shape == (3, 21)
    assert ("next", "rewards", "progress") in td.keys(include_nested=True)
    assert td["next", "family_id"].eq(FAMILIES.index(family)).all()


def test_torchrl_env_factory_pickles():
    factory = functools.partial(
        make_torchrl_env, "clear", seed=0, episode_seeds=seeds("rl_train", 4)
    )
    env = pickle.loads(pickle.dumps(factory))()
    assert env.observation_spec["observation"].shape == (11, 9)


def test_scenario_yaml_rejects_unknown_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\nlead_speeed: [1.0, 2.0]\n")
    with pytest.raises(Exception, match="lead_speeed"):
        load_scenario(path)


def test_scenario_where_keeping_could_finish_is_rejected():
    with pytest.raises(ValueError, match="never overtakes"):
        ScenarioConfig(lead_speed=(20.0, 22.0), ego_speed=(18.0, 22.0))


def test_every_family_loads_and_is_validated():
    for family in FAMILIES:
        cfg = load_scenario(family)
        assert cfg.name == family and isinstance(cfg.lead_speed, tuple)


def test_seed_ranges_disjoint_and_bounded():
    check_disjoint(SEED_RANGES)
    with pytest.raises(ValueError, match="overlap"):
        check_disjoint({"a": range(0, 10), "b": range(5, 20)})
    assert seeds("eval", 3) == [SEED_RANGES["eval"].start + i for i in range(3)]
    with pytest.raises(ValueError):
        seeds("demo", 10, offset=len(SEED_RANGES["demo"]) - 5)


def _expert_trajectory(seed: int, family: str = "oncoming-hard", steps: int = 25):
    env = make_plan_env(family)
    expert = Expert()
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(expert(obs, env))
        out.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.stack(out), np.array(rewards)


def test_same_seed_is_bit_identical_and_seeds_differ():
    obs_a, rew_a = _expert_trajectory(7)
    obs_b, rew_b = _expert_trajectory(7)
    assert obs_a.tobytes() == obs_b.tobytes() and rew_a.tobytes() == rew_b.tobytes()
    obs_c, _ = _expert_trajectory(8)
    assert obs_a[0].tobytes() != obs_c[0].tobytes()


def test_reward_is_weighted_sum_of_named_terms():
    env = make_plan_env("clear")
    expert = Expert()
    obs, info = env.reset(seed=3)
    weights = env.unwrapped.scenario.reward
    for _ in range(4):
        obs, reward, _, _, info = env.step(expert(obs, env))
        assert set(info["rewards"]) == set(REWARD_TERMS)
        expected = sum(getattr(weights, k) * v for k, v in info["rewards"].items())
        assert reward == pytest.approx(expected)
    assert info["rewards"]["progress"] > 0.0


@pytest.mark.parametrize(
    "bad",
    [
        np.full(21, np.nan),
        np.r_[np.zeros(20), np.inf],
        np.full(21, 1e9),
        np.full(21, -1e9),
        np.zeros(7),
        np.zeros(21),
    ],
)
def test_bad_plans_are_sanitised_counted_and_the_episode_goes_on(bad):
    env = make_plan_env("clear")
    obs, _ = env.reset(seed=1)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(bad)
        assert np.isfinite(obs).all() and np.isfinite(reward)
        if terminated or truncated:
            break
    sanitized = info["plans_nonfinite"] + info["plans_clipped"]
    if bad.shape == (21,) and np.isfinite(bad).all() and not np.abs(bad).max() > 1e3:
        assert sanitized == 0
    else:
        assert sanitized >= 1 and info["plan_sanitized"]


def test_episode_seed_schedule_and_reset_info():
    env = make_plan_env("parked", episode_seeds=[11, 12])
    first, _ = env.reset()
    env.reset()
    again, info = env.reset()
    assert first.tobytes() == again.tobytes()
    assert info["plans_nonfinite"] == 0 and info["route_completion"] == 0.0
    assert isinstance(env.unwrapped, OvertakingEnv)


# the env's own faster parts, each with highway-env's original: the patch target and the stock
HIGHWAY_ENV_PARTS = {
    "road": ("envs.overtaking.CheckedPairsRoad", Road),
    "lane lookup": (
        "envs.road.AxisLaneNetwork.get_closest_lane_index",
        RoadNetwork.get_closest_lane_index,
    ),
    "action": ("envs.action.CheckedContinuousAction.get_action", ContinuousAction.get_action),
}


@pytest.mark.parametrize("part", HIGHWAY_ENV_PARTS)
@pytest.mark.parametrize("family", ["abort", "stop-and-go"])
def test_the_envs_faster_parts_match_highway_env(family, part, monkeypatch):
    """CheckedPairsRoad skips pairs and far-apart vehicles, AxisLaneNetwork finds the closest
    lane in plain floats, CheckedContinuousAction skips checks that change nothing: every
    outcome stays highway-env's, the expert's episodes and straight-ahead ones that end in a
    collision, step by step."""
    straight = np.concatenate([np.stack([np.linspace(5, 50, 10), np.zeros(10)], 1).ravel(), [25]])

    def trace() -> list:
        env, expert, out = make_plan_env(family), Expert(), []
        for seed, plan_with in itertools.product((3, 4), ("expert", "straight")):
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                plan = expert(obs, env) if plan_with == "expert" else straight
                obs, reward, terminated, truncated, info = env.step(plan)
                done = terminated or truncated
                ego = env.base.vehicle
                out.append(
                    (obs.tobytes(), reward, *ego.position, ego.speed, ego.crashed, ego.lane_index)
                )
            out.append((info["collision_kind"], info["min_ttc"], info["elapsed"]))
        return out

    fast = trace()
    monkeypatch.setattr(*HIGHWAY_ENV_PARTS[part])
    assert trace() == fast
    assert any(row[0] for row in fast if len(row) == 3)  # some episode did collide


def _crossing_network() -> AxisLaneNetwork:
    """Lanes along y (north- and southbound) beside one along x: another graph order and axis."""
    net = AxisLaneNetwork()
    net.add_lane("s", "n", StraightLane([2.0, 0.0], [2.0, 200.0]))
    net.add_lane("w", "e", StraightLane([0.0, 50.0], [300.0, 50.0]))
    net.add_lane("n", "s", StraightLane([6.0, 200.0], [6.0, 0.0]))
    return net


@pytest.mark.parametrize("network", ["two-lane road", "crossing"])
def test_axis_lane_lookup_is_highway_envs_on_edge_cases(network):
    """Random poses and the ties between lanes (the two oncoming lanes differ only in heading;
    midway between lane centres), beyond the road's ends, and non-finite positions."""
    net = two_lane_road(300.0, 20.0) if network == "two-lane road" else _crossing_network()
    assert net._axis_lanes is not None
    rng = np.random.default_rng(0)
    coordinates = [0.0, 2.0, 4.0, -2.0, 6.0, 1e-300, 50.0, *rng.uniform(-8, 60, 4)]
    headings = [0.0, np.pi, -np.pi, np.pi / 2, -np.pi / 2, np.pi / 4, 3 * np.pi]
    poses = [
        (np.array(xy), h)
        for c, h in itertools.product(coordinates, [*headings, *rng.uniform(-7, 7, 4)])
        for xy in ([rng.uniform(-30, 330), c], [c, rng.uniform(-30, 230)])
        for _ in range(10)
    ]
    poses += [(np.array([np.nan, 4.0]), 0.0), (np.array([10.0, np.inf]), 0.1)]
    poses += [(np.zeros(2), np.nan), (np.array([1e308, 4.0]), 0.0)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy on the non-finite poses
        for position, heading in poses:
            stock = RoadNetwork.get_closest_lane_index(net, position, heading)
            assert net.get_closest_lane_index(position, heading) == stock
    tilted = AxisLaneNetwork()
    tilted.add_lane("a", "b", StraightLane([0.0, 0.0], [10.0, 10.0]))
    assert tilted._axis_lanes is None  # highway-env's own lookup then


def test_checked_action_is_highway_envs_on_any_action():
    env = OvertakingEnv("clear")
    env.reset(seed=0)
    assert isinstance(env.action_type, CheckedContinuousAction)
    actions = [
        np.array([0.3, -0.7], dtype=np.float32),
        np.array([1.0, -1.0], dtype=np.float32),
        np.array([1.5, -3.0]),  # clipped
        np.array([1, 0]),  # integers
        [0.2, 0.1],  # not an array
    ]
    for a in actions:
        assert env.action_type.get_action(a) == ContinuousAction.get_action(env.action_type, a)
    with pytest.raises(ValueError, match="finite"):
        env.action_type.get_action(np.array([np.nan, 0.0], dtype=np.float32))


def _family_mix(i: int) -> FamilyMixEnv:
    first = seeds("rl_train", 1, offset=40 * i)[0]
    return FamilyMixEnv(
        ["oncoming", "abort-wide", "clear", "parked", "stop-and-go"],
        [0.35, 0.35, 0.05, 0.05, 0.2],
        episode_seeds=range(first + 1, first + 40),
    )


def _gym_wrapped(i: int) -> GymWrapper:
    env = GymWrapper(_family_mix(i))
    env.set_info_dict_reader(InfoReader())
    env.set_seed(seeds("rl_train", 1, offset=40 * i)[0])
    return env


def test_a_plan_env_batch_steps_as_torchrl_serial_env_of_gym_wrappers_does():
    """Bit for bit, through episode ends and partial resets: fine-tuning's recorded runs
    depend on it (PlanEnvBatch replaced that stack in the collector's workers)."""
    n = 3
    serial = TransformedEnv(
        SerialEnv(n, [functools.partial(_gym_wrapped, i) for i in range(n)]), RewardSum()
    )
    mixes = [_family_mix(i) for i in range(n)]
    for i, env in enumerate(mixes):
        env.reset(seed=seeds("rl_train", 1, offset=40 * i)[0])
    batch = TransformedEnv(PlanEnvBatch(mixes), RewardSum())
    check_env_specs(PlanEnvBatch([_family_mix(i) for i in range(n)]))
    for spec in ("full_observation_spec", "full_action_spec", "full_reward_spec", "full_done_spec"):
        assert getattr(serial, spec) == getattr(batch, spec), spec

    def assert_same(a: TensorDictBase, b: TensorDictBase) -> None:
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in a.keys(True, True):
            assert a[key].dtype == b[key].dtype and torch.equal(a[key], b[key]), key

    generator = torch.Generator().manual_seed(0)
    straight = torch.as_tensor(fallback_plan(15.0))
    spread = torch.tensor([0.0, 2.0] * 10 + [4.0])
    a, b = serial.reset(), batch.reset()
    assert_same(a, b)
    ended = 0
    for _ in range(80):
        plans = straight + spread * torch.randn(n, 21, generator=generator)
        a["action"], b["action"] = plans, plans.clone()
        out_a, a = serial.step_and_maybe_reset(a)
        out_b, b = batch.step_and_maybe_reset(b)
        assert_same(out_a, out_b)
        assert_same(a, b)
        ended += int(out_a["next", "done"].sum())
    assert ended >= 2 * n  # the episodes ended and were reset, some while others ran on


def test_a_plan_env_batchs_seed_sets_every_envs_next_episodes():
    """``set_seed(s)`` resets env i with s + i; an env without episode seeds then draws the
    episodes that follow from it, so the same seed gives the same batch of episodes."""

    def first_observations(seed: int) -> torch.Tensor:
        mixes = [FamilyMixEnv(["clear", "parked"], [0.5, 0.5]) for _ in range(2)]
        batch = PlanEnvBatch(mixes)
        batch.set_seed(seed)
        return batch.reset()["observation"]

    same, again, other = first_observations(7), first_observations(7), first_observations(8)
    assert torch.equal(same, again)
    assert not torch.equal(same[0], same[1]) and not torch.equal(same, other)
