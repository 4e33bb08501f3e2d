"""Training-time augmentation of demonstration observations against behaviour cloning's inertia.

A cloned planner that stands still tends to keep standing: in the demonstrations a low ego speed
mostly comes with a low target speed, so the ego's own speed predicts the label better than the
scene does (the "copycat" or "inertia" problem of Codevilla et al., 2019; Wen et al., 2020). Giving
some training frames the ego speed and acceleration of another frame breaks that shortcut for them,
so the planner has to read when to move off from the other vehicles, whose relative velocities are
left as they were.
"""

from __future__ import annotations

import torch

from envs.observation import EGO_ACCEL, EGO_SPEED


def swap_ego_motion(obs: torch.Tensor, prob: float, generator: torch.Generator) -> torch.Tensor:
    """obs (B, V, F) with a share ``prob`` of its frames given the ego speed and acceleration of
    a frame drawn at random from the batch; the input is not modified. ``prob`` 0 draws nothing,
    so runs without the augmentation keep their random stream."""
    if prob == 0.0:
        return obs
    n = obs.shape[0]
    pick = torch.rand(n, generator=generator) < prob
    donor = torch.randint(n, (int(pick.sum()),), generator=generator)
    out = obs.clone()
    for feature in (EGO_SPEED, EGO_ACCEL):
        out[pick, 0, feature] = obs[donor, 0, feature]
    return out
