"""Non-finite updates are skipped, counted, and stop the run after too many in a row; the
multi-tensor AdamW step every loop uses is the single-tensor step's numbers."""

from __future__ import annotations

import pytest
import torch

from rl_bridge.benchmark import random_planner
from rl_bridge.optim import adamw
from rl_bridge.policy import PlannerConfig
from rl_bridge.train.common import NonFiniteGuard, NonFiniteLossError, seed_everything


def _grads(value: float) -> list[torch.nn.Parameter]:
    p = torch.nn.Parameter(torch.ones(3))
    (p * value).sum().backward()
    return [p]


def test_finite_update_passes_and_is_clipped():
    guard = NonFiniteGuard(patience=3)
    params = _grads(100.0)
    assert guard.check(torch.tensor(1.0), params, max_norm=1.0)
    assert params[0].grad.norm() == pytest.approx(1.0, rel=1e-5)
    assert guard.last_grad_norm == pytest.approx(100.0 * 3**0.5, rel=1e-5)


def test_nan_loss_or_grad_is_skipped_then_stops():
    guard = NonFiniteGuard(patience=3)
    with pytest.warns(RuntimeWarning, match="update skipped"):
        assert not guard.check(torch.tensor(float("nan")), _grads(1.0), 1.0)
    with pytest.warns(RuntimeWarning):
        assert not guard.check(torch.tensor(1.0), _grads(float("inf")), 1.0)
    assert guard.check(torch.tensor(1.0), _grads(1.0), 1.0)  # a good update resets the streak
    assert guard.skipped == 2
    with pytest.warns(RuntimeWarning), pytest.raises(NonFiniteLossError, match="3 non-finite"):
        for _ in range(3):
            guard.check(torch.tensor(float("inf")), _grads(1.0), 1.0)


def test_seed_everything_repeats_draws():
    seed_everything(7)
    a = torch.rand(2)
    seed_everything(7)
    assert torch.equal(a, torch.rand(2))


def test_groups_are_clipped_each_on_its_own():
    guard = NonFiniteGuard(patience=3)
    big, small = _grads(100.0), _grads(0.1)
    assert guard.check_groups(torch.tensor(1.0), [big, small], max_norm=1.0)
    assert big[0].grad.norm() == pytest.approx(1.0, rel=1e-5)
    assert small[0].grad.norm() == pytest.approx(0.1 * 3**0.5, rel=1e-5), "left unscaled"
    assert guard.last_grad_norms == pytest.approx([100.0 * 3**0.5, 0.1 * 3**0.5], rel=1e-5)


@pytest.mark.parametrize("weight_decay", [0.0, 0.01])
def test_the_multi_tensor_adamw_step_is_the_single_tensor_step(weight_decay):
    """Every loop's optimiser (``adamw``) takes AdamW's foreach path for its speed
    (docs/speed.md): on the CPU it must leave the weights and moments of every recorded run as
    the single-tensor step left them."""
    runs = []
    for helper in (False, True):
        torch.manual_seed(0)  # the weights' draws
        planner = random_planner(PlannerConfig())
        params = list(planner.parameters())
        half = len(params) // 2
        groups = [{"params": params[:half], "lr": 1e-4}, {"params": params[half:], "lr": 3e-4}]
        optimizer = (
            adamw(groups, 1e-3, weight_decay)
            if helper
            else torch.optim.AdamW(groups, weight_decay=weight_decay, foreach=False)
        )
        assert optimizer.defaults["foreach"] is helper  # the helper's path is the multi-tensor one
        gen = torch.Generator().manual_seed(1)
        for step in range(4):
            for p in params:
                p.grad = torch.randn(p.shape, generator=gen)
            for group in optimizer.param_groups:  # as a scheduler moves it
                group["lr"] *= 0.9 ** (step + 1)
            optimizer.step()
        moments = [t for p in params for t in optimizer.state[p].values()]
        runs.append([p.detach().clone() for p in params] + moments)
    assert all(torch.equal(a, b) for a, b in zip(*runs, strict=True))
