"""Synthetic demonstrations whose plan depends on the observation, shared by training tests."""

from __future__ import annotations

import torch
from tensordict import TensorDict


def demo_frames(n: int = 320) -> TensorDict:
    """n frames in episodes of 16: lateral offset follows feature 1 of row 1, speed row 0's 2."""
    gen = torch.Generator().manual_seed(0)
    obs = torch.randn(n, 11, 8, generator=gen)
    obs[..., 0] = 1.0
    xs = torch.arange(1, 11).float() * 5.0
    lateral = obs[:, 1, 1:2].sign() * 3.5 * (xs / 50.0)
    path = torch.stack([xs.expand(n, -1), lateral], dim=-1).reshape(n, 20)
    speed = 20.0 + 5.0 * obs[:, 0, 2:3]
    return TensorDict(
        {
            "observation": obs,
            "expert_plan": torch.cat([path, speed], dim=-1),
            "temporal": torch.zeros(n, 10, 2),
            "episode": torch.arange(n) // 16,
            "step": torch.arange(n) % 16,
            "seed": torch.arange(n) // 16,
            "family": torch.zeros(n, dtype=torch.long),
        },
        batch_size=[n],
    )
