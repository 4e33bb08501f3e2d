"""Bridge maths: schedule coefficients, DBIM steps against an oracle, exact log-probs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.integrate import quad

from rl_bridge.bridge import (
    VPBridgeSchedule,
    bridge_chain,
    bridge_sample,
    bridge_step,
    transition_log_prob,
)

SCHEDULE = VPBridgeSchedule()
F64 = torch.float64


@pytest.mark.parametrize(
    ("t", "expected"),
    [(0.5, (0.260422, 0.710458, 0.462534)), (0.9, (0.804879, 0.173253, 0.401552))],
)
def test_coefficients_match_design_reference(t: float, expected: tuple[float, ...]) -> None:
    for value in (t, torch.tensor(t, dtype=F64)):
        a, b, c = SCHEDULE.coefficients(value)
        assert [float(a), float(b), float(c)] == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_coefficients_at_the_boundaries(dtype: torch.dtype) -> None:
    a, b, c = SCHEDULE.coefficients(torch.tensor([0.0, SCHEDULE.T], dtype=dtype))
    assert a.dtype == dtype
    assert a.tolist() == [0.0, 1.0]
    assert b.tolist() == [1.0, 0.0]
    assert c.tolist() == [0.0, 0.0]
    assert SCHEDULE.coefficients(0.0) == (0.0, 1.0, 0.0)
    assert SCHEDULE.coefficients(SCHEDULE.T) == (1.0, 0.0, 0.0)


def test_coefficients_are_symmetric_in_integrated_beta() -> None:
    """a(u) = b(U - u) and c(u) = c(U - u), with u = beta_d t^2 / 2 + beta_min t."""
    bd, bm = SCHEDULE.beta_d, SCHEDULE.beta_min

    def t_of(u: torch.Tensor) -> torch.Tensor:
        return (-bm + torch.sqrt(bm * bm + 2.0 * bd * u)) / bd

    U = bd * SCHEDULE.T**2 / 2 + bm * SCHEDULE.T
    u = torch.linspace(0.0, U, 41, dtype=F64)
    a, _, c = SCHEDULE.coefficients(t_of(u))
    _, b_mirror, c_mirror = SCHEDULE.coefficients(t_of(U - u))
    torch.testing.assert_close(a, b_mirror, atol=1e-12, rtol=0)
    torch.testing.assert_close(c, c_mirror, atol=1e-12, rtol=0)


def test_f_and_g2_generate_alpha_and_sigma() -> None:
    """alpha' = f alpha and (sigma^2)' = 2 f sigma^2 + g^2: the SDE behind the schedule."""
    t = torch.linspace(0.05, 0.95, 10, dtype=F64)
    h = 1e-6
    d_alpha = (SCHEDULE.alpha(t + h) - SCHEDULE.alpha(t - h)) / (2 * h)
    d_var = (SCHEDULE.sigma(t + h) ** 2 - SCHEDULE.sigma(t - h) ** 2) / (2 * h)
    torch.testing.assert_close(d_alpha, SCHEDULE.f(t) * SCHEDULE.alpha(t), atol=1e-8, rtol=0)
    expected = 2 * SCHEDULE.f(t) * SCHEDULE.sigma(t) ** 2 + SCHEDULE.g2(t)
    torch.testing.assert_close(d_var, expected, atol=1e-8, rtol=0)


def test_time_grid_runs_from_horizon_to_zero() -> None:
    grid = SCHEDULE.time_grid()
    assert grid.shape == (21,) and grid.dtype == F64
    assert grid[0] == SCHEDULE.T and grid[-1] == 0.0
    assert bool((grid.diff() < 0).all())


def test_step_matches_design_reference() -> None:
    x_t, x0_hat, x_T = (torch.tensor([v], dtype=F64) for v in (0.3, 0.0, 1.0))
    _, mean, std = bridge_step(SCHEDULE, x_t, 0.5, 0.4, x0_hat, x_T, eta=0.0)
    assert float(mean) == pytest.approx(0.207614, abs=1e-6) and float(std) == 0.0
    _, mean, std = bridge_step(SCHEDULE, x_t, 0.5, 0.4, x0_hat, x_T, eta=1.0)
    assert float(mean) == pytest.approx(0.199584, abs=1e-6)
    assert float(std) == pytest.approx(0.257984, abs=1e-6)


def test_tensor_times_match_float_times() -> None:
    gen = torch.Generator().manual_seed(0)
    x_t, x0_hat, x_T = torch.randn(3, 4, 21, generator=gen, dtype=F64)
    t = torch.tensor([[1.0], [0.5], [0.05]], dtype=F64)
    s = torch.tensor([[0.95], [0.45], [0.0]], dtype=F64)
    _, mean, std = bridge_step(SCHEDULE, x_t[:3], t, s, x0_hat[:3], x_T[:3], eta=1.0)
    for i in range(3):
        _, mean_i, std_i = bridge_step(
            SCHEDULE, x_t[i], float(t[i]), float(s[i]), x0_hat[i], x_T[i], eta=1.0
        )
        torch.testing.assert_close(mean[i], mean_i)
        torch.testing.assert_close(std[i].squeeze(), std_i)


def test_min_std_floors_the_noise_not_the_mean() -> None:
    x_t, x0_hat, x_T = torch.randn(3, 8, 21, generator=torch.Generator().manual_seed(1))
    for t, s in [(0.5, 0.45), (0.05, 0.0)]:
        _, mean, std = bridge_step(SCHEDULE, x_t, t, s, x0_hat, x_T, eta=1.0)
        _, mean_f, std_f = bridge_step(SCHEDULE, x_t, t, s, x0_hat, x_T, eta=1.0, min_std=0.3)
        torch.testing.assert_close(mean, mean_f)
        assert float(std_f) == pytest.approx(max(float(std), 0.3))
    # The last step without a floor is deterministic and lands on x0_hat.
    sample, mean, std = bridge_step(SCHEDULE, x_t, 0.05, 0.0, x0_hat, x_T, eta=1.0)
    assert torch.equal(sample, x0_hat) and float(std) == 0.0


def test_bridge_sample_is_the_marginal() -> None:
    gen = torch.Generator().manual_seed(2)
    x0, x_T, noise = torch.randn(3, 5, 21, generator=gen)
    t = torch.rand(5, 1, generator=gen)
    a, b, c = SCHEDULE.coefficients(t)
    torch.testing.assert_close(
        bridge_sample(SCHEDULE, x0, x_T, t, noise), a * x_T + b * x0 + c * noise
    )
    torch.testing.assert_close(bridge_sample(SCHEDULE, x0, x_T, 0.0, noise), x0)
    torch.testing.assert_close(bridge_sample(SCHEDULE, x0, x_T, SCHEDULE.T, noise), x_T)


def _oracle(x0: torch.Tensor):
    return lambda x, t: x0.expand_as(x)


def test_deterministic_chain_ends_exactly_at_x0_from_any_anchor() -> None:
    gen = torch.Generator().manual_seed(3)
    x0 = torch.randn(16, 21, generator=gen)
    times = SCHEDULE.time_grid(20).tolist()
    for scale in (0.1, 1.0, 10.0):
        x_T = scale * torch.randn(16, 21, generator=gen)
        chain = bridge_chain(SCHEDULE, _oracle(x0), x_T, times, eta=0.0)
        assert chain.samples.shape == (16, 21, 21)
        assert torch.equal(chain.samples[:, 0], x_T)
        assert torch.equal(chain.samples[:, -1], x0)
        assert bool((chain.stds == 0).all())


def test_stochastic_chain_keeps_the_bridge_marginals() -> None:
    """With the true x_0, every eta = 1 step is the exact posterior, so x_t ~ q(x_t | x_0, x_T)."""
    n = 20000
    x0 = torch.tensor([0.5, -1.0, 2.0], dtype=F64)
    x_T = torch.tensor([-0.3, 0.4, 1.0], dtype=F64).expand(n, 3)
    grid = SCHEDULE.time_grid(20)
    gen = torch.Generator().manual_seed(4)
    chain = bridge_chain(SCHEDULE, _oracle(x0), x_T, grid.tolist(), eta=1.0, generator=gen)
    a, b, c = SCHEDULE.coefficients(grid)
    expected_mean = a[:, None] * x_T[0] + b[:, None] * x0  # (21, 3)
    mean = chain.samples.mean(0)
    std = chain.samples.std(0)
    tol_mean = 5.0 * c[:, None] / math.sqrt(n) + 1e-12
    assert bool(((mean - expected_mean).abs() <= tol_mean).all())
    tol_std = 5.0 * c[:, None] / math.sqrt(2 * n) + 1e-12
    assert bool(((std - c[:, None]).abs() <= tol_std).all())


def _vp_moments(t: float) -> tuple[float, float]:
    """alpha_t and sigma_t^2 integrated from the VP SDE dx = -beta/2 x dt + sqrt(beta) dw."""
    beta = lambda u: SCHEDULE.beta_min + SCHEDULE.beta_d * u  # noqa: E731
    log_alpha = lambda u: -0.5 * quad(beta, 0.0, u)[0]  # noqa: E731
    alpha = math.exp(log_alpha(t))
    var = alpha**2 * quad(lambda u: beta(u) * math.exp(-2 * log_alpha(u)), 0.0, t)[0]
    return alpha, var


def _conditional(x0: float, times: list[float], given: list[float]) -> tuple[float, float]:
    """Mean and variance of x at times[0] given x at times[1:] = given and x_0, by Gaussian
    conditioning of the Markov VP process's joint law: Cov(x_u, x_v) = alpha_v / alpha_u var_u."""
    moments = [_vp_moments(t) for t in times]
    m = np.array([alpha * x0 for alpha, _ in moments])
    cov = np.empty((len(times), len(times)))
    for i, (alpha_i, var_i) in enumerate(moments):
        for j, (alpha_j, var_j) in enumerate(moments):
            cov[i, j] = (
                alpha_j / alpha_i * var_i if times[i] <= times[j] else alpha_i / alpha_j * var_j
            )
    gain = np.linalg.solve(cov[1:, 1:], cov[1:, 0])
    mean = m[0] + gain @ (np.array(given) - m[1:])
    return float(mean), float(cov[0, 0] - gain @ cov[1:, 0])


