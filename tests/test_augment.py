"""The ego-motion swap against copycat inertia changes only what it says it changes."""

from __future__ import annotations

import torch

from envs.observation import EGO_ACCEL, EGO_SPEED
from rl_bridge.train.augment import swap_ego_motion


def _obs(n: int = 4000) -> torch.Tensor:
    obs = torch.randn(n, 11, 9, generator=torch.Generator().manual_seed(1))
    obs[:, 0, EGO_SPEED] = torch.arange(n, dtype=torch.float32)  # distinct speeds: swaps show
    return obs


def test_swaps_only_ego_speed_and_acceleration_of_the_share_asked():
    obs = _obs()
    before = obs.clone()
    out = swap_ego_motion(obs, 0.3, torch.Generator().manual_seed(0))
    assert torch.equal(obs, before)  # the batch itself is left alone
    moved = out[:, 0, EGO_SPEED] != obs[:, 0, EGO_SPEED]
    assert 0.27 < moved.float().mean() < 0.33
    other = torch.ones(obs.shape[-1], dtype=torch.bool)
    other[[EGO_SPEED, EGO_ACCEL]] = False
    assert torch.equal(out[:, 0, other], obs[:, 0, other])
    assert torch.equal(out[:, 1:], obs[:, 1:])
    # each swapped frame carries the speed and acceleration of one and the same donor frame
    donor = out[moved, 0, EGO_SPEED].long()
    assert torch.equal(out[moved, 0, EGO_ACCEL], obs[donor, 0, EGO_ACCEL])


def test_zero_share_is_the_identity_and_draws_nothing():
    obs = _obs(10)
    gen = torch.Generator().manual_seed(0)
    state = gen.get_state()
    assert swap_ego_motion(obs, 0.0, gen) is obs
    assert torch.equal(gen.get_state(), state)
