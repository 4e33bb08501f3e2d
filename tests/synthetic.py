"""Synthetic demonstrations whose plan depends on the observation, shared by training tests."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from rl_bridge.config import load_config
from rl_bridge.data import frames_from
from rl_bridge.policy import PlannerConfig

# Overrides of a planner that trains in seconds (pretraining and aggregation tests).
TINY_PLANNER = [
    "planner.n_anchors=6",
    "planner.n_steps=4",
    "planner.net.d_model=16",
    "planner.net.heads=2",
    "planner.net.time_features=8",
    "planner.net.critic_hidden=8",
]


def tiny_planner() -> PlannerConfig:
    """TINY_PLANNER as a config of its own (a random planner that fine-tunes in seconds)."""
    return load_config(PlannerConfig, None, [o.removeprefix("planner.") for o in TINY_PLANNER])


def demo_frames(n: int = 320) -> TensorDict:
    """n frames in episodes of 16: lateral offset follows feature 1 of row 1, speed row 0's 2."""
    gen = torch.Generator().manual_seed(0)
    obs = torch.randn(n, 11, 9, generator=gen)
    obs[..., 0] = 1.0
    xs = torch.arange(1, 11).float() * 5.0
    lateral = obs[:, 1, 1:2].sign() * 3.5 * (xs / 50.0)
    path = torch.stack([xs.expand(n, -1), lateral], dim=-1).reshape(n, 20)
    speed = 20.0 + 5.0 * obs[:, 0, 2:3]
    return frames_from(obs, torch.cat([path, speed], dim=-1), episode_length=16)


def random_obs(b: int) -> torch.Tensor:
    """(b, 11, 9) random observations with every row present."""
    obs = torch.randn(b, 11, 9)
    obs[..., 0] = 1.0
    return obs
