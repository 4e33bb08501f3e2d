"""The VP noise schedule, and the marginal coefficients of the bridge and of plain diffusion.

Shapes: every method takes a time ``t`` that is a python float or a tensor of any shape (float32
or float64) and returns the same kind: a float for a float, a tensor of ``t``'s shape and dtype for
a tensor. Floats keep the planner's fixed 20-step grid free of per-step tensor work.

Notation (paper Sec. 3.2 and App. C, DESIGN.md "The bridge"):
    alpha_t = exp(-beta_min t / 2 - beta_d t^2 / 4)    signal scale, exp(int_0^t f)
    rho_t   = sqrt(exp(beta_min t + beta_d t^2 / 2) - 1)  noise-to-signal ratio
    sigma_t = alpha_t rho_t                            marginal std of the VP process
    q(x_t | x_0, x_T) = N(a_t x_T + b_t x_0, c_t^2 I), with gamma_t = rho_t / rho_T and
    a_t = alpha_t gamma_t^2 / alpha_T, b_t = alpha_t (1 - gamma_t^2),
    c_t = sigma_t sqrt(1 - gamma_t^2).
Plain diffusion (the full and truncated ablations) has the same form with a_t = 0:
    q(x_t | x_0) = N(alpha_t x_0, sigma_t^2 I), i.e. (a_t, b_t, c_t) = (0, alpha_t, sigma_t),
so one DBIM step (rl_bridge.bridge.sampling) serves both: with a_t = 0 it is DDIM, and at
eta = 1 the exact DDPM posterior q(x_s | x_t, x_0) (its std alpha_s rho_s sqrt(1 - rho_s^2 /
rho_t^2) is the bridge's omega, as VP gives sigma_t^2 = 1 - alpha_t^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import TypeVar

import torch
from torch import Tensor

Time = TypeVar("Time", float, Tensor)


def _ops(t: float | Tensor) -> ModuleType:
    """`math` for floats, `torch` for tensors: both spell exp, expm1 and sqrt alike."""
    return torch if isinstance(t, Tensor) else math


def _clamp0(v: Time) -> Time:
    """max(v, 0): removes the rounding error that could make a square root's argument negative."""
    return v.clamp_min(0.0) if isinstance(v, Tensor) else max(v, 0.0)


@dataclass(frozen=True)
class VPSchedule:
    """Variance-preserving schedule (Karras et al. 2022, as in the paper) on t in [0, T].

    beta(t) = beta_min + beta_d t is the VP noise rate; the defaults follow the paper. T is where
    a reverse chain starts (``time_grid``).
    """

    beta_d: float = 2.0
    beta_min: float = 0.1
    T: float = 1.0

    def __post_init__(self) -> None:
        if self.T <= 0 or self.beta_d < 0 or self.beta_min < 0 or self.beta_d + self.beta_min <= 0:
            raise ValueError(f"invalid VP schedule {self}: need T > 0, betas >= 0, not both 0")

    def integrated_beta(self, t: Time) -> Time:
        """u_t = int_0^t beta = beta_min t + beta_d t^2 / 2; a and b mirror each other in u."""
        return t * (self.beta_min + 0.5 * self.beta_d * t)

    def alpha(self, t: Time) -> Time:
        return _ops(t).exp(-0.5 * self.integrated_beta(t))

    def rho2(self, t: Time) -> Time:
        """rho_t^2 via expm1, accurate near t = 0 where it vanishes."""
        return _ops(t).expm1(self.integrated_beta(t))

    def rho(self, t: Time) -> Time:
        return _ops(t).sqrt(self.rho2(t))

    def sigma(self, t: Time) -> Time:
        """Marginal std of the VP process, alpha_t rho_t (the paper's sigma_t)."""
        return self.alpha(t) * self.rho(t)

    def f(self, t: Time) -> Time:
        """Drift coefficient f(t) = d log alpha_t / dt of dx = f x dt + g dw."""
        return -0.5 * (self.beta_min + self.beta_d * t)

    def g2(self, t: Time) -> Time:
        """Squared diffusion coefficient g(t)^2 = beta(t) (VP: g^2 = -2 f)."""
        return self.beta_min + self.beta_d * t

    def time_grid(self, n_steps: int = 20) -> Tensor:
        """(n_steps + 1,) float64 uniform times from T down to 0 (Alg. 3's t_N > ... > t_0)."""
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}")
        return torch.linspace(self.T, 0.0, n_steps + 1, dtype=torch.float64)


@dataclass(frozen=True)
class VPBridgeSchedule(VPSchedule):
    """The diffusion bridge from x_0 (t = 0) to the anchor x_T (t = T) on the VP schedule."""

    def coefficients(self, t: Time) -> tuple[Time, Time, Time]:
        """(a_t, b_t, c_t) of the bridge marginal x_t = a_t x_T + b_t x_0 + c_t eps.

        Exact at both ends in any dtype (a_0 = c_0 = 0, b_0 = 1, a_T = 1, b_T = c_T = 0), so the
        last denoising step returns x0_hat bit for bit: tensors are evaluated in float64 with the
        T-terms computed by the same kernels as the t-terms, and rho_T^2 - rho_t^2 is written
        exp(u_t) expm1((T - t)(beta_min + beta_d (T + t) / 2)), which vanishes exactly at t = T.
        """
        if isinstance(t, Tensor) and t.dtype != torch.float64:
            return tuple(v.to(t.dtype) for v in self.coefficients(t.double()))  # type: ignore[return-value]
        ops = _ops(t)
        T = torch.full_like(t, self.T) if isinstance(t, Tensor) else self.T
        rho2_t, rho2_T = self.rho2(t), self.rho2(T)
        gap = ops.expm1((T - t) * (self.beta_min + 0.5 * self.beta_d * (T + t)))
        alpha_t = self.alpha(t)
        a = alpha_t / self.alpha(T) * rho2_t / rho2_T
        b = _clamp0(gap) / (alpha_t * rho2_T)
        c = ops.sqrt(_clamp0(rho2_t * gap)) / ops.sqrt(rho2_T)
        return a, b, c


@dataclass(frozen=True)
class VPDiffusionSchedule(VPSchedule):
    """Plain VP diffusion of x_0; its chain starts at t = T, from N(0, I) when alpha_T is near 0
    (full diffusion) or from a noised anchor at a small T (truncated diffusion)."""

    def coefficients(self, t: Time) -> tuple[Time, Time, Time]:
        """(a_t, b_t, c_t) = (0, alpha_t, sigma_t): x_t = alpha_t x_0 + sigma_t eps."""
        if isinstance(t, Tensor) and t.dtype != torch.float64:
            return tuple(v.to(t.dtype) for v in self.coefficients(t.double()))  # type: ignore[return-value]
        sigma = _ops(t).sqrt(-_ops(t).expm1(-self.integrated_beta(t)))  # sqrt(1 - alpha_t^2)
        zero = torch.zeros_like(t) if isinstance(t, Tensor) else 0.0
        return zero, self.alpha(t), sigma


MarginalSchedule = VPBridgeSchedule | VPDiffusionSchedule  # what the samplers step on