@pytest.mark.parametrize(("t", "s"), [(0.5, 0.4), (0.9, 0.2), (0.3, 0.25), (0.05, 0.01)])
def test_stochastic_step_is_gaussian_conditioning_of_the_vp_process(t: float, s: float) -> None:
    x0, x_t, x_T = 0.7, -0.2, 1.3
    mean_ref, var_ref = _conditional(x0, [s, t, SCHEDULE.T], [x_t, x_T])
    args = (torch.tensor([v], dtype=F64) for v in (x_t, x0, x_T))
    x_t_, x0_, x_T_ = args
    _, mean, std = bridge_step(SCHEDULE, x_t_, t, s, x0_, x_T_, eta=1.0)
    assert float(mean) == pytest.approx(mean_ref, abs=1e-7)
    assert float(std) ** 2 == pytest.approx(var_ref, abs=1e-7)


def test_first_step_from_horizon_is_conditioning_on_the_anchor_alone() -> None:
    x0, x_T, s = 0.7, 1.3, 0.95
    mean_ref, var_ref = _conditional(x0, [s, SCHEDULE.T], [x_T])
    x0_, x_T_ = torch.tensor([x0], dtype=F64), torch.tensor([x_T], dtype=F64)
    _, mean, std = bridge_step(SCHEDULE, x_T_, SCHEDULE.T, s, x0_, x_T_, eta=1.0)
    assert float(mean) == pytest.approx(mean_ref, abs=1e-7)
    assert float(std) ** 2 == pytest.approx(var_ref, abs=1e-7)


