"""A tiny pretraining run: loss goes down, checkpoints load and plan, resume is exact."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from synthetic import TINY_PLANNER, demo_frames

from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.config import from_dict, load_config
from rl_bridge.data import write_dataset
from rl_bridge.errors import CheckpointError, ConfigError, DatasetError
from rl_bridge.policy import BridgePlanner
from rl_bridge.train.pretrain import PretrainConfig, pretrain

# the module-scoped fixtures are built once per process: its tests share one xdist worker
pytestmark = pytest.mark.xdist_group("pretrain")

TINY = [
    *TINY_PLANNER,
    "optim.batch_size=32",
    "optim.lr=3e-3",
    "optim.t0=2",
    "log_every=1",
    "threads=1",
]


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("demos") / "d", demo_frames(), {})


def _cfg(demos: Path, out: Path, *extra: str) -> PretrainConfig:
    return load_config(PretrainConfig, None, [*TINY, f"data={demos}", f"out={out}", *extra])


def test_loss_goes_down_and_checkpoint_plans(demos, tmp_path):
    early = pretrain(_cfg(demos, tmp_path / "early", "optim.epochs=1"))
    best = pretrain(_cfg(demos, tmp_path / "run", "optim.epochs=6"))
    run = tmp_path / "run"
    assert (run / "config.yaml").is_file()
    assert list((run / "tensorboard").iterdir())
    last = load_checkpoint(run / "checkpoints" / "last.pt", kind="pretrain")
    assert last.counters["epoch"] == 6
    assert load_checkpoint(best).extra["val"]["loss"] < load_checkpoint(early).extra["val"]["loss"]
    cfg = from_dict(PretrainConfig, last.config)
    planner = BridgePlanner.from_state_dict(cfg.planner, load_checkpoint(best).model)
    plans = planner.plan(torch.zeros(3, 11, 9))
    assert plans.shape == (3, 21) and torch.isfinite(plans).all()


@pytest.mark.parametrize("swap", [0.0, 0.5])
def test_resume_continues_exactly(demos, tmp_path, swap):
    extra = f"ego_motion_swap={swap}"
    pretrain(_cfg(demos, tmp_path / "straight", "optim.epochs=3", extra))
    pretrain(_cfg(demos, tmp_path / "cut", "optim.epochs=2", extra))
    saved = load_checkpoint(tmp_path / "cut" / "checkpoints" / "last.pt")
    pretrain(_cfg(demos, tmp_path / "cut", "optim.epochs=3", extra), resume=True)
    a = load_checkpoint(tmp_path / "straight" / "checkpoints" / "last.pt")
    b = load_checkpoint(tmp_path / "cut" / "checkpoints" / "last.pt")
    assert b.counters == a.counters
    assert b.counters["step"] == saved.counters["step"] * 3 // 2
    for key, value in a.model.items():
        assert torch.equal(value, b.model[key]), key
    assert torch.equal(a.optimizer["state"][0]["exp_avg"], b.optimizer["state"][0]["exp_avg"])


def test_refuses_to_overwrite_and_bad_inputs(demos, tmp_path):
    pretrain(_cfg(demos, tmp_path / "run", "optim.epochs=1"))
    with pytest.raises(ConfigError, match="already holds a run"):
        pretrain(_cfg(demos, tmp_path / "run", "optim.epochs=1"))
    with pytest.raises(DatasetError, match="does not exist"):
        pretrain(_cfg(tmp_path / "missing", tmp_path / "other"))
    with pytest.raises(DatasetError, match="does not match"):
        pretrain(_cfg(demos, tmp_path / "other", "planner.net.n_features=8"))


def test_a_resume_with_another_network_names_the_keys_that_differ(demos, tmp_path):
    pretrain(_cfg(demos, tmp_path / "run", "optim.epochs=1"))
    wider = _cfg(demos, tmp_path / "run", "optim.epochs=2", "planner.net.d_model=32")
    with pytest.raises(CheckpointError, match=r"planner\.net\.d_model \(saved 16, given 32\)"):
        pretrain(wider, resume=True)


def test_stop_anchors_are_fitted_to_the_slow_plans(demos, tmp_path):
    """Speeds are 20 +- 5 m/s here: with 2 stop anchors below 12 m/s two anchors sit among the
    few plans that slow (one k-means of 6 puts fewer there)."""

    def speeds(run: str, *extra: str) -> torch.Tensor:
        ckpt = load_checkpoint(pretrain(_cfg(demos, tmp_path / run, "optim.epochs=1", *extra)))
        model = ckpt.model
        return (model["anchors"] * model["norm_std"] + model["norm_mean"])[:, -1]

    plain = speeds("plain")
    stops = speeds("stops", "planner.stop_anchors=2", "planner.stop_speed=12")
    assert int((plain < 12).sum()) < 2 <= int((stops < 12).sum())


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (["planner.stop_anchors=6"], r"'planner.stop_anchors': 6 must be below n_anchors \(6\)"),
        (["planner.stop_anchors=2", "planner.stop_speed=1"], r"below stop_speed 1.0 m/s \(0\)"),
        (["planner.stop_anchors=2", "planner.plan_space=temporal"], "needs plan_space geometric"),
    ],
)
def test_a_bad_stop_anchor_config_names_the_key(demos, tmp_path, bad, match):
    with pytest.raises(ConfigError, match=match):
        pretrain(_cfg(demos, tmp_path / "run", *bad))
