"""Data aggregation: expert relabels of the planner's states, seeds, warm start, resuming."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from synthetic import TINY_PLANNER, demo_frames

from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.collect import PerturbConfig, record_expert_episode
from rl_bridge.config import load_config
from rl_bridge.dagger import DaggerConfig, _relabel, dagger, round_seeds
from rl_bridge.data import DemoDataset, write_dataset
from rl_bridge.errors import ConfigError
from rl_bridge.train.pretrain import PretrainConfig, pretrain

# the module-scoped fixtures are built once per process: its tests share one xdist worker
pytestmark = pytest.mark.xdist_group("dagger")

DEMO_META = {"families": ["clear", "parked"], "seeds": [0, 9], "config": {"control_steps": 5}}


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("demos") / "d", demo_frames(), DEMO_META)


@pytest.fixture(scope="module")
def planner(demos, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pre")
    overrides = [*TINY_PLANNER, f"data={demos}", f"out={out}", "optim.epochs=1", "threads=1"]
    overrides.append("ego_motion_swap=0.5")  # not the default: the rounds must inherit it
    return pretrain(load_config(PretrainConfig, None, overrides))


def _cfg(demos: Path, planner: Path, out: Path, *extra: str) -> DaggerConfig:
    overrides = [
        f"data={demos}",
        f"init={planner}",
        f"out={out}",
        "episodes=1",
        "workers=1",
        "threads=1",
        "train.epochs=1",
        "train.batch_size=64",
        *extra,
    ]
    return load_config(DaggerConfig, None, overrides)


def test_expert_driven_rollouts_are_the_demonstrations(planner):
    """With the expert executing every step, a relabelled rollout is the expert's own episode."""
    rollout = _relabel(str(planner), [("clear", 3)], 5, expert_prob=1.0)[0]
    demo = record_expert_episode("clear", 3, 5, PerturbConfig(prob=0.0))
    for key in ("observation", "expert_plan", "temporal"):
        np.testing.assert_array_equal(rollout[key], demo[key])
    assert rollout["success"] == demo["success"]


def test_planner_driven_rollouts_leave_the_expert_states(planner):
    """The point of aggregation: the planner's states differ from the expert's episode, and the
    labels are still the expert's plans for those states."""
    rollout = _relabel(str(planner), [("clear", 3)], 5, expert_prob=0.0)[0]
    demo = record_expert_episode("clear", 3, 5, PerturbConfig(prob=0.0))
    n = min(len(rollout["observation"]), len(demo["observation"]))
    assert not np.allclose(rollout["observation"][:n], demo["observation"][:n])
    np.testing.assert_array_equal(rollout["observation"][0], demo["observation"][0])
    np.testing.assert_array_equal(rollout["expert_plan"][0], demo["expert_plan"][0])


def test_seeds_stay_in_the_demo_range_and_off_the_demonstrations(demos, planner, tmp_path):
    cfg = _cfg(demos, planner, tmp_path, "rounds=3", "episodes=4", "seed_start=100")
    rounds = [round_seeds(cfg, (0, 9), r) for r in range(3)]
    assert rounds[0] == list(range(100, 108)) and rounds[2][-1] == 123
    with pytest.raises(ConfigError, match=r"seed_start.*overlap the demonstrations"):
        round_seeds(cfg, (0, 110), 0)
    far = _cfg(demos, planner, tmp_path, "rounds=3", "episodes=4", "seed_start=99990")
    with pytest.raises(ConfigError, match=r"seed_start.*leave the demo range"):
        round_seeds(far, (0, 9), 0)


def test_only_demonstrated_families(demos, planner, tmp_path):
    cfg = _cfg(demos, planner, tmp_path / "run", "families=[clear,oncoming]")
    with pytest.raises(ConfigError, match=r"'families'.*'oncoming' has role train"):
        dagger(cfg)
    other = tmp_path / "other-demo.yaml"  # a demo family, but not one of these demonstrations
    other.write_text("role: demo\n")
    cfg = _cfg(demos, planner, tmp_path / "run2", f"families=[clear,{other}]")
    with pytest.raises(ConfigError, match=r"'families'.*not demonstrated.*clear, parked"):
        dagger(cfg)


def test_warm_start_keeps_anchors_and_refuses_another_planner(demos, planner, tmp_path):
    overrides = [*TINY_PLANNER, f"data={demos}", f"init={planner}", "optim.epochs=1", "threads=1"]
    warm = pretrain(load_config(PretrainConfig, None, [*overrides, f"out={tmp_path / 'w'}"]))
    before, after = load_checkpoint(planner).model, load_checkpoint(warm).model
    torch.testing.assert_close(after["anchors"], before["anchors"])
    other = [*overrides, "planner.n_anchors=7", f"out={tmp_path / 'x'}"]
    with pytest.raises(ConfigError, match="'planner' differs"):
        pretrain(load_config(PretrainConfig, None, other))


