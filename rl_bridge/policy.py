"""BridgePlanner: the pretrained bundle (networks, anchors, normaliser), its planning and IL loss.

Shapes:
    ...: leading batch dims of `plan`/`plan_top_k`; B: flattened batch, k: candidates per scene.
    N, F: observation rows and features (NetConfig); K: anchors; D: plan dim (21); S: n_steps.
    obs: (..., N, F) float32 for plan/plan_top_k, (B, N, F) elsewhere.
    raw plans: (..., D) in metres and m/s; everything the bridge sees is normalised.

Composition for the RL actor: `encode` once per observation, then `anchor_logits` and one
`denoise` per bridge step, all on the same PlanContext.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from rl_bridge.anchors import N_ANCHORS, nearest_anchor
from rl_bridge.bridge import BridgeChain, VPBridgeSchedule, bridge_chain, bridge_sample
from rl_bridge.config import param
from rl_bridge.nets import (
    AnchorClassifier,
    Denoiser,
    NetConfig,
    Scene,
    SceneCache,
    SceneEncoder,
)
from rl_bridge.trajectory import PLAN_DIM, Normalizer


@dataclass
class PlannerConfig:
    """Everything needed to rebuild a BridgePlanner besides its tensors (stored in checkpoints)."""

    net: NetConfig = field(default_factory=NetConfig)
    n_anchors: int = param(N_ANCHORS, "anchors K from k-means (the paper's best is 60)", ge=1)
    n_steps: int = param(20, "bridge steps from t = T to 0 when planning (paper: 20)", ge=1)
    beta_d: float = param(2.0, "VP schedule slope of beta(t) = beta_min + beta_d t", ge=0.0)
    beta_min: float = param(0.1, "VP schedule beta(0)", ge=0.0)
    T: float = param(1.0, "bridge horizon; t = T is the anchor", gt=0.0)
    w_bridge: float = param(1.0, "weight of the denoiser's L1 loss in il_loss", ge=0.0)
    w_cls: float = param(1.0, "weight of the anchor classifier's cross-entropy in il_loss", ge=0.0)

    def schedule(self) -> VPBridgeSchedule:
        return VPBridgeSchedule(beta_d=self.beta_d, beta_min=self.beta_min, T=self.T)


class PlanContext(NamedTuple):
    """An encoded batch of scenes: what every per-step network call reuses."""

    scene: Scene  # tokens (B, N, d), mask (B, N)
    cache: SceneCache  # the denoiser's cross-attention keys/values of the scene

    def repeat_interleave(self, k: int) -> PlanContext:
        """Each scene k times in a row, (B, ...) -> (B k, ...)."""
        return PlanContext(self.scene.repeat_interleave(k), self.cache.repeat_interleave(k))


class BridgePlanner(nn.Module):
    """Encoder, denoiser and anchor classifier, with anchors and normaliser as buffers.

    The RL critic is separate (rl_bridge.actor.ValueNet), so it is not part of the planner.

    The state_dict therefore holds every tensor needed to plan; `from_state_dict` rebuilds the
    planner from a config and a state_dict without a separate anchors file.
    """

    def __init__(self, cfg: PlannerConfig, anchors: Tensor, normalizer: Normalizer) -> None:
        super().__init__()
        if anchors.shape != (cfg.n_anchors, PLAN_DIM):
            raise ValueError(
                f"anchors must be ({cfg.n_anchors}, {PLAN_DIM}), got {tuple(anchors.shape)}"
            )
        self.cfg = cfg
        self.schedule = cfg.schedule()
        self.times = self.schedule.time_grid(cfg.n_steps).tolist()
        self.encoder = SceneEncoder(cfg.net)
        self.denoiser = Denoiser(cfg.net)
        self.classifier = AnchorClassifier(cfg.net)
        self.register_buffer("anchors", anchors.detach().float().clone())
        self.register_buffer("norm_mean", normalizer.mean.clone())
        self.register_buffer("norm_std", normalizer.std.clone())

    @classmethod
    def from_state_dict(cls, cfg: PlannerConfig, state: dict[str, Tensor]) -> BridgePlanner:
        """Rebuilds a saved planner; loads strictly, so a mismatched config fails loudly."""
        normalizer = Normalizer(state["norm_mean"], state["norm_std"])
        planner = cls(cfg, state["anchors"], normalizer)
        planner.load_state_dict(state, strict=True)
        return planner

    @property
    def normalizer(self) -> Normalizer:
        return Normalizer(self.norm_mean, self.norm_std)

    def normalize(self, plan: Tensor) -> Tensor:
        """Raw plan (..., D) -> normalised (..., D)."""
        return (plan - self.norm_mean) / self.norm_std

    def denormalize(self, plan: Tensor) -> Tensor:
        """Normalised plan (..., D) -> raw (..., D) in metres and m/s."""
        return plan * self.norm_std + self.norm_mean

    # Composable pieces: the RL actor calls these.

    def encode(self, obs: Tensor) -> PlanContext:
        """obs (B, N, F) -> PlanContext; the only encoder call of a plan."""
        scene = self.encoder(obs)
        return PlanContext(scene, self.denoiser.cache(scene))

    def anchor_logits(self, ctx: PlanContext) -> Tensor:
        """-> (B, K) logits of h_phi over the planner's anchors."""
        return self.classifier(ctx.scene, self.anchors)

    def denoise(self, ctx: PlanContext, x_t: Tensor, t: float | Tensor, x_T: Tensor) -> Tensor:
        """x_theta: x_t (B, D), t float or (B,), anchor x_T (B, D) -> x0_hat (B, D), normalised."""
        return self.denoiser(x_t, t, x_T, ctx.cache)

    def run_bridge(
        self,
        ctx: PlanContext,
        x_T: Tensor,
        eta: float = 0.0,
        min_std: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> BridgeChain:
        """The S-step reverse bridge from anchors x_T (B, D); samples (B, S + 1, D), normalised."""
        return bridge_chain(
            self.schedule,
            lambda x, t: self.denoise(ctx, x, t, x_T),
            x_T,
            self.times,
            eta,
            min_std,
            generator=generator,
        )

    # Evaluation: deterministic by default (paper Alg. 3).

    @torch.no_grad()
    def plan(
        self, obs: Tensor, eta: float = 0.0, generator: torch.Generator | None = None
    ) -> Tensor:
        """obs (..., N, F) -> raw plan (..., D): classifier argmax, then the S-step bridge."""
        flat = obs.reshape(-1, *obs.shape[-2:])
        ctx = self.encode(flat)
        x_T = self.anchors[self.anchor_logits(ctx).argmax(-1)]
        x0 = self.run_bridge(ctx, x_T, eta, generator=generator).samples[:, -1]
        return self.denormalize(x0).reshape(*obs.shape[:-2], PLAN_DIM)

    @torch.no_grad()
    def plan_top_k(
        self, obs: Tensor, k: int, eta: float = 0.0, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """One plan from each of the k most likely anchors (the paper's "anchor-selected" study).

        obs (..., N, F) -> (raw plans (..., k, D), anchor indices (..., k)), best anchor first.
        """
        flat = obs.reshape(-1, *obs.shape[-2:])
        ctx = self.encode(flat)
        idx = self.anchor_logits(ctx).topk(k, dim=-1).indices  # (B, k)
        x_T = self.anchors[idx.flatten()]
        x0 = self.run_bridge(ctx.repeat_interleave(k), x_T, eta, generator=generator).samples
        plans = self.denormalize(x0[:, -1]).reshape(*obs.shape[:-2], k, PLAN_DIM)
        return plans, idx.reshape(*obs.shape[:-2], k)

    def forward(self, obs: Tensor) -> Tensor:
        """Deterministic plan, so `planner(obs)` is what evaluation runs."""
        return self.plan(obs)

    # Imitation (paper Alg. 1), also the RL issue's regulariser.

    def il_loss(
        self,
        obs: Tensor,
        expert_plan: Tensor,
        normalized: bool = False,
        generator: torch.Generator | None = None,
    ) -> dict[str, Tensor]:
        """Bridge L1 + anchor cross-entropy on a batch of demonstrations.

        obs (B, N, F); expert_plan (B, D), raw unless `normalized`. The bridge runs from the anchor
        nearest to the expert plan (x_T), t ~ U(0, T), x_t = a_t x_T + b_t x_0 + c_t eps, and the
        denoiser predicts x_0; the classifier learns that nearest index.
        Returns {loss, loss_bridge, loss_cls, cls_accuracy}; only `loss` is meant for backward.
        """
        x0 = expert_plan if normalized else self.normalize(expert_plan)
        target = nearest_anchor(x0, self.anchors)
        x_T = self.anchors[target]
        t = self.schedule.T * torch.rand(
            x0.shape[0], generator=generator, dtype=x0.dtype, device=x0.device
        )
        noise = torch.randn(x0.shape, generator=generator, dtype=x0.dtype, device=x0.device)
        x_t = bridge_sample(self.schedule, x0, x_T, t.unsqueeze(-1), noise)
        ctx = self.encode(obs)
        loss_bridge = (self.denoise(ctx, x_t, t, x_T) - x0).abs().mean()
        logits = self.anchor_logits(ctx)
        loss_cls = F.cross_entropy(logits, target)
        return {
            "loss": self.cfg.w_bridge * loss_bridge + self.cfg.w_cls * loss_cls,
            "loss_bridge": loss_bridge,
            "loss_cls": loss_cls,
            "cls_accuracy": (logits.argmax(-1) == target).float().mean().detach(),
        }
