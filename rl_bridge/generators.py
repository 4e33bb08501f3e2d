"""The planner's generators (``PlannerConfig.generator``), one class each: the process its chain
reverses, where the chain starts, what the denoiser is conditioned on, and what imitation noises.

    bridge     the diffusion bridge from the chosen anchor x_T at t = T (the paper's method);
    full       plain VP diffusion from x_T ~ N(0, I), no anchor anywhere in the chain;
    truncated  DiffusionDrive: plain VP diffusion started at t = truncate_t from the chosen anchor
               noised to that time, trained to regress x_0 from noised anchors (the asymmetry the
               paper criticises); the denoiser sees the noised anchor only, as in DiffusionDrive.

A new generator is one class here and one line in ``GENERATORS``; the planner, the RL actor and
the losses only call these methods.
"""

from __future__ import annotations

from typing import ClassVar, Protocol

import torch
from torch import Tensor

from rl_bridge.bridge import MarginalSchedule, VPBridgeSchedule, VPDiffusionSchedule
from rl_bridge.errors import ConfigError

FULL_MAX_ALPHA_T = 0.1  # full diffusion: the marginal at T is N(0, I) up to this signal scale


class ScheduleFields(Protocol):
    """The schedule numbers of a ``PlannerConfig``."""

    beta_d: float
    beta_min: float
    T: float
    truncate_t: float


class Generator:
    """The bridge (the default); the diffusion generators override what differs."""

    name: ClassVar[str] = "bridge"
    uses_anchors: ClassVar[bool] = True  # whether a classifier chooses an anchor
    noisy_start: ClassVar[bool] = False  # whether a stochastic chain draws its start

    def schedule(self, cfg: ScheduleFields) -> MarginalSchedule:
        """The process the chain reverses; its T is where the chain starts."""
        return VPBridgeSchedule(beta_d=cfg.beta_d, beta_min=cfg.beta_min, T=cfg.T)

    def check(self, cfg: ScheduleFields) -> None:
        """Refuse schedule numbers this generator cannot start from."""

    def condition(self, anchor: Tensor) -> Tensor:
        """What the denoiser sees besides x_t, (B, D): the bridge's anchor x_T. It is also the
        x_T of every step, where plain diffusion's a_t = 0 drops it."""
        return anchor

    def start(
        self, schedule: MarginalSchedule, anchor: Tensor, cond: Tensor, noise: Tensor | None
    ) -> Tensor:
        """The chain's first state (B, D) for the chosen anchors (B, D); without noise its mean."""
        return cond

    def regressed_from(self, x0: Tensor, anchor: Tensor) -> Tensor:
        """The clean end of the marginal imitation noises: the expert's plan x_0."""
        return x0


class FullDiffusion(Generator):
    name = "full"
    uses_anchors = False
    noisy_start = True

    def schedule(self, cfg: ScheduleFields) -> MarginalSchedule:
        return VPDiffusionSchedule(beta_d=cfg.beta_d, beta_min=cfg.beta_min, T=cfg.T)

    def check(self, cfg: ScheduleFields) -> None:
        """Its chain starts from N(0, I), which the paper's bridge schedule (beta_d 2, alpha_T
        0.58) does not reach."""
        alpha_T = self.schedule(cfg).alpha(cfg.T)
        if alpha_T > FULL_MAX_ALPHA_T:
            raise ConfigError(
                f"config key 'planner.beta_d': generator 'full' starts from N(0, I), which needs "
                f"alpha_T <= {FULL_MAX_ALPHA_T}; beta_d={cfg.beta_d}, beta_min={cfg.beta_min}, "
                f"T={cfg.T} give {alpha_T:.3f} (beta_d=19.9 gives 0.007)"
            )

    def condition(self, anchor: Tensor) -> Tensor:
        return torch.zeros_like(anchor)

    def start(
        self, schedule: MarginalSchedule, anchor: Tensor, cond: Tensor, noise: Tensor | None
    ) -> Tensor:
        """x_T ~ N(0, I) (sigma_T noise around 0)."""
        _, _, sigma = schedule.coefficients(schedule.T)
        return cond if noise is None else cond + sigma * noise


class TruncatedDiffusion(FullDiffusion):
    name = "truncated"
    uses_anchors = True

    def schedule(self, cfg: ScheduleFields) -> MarginalSchedule:
        return VPDiffusionSchedule(beta_d=cfg.beta_d, beta_min=cfg.beta_min, T=cfg.truncate_t)

    def check(self, cfg: ScheduleFields) -> None:
        """Any VP schedule: the chain starts from the noised anchor, not from N(0, I)."""

    def start(
        self, schedule: MarginalSchedule, anchor: Tensor, cond: Tensor, noise: Tensor | None
    ) -> Tensor:
        """The anchor diffused to truncate_t: alpha y + sigma noise."""
        _, alpha, sigma = schedule.coefficients(schedule.T)
        mean = alpha * anchor
        return mean if noise is None else mean + sigma * noise

    def regressed_from(self, x0: Tensor, anchor: Tensor) -> Tensor:
        """DiffusionDrive noises the anchor and regresses x_0 from it."""
        return anchor


GENERATORS: dict[str, Generator] = {
    g.name: g for g in (Generator(), FullDiffusion(), TruncatedDiffusion())
}