def test_rounds_aggregate_and_resume(demos, planner, tmp_path):
    out = tmp_path / "run"
    dagger(_cfg(demos, planner, out, "rounds=1"))
    first = out / "round_0" / "demos" / "meta.json"
    stamp = first.stat().st_mtime_ns
    with pytest.raises(ConfigError, match="--resume"):
        dagger(_cfg(demos, planner, out, "rounds=2"))
    final = dagger(_cfg(demos, planner, out, "rounds=2"), resume=True)
    assert first.stat().st_mtime_ns == stamp  # round 0 was not rolled out again
    cfg = load_checkpoint(out / "round_1" / "pretrain" / "checkpoints" / "last.pt").config
    assert cfg["init"] == str(out / "round_0" / "pretrain" / "checkpoints" / "best.pt")
    assert cfg["aggregate"] == [str(out / f"round_{r}" / "demos") for r in range(2)]
    assert cfg["ego_motion_swap"] == 0.5  # the planner's own pretraining swap, not the default
    train_frames = sum(DemoDataset.load(p).frames.batch_size[0] for p in [demos, *cfg["aggregate"]])
    assert train_frames > DemoDataset.load(demos).frames.batch_size[0]
    torch.testing.assert_close(
        load_checkpoint(final).model["anchors"], load_checkpoint(planner).model["anchors"]
    )


def test_max_lateral_keeps_only_states_near_the_lane_centre(demos, planner, tmp_path):
    """max_lateral 0.25 keeps the choice to start an overtake and drops the states in (or on the
    way into) the oncoming lane, where the expert's label would be an abort."""
    lateral = {}
    for limit in (2.0, 0.25):
        out = tmp_path / f"run_{limit}"
        dagger(_cfg(demos, planner, out, "rounds=1", "episodes=3", f"max_lateral={limit}"))
        kept = DemoDataset.load(out / "round_0" / "demos")
        lateral[limit] = kept.frames["observation"][:, 0, 4].abs()
        assert kept.meta["filter"]["kept"] == len(lateral[limit])
    assert float(lateral[2.0].max()) > 0.25  # the planner did leave its lane centre
    assert len(lateral[0.25]) and float(lateral[0.25].max()) <= 0.25
    assert len(lateral[0.25]) < len(lateral[2.0])


def test_frames_where_oncoming_traffic_changed_the_decision_are_dropped(planner, tmp_path):
    """A demo family whose oncoming traffic meets the manoeuvre: the expert holds back at some
    of the planner's states, and exactly those frames never reach the aggregated data."""
    from rl_bridge.dagger import relabel_rollouts

    family = tmp_path / "busy.yaml"
    family.write_text(
        "role: demo\noncoming_count: [2, 3]\noncoming_first_meet: [3.0, 6.0]\n"
        "oncoming_gap: [40.0, 60.0]\n"
    )
    cfg = load_config(
        DaggerConfig,
        None,
        [f"families=[{family}]", "episodes=4", "workers=1", "filter.enabled=false"],
    )
    rates = relabel_rollouts(cfg, str(planner), list(range(60_000, 60_004)), tmp_path / "d", 5)
    kept = DemoDataset.load(tmp_path / "d")
    share = kept.meta["oncoming_decisions"][str(family)]
    assert 0 < share < 1 and set(rates) == {str(family)}
    # with the filter off, every frame but the held-back ones is kept
    eligible = kept.meta["filter"]["frames"]
    assert len(kept.frames["observation"]) == eligible
    total = eligible / (1 - share)
    assert total - eligible == pytest.approx(share * total) and total - eligible >= 1


def test_the_baseline_keeps_the_experts_reactions_on_train_families(planner, tmp_path):
    """reactions: true allows a train family and keeps exactly the frames at which oncoming
    traffic changed the expert's decision, which the default drops (shown on a demo copy of
    `abort`, the same episodes); without it `abort` itself is refused."""
    from rl_bridge.dagger import check_families, relabel_rollouts

    with pytest.raises(ConfigError, match=r"'families'.*abort"):
        check_families(load_config(DaggerConfig, None, ["families=[abort]"]), ["clear"])
    text = (Path(__file__).resolve().parents[1] / "configs/scenarios/abort.yaml").read_text()
    copy = tmp_path / "abort-demo.yaml"
    copy.write_text(
        text.replace("role: train", "role: demo").replace("name: abort", "name: abort-demo")
    )
    base = [f"families=[{copy}]", "episodes=2", "workers=1", "filter.enabled=false"]
    kept = {}
    for reactions in (False, True):
        cfg = load_config(DaggerConfig, None, [*base, f"reactions={str(reactions).lower()}"])
        relabel_rollouts(cfg, str(planner), [60_000, 60_001], tmp_path / str(reactions), 5)
        kept[reactions] = DemoDataset.load(tmp_path / str(reactions))
    check_families(load_config(DaggerConfig, None, ["families=[abort]", "reactions=true"]), [])
    share = kept[True].meta["oncoming_decisions"][str(copy)]
    frames = {r: len(d.frames["observation"]) for r, d in kept.items()}
    assert kept[True].meta["reactions_kept"] and share > 0
    assert frames[True] - frames[False] == round(share * frames[True])
