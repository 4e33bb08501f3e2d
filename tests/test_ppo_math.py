"""The per-decision clipped objective against values computed by hand."""

from __future__ import annotations

import math

import pytest
import torch

from rl_bridge.ppo_math import clip_schedule, clipped_objective, explained_variance


def test_ratio_one_gives_minus_mean_advantage_and_no_clipping():
    lp = torch.randn(4, 3)
    adv = torch.tensor([1.0, -2.0, 0.5, 3.0])
    loss, clipfrac, kl = clipped_objective(lp, lp.clone(), adv, torch.full((3,), 0.1))
    assert loss.item() == pytest.approx(-adv.mean().item())
    assert torch.equal(clipfrac, torch.zeros(3))
    torch.testing.assert_close(kl, torch.zeros(3))


def test_hand_computed_clipping():
    # two planning steps, two decisions; clip 0.1 for both.
    old = torch.zeros(2, 2)
    new = torch.log(torch.tensor([[1.5, 0.95], [0.5, 1.05]]))
    adv = torch.tensor([2.0, -1.0])
    loss, clipfrac, kl = clipped_objective(new, old, adv, torch.tensor([0.1, 0.1]))
    # step 0 (A=2): r=1.5 -> min(3.0, 2.2)=2.2 ; r=0.95 -> min(1.9, 1.9)=1.9
    # step 1 (A=-1): r=0.5 -> min(-0.5, -0.9)=-0.9 ; r=1.05 -> min(-1.05, -1.05)=-1.05
    expected = -(2.2 + 1.9 - 0.9 - 1.05) / 4
    assert loss.item() == pytest.approx(expected)
    assert clipfrac.tolist() == [1.0, 0.0]
    r = torch.tensor([[1.5, 0.95], [0.5, 1.05]])
    torch.testing.assert_close(kl, ((r - 1) - r.log()).mean(0))


def test_gradient_vanishes_only_where_clipped():
    old = torch.zeros(1, 2)
    new = torch.log(torch.tensor([[1.5, 1.05]])).requires_grad_()
    loss, _, _ = clipped_objective(new, old, torch.tensor([1.0]), torch.tensor([0.1, 0.1]))
    loss.backward()
    assert new.grad[0, 0] == 0.0
    assert new.grad[0, 1].item() == pytest.approx(-1.05 / 2)


def test_clip_schedule_is_geometric_from_first_to_last():
    clips = clip_schedule(3, 0.001, 0.01)
    torch.testing.assert_close(clips, torch.tensor([0.001, math.sqrt(1e-5), 0.01]))
    assert clip_schedule(1, 0.001, 0.01).tolist() == [pytest.approx(0.01)]


def test_explained_variance():
    target = torch.tensor([1.0, 2.0, 3.0, 4.0])
    assert explained_variance(target, target) == pytest.approx(1.0)
    assert explained_variance(torch.full((4,), 2.5), target) == pytest.approx(0.0)
    assert math.isnan(explained_variance(target, torch.ones(4)))
