"""Bridge samplers: the forward marginal for training, DBIM steps for planning, exact log-probs.

Shapes:
    B: batch (scenes, or scenes x anchors), D: plan dimension (21), N: denoising steps (20).
    x_t, x_s, x0_hat, x_T, mean, noise: (B, D) or any shape that broadcasts together.
    t, s: python floats (the planner's fixed grid) or tensors broadcastable to x, e.g. (B, 1).
    std: tensor broadcastable to x (0-dim when t and s are floats).
    chain samples: (B, N + 1, D), from x_T at t = T to the plan at t = 0; means, stds: (B, N, D).

A step from t to s < t (DESIGN.md "The bridge", DBIM of Zheng et al. 2025) is
    omega = eta alpha_s rho_s sqrt(1 - rho_s^2 / rho_t^2),  k = sqrt(c_s^2 - omega^2) / c_t,
    x_s = (b_s - k b_t) x0_hat + (a_s - k a_t) x_T + k x_t + omega z.
eta = 0 is the paper's deterministic first-order solver; eta = 1 is the exact posterior
q(x_s | x_t, x_0 = x0_hat, x_T), which makes every transition a Gaussian with a known log-density.
On a VPDiffusionSchedule (a_t = 0) the same step is DDIM, and at eta = 1 the DDPM posterior
q(x_s | x_t, x_0 = x0_hat); x_T then drops out.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Literal, NamedTuple

import torch
from torch import Tensor

from rl_bridge.bridge.schedule import MarginalSchedule, Time, _clamp0

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def _ratio_or_zero(num: Time, den: Time) -> Time:
    """num / den, and 0 where den == 0 (k at t = T: c_T = 0 and x_t = x_T carries no noise)."""
    if isinstance(den, Tensor):
        return torch.where(den > 0, num / den.clamp_min(torch.finfo(den.dtype).tiny), 0.0)
    return num / den if den > 0 else 0.0


def bridge_sample(
    schedule: MarginalSchedule, x0: Tensor, x_T: Tensor, t: float | Tensor, noise: Tensor
) -> Tensor:
    """x_t = a_t x_T + b_t x_0 + c_t noise ~ q(x_t | x_0, x_T): training input (paper Alg. 1)."""
    a, b, c = schedule.coefficients(t)
    return a * x_T + b * x0 + c * noise


def bridge_step(
    schedule: MarginalSchedule,
    x_t: Tensor,
    t: float | Tensor,
    s: float | Tensor,
    x0_hat: Tensor,
    x_T: Tensor,
    eta: float,
    noise: Tensor | None = None,
    min_std: float = 0.0,
    *,
    generator: torch.Generator | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """One denoising step from t to s < t; returns (sample, mean, std).

    The mean always uses the unfloored omega, so min_std only widens the sampling noise: the
    std is max(omega, min_std). Boundaries, chosen so no division by zero ever happens:
    - from t = T (c_T = 0): k = 0, the step is the bridge marginal
      x_s = a_s x_T + b_s x0_hat + eta c_s z (omega equals eta c_s there);
    - to s = 0: a_0 = c_0 = omega = 0, so the mean is x0_hat and the std is min_std; with the
      default min_std = 0 the step returns x0_hat exactly.
    Without `noise`, noise is drawn from `generator` unless the std is a scalar 0 (deterministic).
    """
    if isinstance(t, float | int) and isinstance(s, float | int) and not 0 <= s < t:
        raise ValueError(f"a bridge step needs 0 <= s < t, got t={t}, s={s}")
    a_t, b_t, c_t = schedule.coefficients(t)
    a_s, b_s, c_s = schedule.coefficients(s)
    rho2_s = schedule.rho2(s)
    omega = eta * schedule.alpha(s) * (rho2_s * _clamp0(1.0 - rho2_s / schedule.rho2(t))) ** 0.5
    k = _ratio_or_zero(_clamp0(c_s * c_s - omega * omega) ** 0.5, c_t)
    mean = (b_s - k * b_t) * x0_hat + (a_s - k * a_t) * x_T + k * x_t
    std = torch.as_tensor(omega, dtype=mean.dtype, device=mean.device).clamp_min(min_std)
    if noise is None:
        if std.ndim == 0 and float(std) == 0.0:
            return mean, mean, std
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
    return mean + std * noise, mean, std


class BridgeChain(NamedTuple):
    """One reverse chain per row: what the actor stores to recompute per-transition log-probs."""

    samples: Tensor  # (B, N + 1, D): x_{t_N} = x_T, ..., x_{t_0} = the plan
    means: Tensor  # (B, N, D): mean of each transition t_i -> t_{i-1}
    stds: Tensor  # (B, N, D): std of each transition


def bridge_chain(
    schedule: MarginalSchedule,
    x0_fn: Callable[[Tensor, float], Tensor],
    x_T: Tensor,
    times: Sequence[float],
    eta: float = 0.0,
    min_std: float = 0.0,
    *,
    generator: torch.Generator | None = None,
) -> BridgeChain:
    """Runs the reverse chain over `times` (decreasing, from T to 0) from x_T (paper Alg. 3);
    on a VPDiffusionSchedule x_T is the chain's start, the noise or noised anchor at t = T.

    x0_fn(x_t (B, D), t) -> x0_hat (B, D) is the denoiser with its scene and anchor bound, so this
    loop stays free of networks and the same code serves the planner and the oracle tests.
    """
    if times[0] != schedule.T or times[-1] != 0.0:
        raise ValueError(f"times must run from T={schedule.T} to 0, got {times[0]}..{times[-1]}")
    x = x_T
    samples, means, stds = [x_T], [], []
    for t, s in itertools.pairwise(times):
        x, mean, std = bridge_step(
            schedule, x, t, s, x0_fn(x, t), x_T, eta, min_std=min_std, generator=generator
        )
        samples.append(x)
        means.append(mean)
        stds.append(std.expand_as(mean))
    return BridgeChain(torch.stack(samples, 1), torch.stack(means, 1), torch.stack(stds, 1))


def transition_log_prob(
    x_s: Tensor,
    mean: Tensor,
    std: Tensor | float,
    reduction: Literal["mean", "sum", "none"] = "mean",
    eps: float = 1e-8,
) -> Tensor:
    """log N(x_s; mean, std^2 I) over the last (plan) dimension: (...,  D) -> (...).

    "mean" averages over the D plan coordinates (DPPO's choice: the ratio's scale does not grow
    with D), "sum" is the joint log-density, "none" keeps (..., D). The std is floored at `eps`
    so a deterministic step (std 0) gives a large finite value rather than inf or nan.
    """
    std = torch.as_tensor(std, dtype=mean.dtype, device=mean.device).clamp_min(eps)
    z = (x_s - mean) / std
    log_p = -0.5 * z * z - std.log() - _LOG_SQRT_2PI
    if reduction == "none":
        return log_p
    if reduction == "sum":
        return log_p.sum(-1)
    if reduction == "mean":
        return log_p.mean(-1)
    raise ValueError(f"reduction must be 'mean', 'sum' or 'none', got {reduction!r}")