def test_transition_log_prob_matches_torch_normal() -> None:
    gen = torch.Generator().manual_seed(5)
    x, mean = torch.randn(2, 6, 21, generator=gen, dtype=F64)
    std = 0.05 + torch.rand(6, 21, generator=gen, dtype=F64)
    reference = torch.distributions.Normal(mean, std).log_prob(x)
    torch.testing.assert_close(transition_log_prob(x, mean, std), reference.mean(-1))
    torch.testing.assert_close(transition_log_prob(x, mean, std, "sum"), reference.sum(-1))
    torch.testing.assert_close(transition_log_prob(x, mean, std, "none"), reference)
    scalar = transition_log_prob(x, mean, 0.3)
    torch.testing.assert_close(scalar, torch.distributions.Normal(mean, 0.3).log_prob(x).mean(-1))


@pytest.mark.parametrize("std", [0.1, 1e-3, 1e-6, 0.0])
def test_transition_log_prob_is_finite_at_the_floor(std: float) -> None:
    mean = torch.zeros(4, 21)
    x = mean + torch.linspace(0.0, 3.0, 4)[:, None]
    log_p = transition_log_prob(x, mean, torch.tensor(std))
    assert bool(torch.isfinite(log_p).all())
    assert log_p[0] >= log_p[-1]
