"""The planner's reachable target speeds: the scenes, the deterministic plans, and the default
pretrained checkpoint's range (issue 18: from a standstill to above 20 m/s)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch
from synthetic import TINY_PLANNER, demo_frames

from rl_bridge.config import load_config
from rl_bridge.data import write_dataset
from rl_bridge.evaluate import CheckpointPlanner, load_actor
from rl_bridge.speeds import Scenes, expert_scenes, reachable_speeds
from rl_bridge.train.pretrain import PretrainConfig, pretrain

DEFAULT_CHECKPOINT = Path(
    os.environ.get("RL_BRIDGE_DEFAULT_CHECKPOINT", "runs/pretrain/checkpoints/best.pt")
)


def test_stop_and_go_scenes_slow_the_expert_behind_the_braking_column():
    scenes = expert_scenes(("stop-and-go",), episodes=3)
    assert scenes.observation.shape == (len(scenes.expert_speed), 11, 9)
    assert scenes.expert_speed.min() < 5 and scenes.expert_speed.max() > 20
    again = expert_scenes(("stop-and-go",), episodes=3)
    np.testing.assert_array_equal(scenes.observation, again.observation)


def test_reachable_speeds_are_the_deterministic_plans(tmp_path):
    demos = write_dataset(tmp_path / "demos", demo_frames(), {})
    cfg = load_config(
        PretrainConfig,
        None,
        [*TINY_PLANNER, f"data={demos}", f"out={tmp_path / 'run'}", "optim.epochs=1", "threads=1"],
    )
    checkpoint = pretrain(cfg)
    obs = np.random.default_rng(0).normal(size=(37, 11, 9)).astype(np.float32)
    scenes = Scenes(obs, np.linspace(0, 25, 37), "random")
    found = reachable_speeds(CheckpointPlanner(checkpoint), scenes)
    with torch.no_grad():
        plans = load_actor(checkpoint).act(torch.as_tensor(obs), stochastic=False)["action"]
    np.testing.assert_allclose(found.planner, plans[:, -1].numpy(), atol=1e-5)
    np.testing.assert_array_equal(found.expert, scenes.expert_speed)
    assert "37 scenes (random)" in found.describe()


@pytest.mark.skipif(
    not DEFAULT_CHECKPOINT.is_file(),
    reason=f"no default pretrained checkpoint at {DEFAULT_CHECKPOINT} (scripts/pretrain_il.py "
    "--config configs/pretrain.yaml, or set "
    "RL_BRIDGE_DEFAULT_CHECKPOINT)",
)
def test_default_checkpoint_plans_from_a_standstill_to_above_20_m_s():
    found = reachable_speeds(CheckpointPlanner(DEFAULT_CHECKPOINT), expert_scenes())
    assert found.expert.min() < 1.0, "the scenes hold no standstill: " + found.describe()
    assert found.planner.min() < 1.0, found.describe()
    assert found.planner.max() > 20.0, found.describe()
