"""The planner's generators (``PlannerConfig.generator``), one class each: the process its chain
reverses, where the chain starts, what the denoiser is conditioned on, and what imitation noises.

    bridge     the diffusion bridge from the chosen anchor x_T at t = T (the paper's method);
    full       plain VP diffusion from x_T ~ N(0, I), no anchor anywhere in the chain;
    truncated  DiffusionDrive: plain VP diffusion started at t = truncate_t from the chosen anchor
               noised to that time, trained to regress x_0 from noised anchors (the asymmetry the
               paper criticises); the denoiser sees the noised anchor only, as in DiffusionDrive.

Each also owns the anchor decision: whether a classifier picks an anchor, how a plan draws or
ranks it, its log-probability and its imitation term. A new generator is one class here and one
line in ``GENERATORS``; the planner, the RL actor and the losses only call these methods.
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol, TypeVar

import torch
import torch.nn.functional as F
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


class AnchorSource(Protocol):
    """What the anchor decision reads of a planner."""

    anchors: Tensor  # (K, D)

    def anchor_logits(self, ctx: Any) -> Tensor:
        """-> (B, K) classifier logits for an encoded scene."""
        ...


S = TypeVar("S", bound=AnchorSource)


def ranked_anchor(logits: Tensor, rank: int = 1) -> Tensor:
    """(B,) index of the rank-th largest of logits (B, K): rank 1 is the argmax."""
    return logits.argmax(-1) if rank == 1 else logits.topk(rank, dim=-1).indices[:, -1]


class ClassifierAnchor:
    """The anchor as a decision: the classifier's softmax over the planner's anchors."""

    decisions: ClassVar[int] = 1  # how many log-prob columns before the chain's are decisions

    def choose(
        self,
        source: AnchorSource,
        ctx: Any,
        temperature: float = 1.0,
        stochastic: bool = False,
        rank: int = 1,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor]:
        """(anchor index (B,), its log-probability (B,)) under softmax(logits / temperature):
        drawn when stochastic, else the rank-th most likely (the temperature keeps the order)."""
        logits = source.anchor_logits(ctx) / temperature
        if stochastic:
            anchor = torch.multinomial(logits.softmax(-1), 1, generator=generator).squeeze(-1)
        else:
            anchor = ranked_anchor(logits, rank)
        return anchor, logits.log_softmax(-1).gather(-1, anchor.unsqueeze(-1)).squeeze(-1)

    def log_prob(
        self, source: AnchorSource, ctx: Any, anchor: Tensor, temperature: float
    ) -> tuple[Tensor, Tensor]:
        """(log-probabilities (B, 1) of stored anchors (B,), the anchor distribution's
        entropy (B,))."""
        log_softmax = (source.anchor_logits(ctx) / temperature).log_softmax(-1)
        entropy = -(log_softmax.exp() * log_softmax).sum(-1)
        return log_softmax.gather(-1, anchor.unsqueeze(-1)), entropy

    def top(self, source: AnchorSource, ctx: Any, k: int) -> Tensor:
        """(B, k) indices of the k most likely anchors, best first."""
        return source.anchor_logits(ctx).topk(k, dim=-1).indices

    def ranked_from(self, source: S) -> S | None:
        """The planner whose anchors a plan starts from, to rank or describe; None without."""
        return source

    def imitation_terms(self, source: AnchorSource, ctx: Any, target: Tensor) -> dict[str, Tensor]:
        """Imitation's classifier terms for the expert's nearest anchors target (B,):
        loss_cls, cls_accuracy and the (B, K) anchor_logits (detached)."""
        logits = source.anchor_logits(ctx)
        return {
            "loss_cls": F.cross_entropy(logits, target),
            "cls_accuracy": (logits.argmax(-1) == target).float().mean().detach(),
            "anchor_logits": logits.detach(),
        }


class NoAnchor(ClassifierAnchor):
    """No anchor decision (full diffusion): its log-prob column is a constant 0 that no loss
    term reads, and the classifier goes unused."""

    decisions = 0

    def choose(
        self,
        source: AnchorSource,
        ctx: Any,
        temperature: float = 1.0,
        stochastic: bool = False,
        rank: int = 1,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Index 0 for every scene, log-probability 0: there is no decision to rank or draw."""
        if rank != 1:
            raise ValueError("a full-diffusion planner has no anchors to rank")
        zeros = torch.zeros(ctx.scene.tokens.shape[0], device=source.anchors.device)
        return zeros.long(), zeros

    def log_prob(
        self, source: AnchorSource, ctx: Any, anchor: Tensor, temperature: float
    ) -> tuple[Tensor, Tensor]:
        zeros = torch.zeros(anchor.shape[0], device=anchor.device)
        return zeros.unsqueeze(-1), zeros

    def top(self, source: AnchorSource, ctx: Any, k: int) -> Tensor:
        raise ValueError("a full-diffusion planner has no anchors to choose from")

    def ranked_from(self, source: S) -> S | None:
        return None

    def imitation_terms(self, source: AnchorSource, ctx: Any, target: Tensor) -> dict[str, Tensor]:
        """No classifier: zero terms, and no logits (so no accuracy rather than a 0)."""
        zero = torch.zeros((), device=target.device)
        return {"loss_cls": zero, "cls_accuracy": zero}


class Generator:
    """The bridge (the default); the diffusion generators override what differs."""

    name: ClassVar[str] = "bridge"
    anchor: ClassVar[ClassifierAnchor] = ClassifierAnchor()  # how a plan picks its anchor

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

    def start_noise(
        self, shape: tuple[int, int], like: Tensor, generator: torch.Generator | None
    ) -> Tensor | None:
        """The noise a stochastic chain's start draws, (B, D); the bridge starts at its anchor."""
        return None


class FullDiffusion(Generator):
    name = "full"
    anchor = NoAnchor()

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

    def start_noise(
        self, shape: tuple[int, int], like: Tensor, generator: torch.Generator | None
    ) -> Tensor | None:
        return torch.randn(shape, generator=generator, dtype=like.dtype, device=like.device)


class TruncatedDiffusion(FullDiffusion):
    """Full diffusion's process, with the bridge's anchor decision."""

    name = "truncated"
    anchor = ClassifierAnchor()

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
