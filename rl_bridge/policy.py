"""BridgePlanner: the pretrained bundle (networks, anchors, normaliser), its planning and IL loss.

Shapes:
    ...: leading batch dims of `plan`/`plan_top_k`; B: flattened batch, k: candidates per scene.
    N, F: observation rows and features (NetConfig); K: anchors; S: n_steps.
    D: what the planner generates, ``PLAN_SPACES[plan_space]``: 21 geometric, 20 temporal.
    obs: (..., N, F) float32 for plan/plan_top_k, (B, N, F) elsewhere.
    raw plans: (..., D) in metres and m/s; everything the chain sees is normalised. What
    `plan` returns is always the geometric plan (..., 21) that the controller tracks.

The paper's ablations are variants of the same planner (``PlannerConfig``), sharing the encoder,
the classifier and the training loop: ``plan_space`` (geometric path + speed, or temporal
waypoints) and ``generator`` (bridge, full or truncated diffusion: rl_bridge.generators, one
class each). Each runs the same n_steps DBIM/DDIM steps (rl_bridge.bridge), so each has exact
per-step log-probs in the RL actor.

Composition for the RL actor: `encode` once per observation, then `anchor_logits`,
`chain_start` and one `denoise` per step, all on the same PlanContext.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import torch
from tensordict import TensorDictBase
from torch import Tensor

from envs.observation import N_FEATURES, N_TOKENS
from rl_bridge.anchors import N_ANCHORS, nearest_anchor
from rl_bridge.bridge import BridgeChain, MarginalSchedule, bridge_chain, bridge_sample
from rl_bridge.config import param
from rl_bridge.errors import CheckpointError
from rl_bridge.generators import GENERATORS
from rl_bridge.nets import (
    AnchorClassifier,
    Denoiser,
    NetConfig,
    Scene,
    SceneCache,
    SceneEncoder,
)
from rl_bridge.nets.layers import Modulation
from rl_bridge.nets.tracing import Traced, traced_call
from rl_bridge.trajectory import PLAN_DIM, PLAN_SPACES, Normalizer, to_geometric


@dataclass
class PlannerConfig:
    """Everything needed to rebuild a BridgePlanner besides its tensors (stored in checkpoints)."""

    net: NetConfig = field(default_factory=NetConfig)
    plan_space: str = param(
        "geometric",
        "what the planner generates: geometric (10 path points every 5 m and a target speed, "
        "the paper's) or temporal (10 points every 0.25 s, speed implicit; driven through its "
        "path and mean speed)",
        choices=list(PLAN_SPACES),
    )
    generator: str = param(
        "bridge",
        "bridge (from the anchor, the paper's), full (diffusion from N(0, I), no anchor; needs "
        "beta_d ~ 19.9) or truncated (DiffusionDrive: from the anchor noised to truncate_t)",
        choices=list(GENERATORS),
    )
    n_anchors: int = param(N_ANCHORS, "anchors K from k-means (the paper's best is 60)", ge=1)
    stop_anchors: int = param(
        0,
        "of the K anchors, how many are fitted to the demonstrated stops alone (plans whose "
        "target speed is below stop_speed; geometric only): one k-means over all plans puts "
        "no centre below 3 m/s",
        ge=0,
    )
    stop_speed: float = param(2.0, "target speed [m/s] below which a plan is a stop", gt=0.0)
    n_steps: int = param(20, "chain steps from the start time to 0 when planning (paper: 20)", ge=1)
    beta_d: float = param(
        2.0, "VP schedule slope of beta(t) = beta_min + beta_d t (full, truncated: 19.9)", ge=0.0
    )
    beta_min: float = param(0.1, "VP schedule beta(0)", ge=0.0)
    T: float = param(
        1.0, "horizon: the bridge's anchor, or full diffusion's noise, at t = T", gt=0.0
    )
    truncate_t: float = param(
        0.05, "truncated: the chain's start time (DiffusionDrive: 50 of 1000 steps)", gt=0.0
    )
    w_bridge: float = param(1.0, "weight of the denoiser's L1 loss in il_loss", ge=0.0)
    w_cls: float = param(1.0, "weight of the anchor classifier's cross-entropy in il_loss", ge=0.0)

    def schedule(self) -> MarginalSchedule:
        """The process the chain reverses; its T is where the chain starts."""
        return GENERATORS[self.generator].schedule(self)

    def check(self) -> None:
        """Refuse schedule numbers the generator cannot start from."""
        GENERATORS[self.generator].check(self)


def demo_target(frames: TensorDictBase, plan_space: str) -> Tensor:
    """The expert's plans of demonstration frames in ``plan_space``, raw (B, D): the geometric
    plan it drove, or the same plan re-timed as temporal waypoints (stored at collection)."""
    if plan_space == "temporal":
        return frames.get("temporal").flatten(-2)
    return frames.get("expert_plan")


class PlanContext(NamedTuple):
    """An encoded batch of scenes: what every per-step network call reuses."""

    scene: Scene  # tokens (B, N, d), mask (B, N)
    cache: SceneCache  # the denoiser's cross-attention keys/values of the scene

    def repeat_interleave(self, k: int) -> PlanContext:
        """Each scene k times in a row, (B, ...) -> (B k, ...)."""
        return PlanContext(self.scene.repeat_interleave(k), self.cache.repeat_interleave(k))


class BridgePlanner(Traced):
    """Encoder, denoiser and anchor classifier, with anchors and normaliser as buffers.

    The RL critic is separate (rl_bridge.actor.ValueNet), so it is not part of the planner.

    The state_dict therefore holds every tensor needed to plan; `from_state_dict` rebuilds the
    planner from a config and a state_dict without a separate anchors file.
    """

    def __init__(self, cfg: PlannerConfig, anchors: Tensor, normalizer: Normalizer) -> None:
        super().__init__()
        cfg.check()
        self.plan_dim = PLAN_SPACES[cfg.plan_space]
        if anchors.shape != (cfg.n_anchors, self.plan_dim):
            raise ValueError(
                f"anchors must be ({cfg.n_anchors}, {self.plan_dim}), got {tuple(anchors.shape)}"
            )
        if normalizer.mean.shape != (self.plan_dim,):
            raise ValueError(
                f"a {cfg.plan_space} planner normalises {self.plan_dim} numbers, the normaliser "
                f"has {normalizer.mean.shape[0]}"
            )
        self.cfg = cfg
        self.gen = GENERATORS[cfg.generator]  # how the chain starts and is conditioned
        self.schedule = cfg.schedule()
        self.times = self.schedule.time_grid(cfg.n_steps).tolist()
        self.encoder = SceneEncoder(cfg.net)
        self.denoiser = Denoiser(cfg.net, self.plan_dim)
        self.classifier = AnchorClassifier(cfg.net, self.plan_dim)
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

    def target(self, frames: TensorDictBase) -> Tensor:
        """The expert's plan in this planner's space, raw (B, D), from demonstration frames."""
        return demo_target(frames, self.cfg.plan_space)

    def to_plan(self, x: Tensor) -> Tensor:
        """Normalised chain output (..., D) -> the raw geometric plan (..., 21) to drive."""
        return to_geometric(self.denormalize(x), self.cfg.plan_space)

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

    def select_anchor(self, ctx: PlanContext, rank: int = 1) -> Tensor:
        """(B,) index of the classifier's rank-th most likely anchor (1: argmax, the planner's
        own choice; 2, 3, 4: the paper's sub-optimal-anchor study); 0s without anchors."""
        return self.gen.anchor.choose(self, ctx, rank=rank)[0]

    def condition(self, anchor: Tensor) -> Tensor:
        """What the denoiser sees besides x_t (B, D): the bridge's anchor x_T, zeros otherwise
        (full diffusion has no anchor; DiffusionDrive's decoder sees only the noised anchor).
        It is also the x_T of every step, where plain diffusion's a_t = 0 drops it."""
        return self.gen.condition(self.anchors[anchor])

    def chain_start(self, anchor: Tensor, noise: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(x at the chain's start, condition), each (B, D), for anchor indices (B,).

        bridge: the anchor itself. truncated: the anchor diffused to truncate_t,
        alpha y + sigma noise. full: the noise, x_T ~ N(0, I). Without noise (the deterministic
        planner) the start is the mean: the anchor, alpha y, or 0.
        """
        cond = self.condition(anchor)
        return self.gen.start(self.schedule, self.anchors[anchor], cond, noise), cond

    def denoise(
        self,
        ctx: PlanContext,
        x_t: Tensor,
        t: float | Tensor,
        x_T: Tensor,
        modulation: tuple[Modulation, ...] | None = None,
    ) -> Tensor:
        """x_theta: x_t (B, D), t float or (B,), condition x_T (B, D) -> x0_hat (B, D),
        normalised; ``modulation``: ``Denoiser.step_modulations``' entry of t."""
        return self.denoiser(x_t, t, x_T, ctx.cache, modulation)

    def run_bridge(
        self,
        ctx: PlanContext,
        x_start: Tensor,
        cond: Tensor | None = None,
        eta: float = 0.0,
        min_std: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> BridgeChain:
        """The S-step reverse chain from x_start (B, D) with condition cond (default: x_start,
        the bridge's anchor); samples (B, S + 1, D), normalised."""
        cond = x_start if cond is None else cond
        modulation = self.denoiser.step_modulations(x_start, self.times[:-1])
        return bridge_chain(
            self.schedule,
            lambda x, t: self.denoise(ctx, x, t, cond, modulation[t]),
            x_start,
            self.times,
            eta,
            min_std,
            generator=generator,
        )

    # Evaluation: deterministic by default (paper Alg. 3).

    @torch.no_grad()
    def plan(
        self,
        obs: Tensor,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        anchor_rank: int = 1,
    ) -> Tensor:
        """obs (..., N, F) -> raw geometric plan (..., 21): classifier argmax (or the
        anchor_rank-th anchor), then the S-step chain from its mean start. The deterministic
        planner in eval mode runs a trace of itself (rl_bridge.nets.tracing: bit-identical,
        1.6x faster at batch 1)."""
        flat = obs.reshape(-1, *obs.shape[-2:])
        if eta == 0.0 and anchor_rank == 1 and not self.training:
            plan = traced_call(self, "plan", self._plan, (flat,))
        else:
            plan = self._plan(flat, eta, generator, anchor_rank)
        return plan.reshape(*obs.shape[:-2], PLAN_DIM)

    def _plan(
        self,
        obs: Tensor,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        anchor_rank: int = 1,
    ) -> Tensor:
        """``plan`` of obs (B, N, F) -> (B, 21)."""
        ctx = self.encode(obs)
        x, cond = self.chain_start(self.select_anchor(ctx, anchor_rank))
        x0 = self.run_bridge(ctx, x, cond, eta, generator=generator).samples[:, -1]
        return self.to_plan(x0)

    @torch.no_grad()
    def plan_top_k(
        self, obs: Tensor, k: int, eta: float = 0.0, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """One plan from each of the k most likely anchors (the paper's "anchor-selected" study).

        obs (..., N, F) -> (raw geometric plans (..., k, 21), anchor indices (..., k)), best
        anchor first.
        """
        flat = obs.reshape(-1, *obs.shape[-2:])
        ctx = self.encode(flat)
        idx = self.gen.anchor.top(self, ctx, k)  # (B, k)
        x, cond = self.chain_start(idx.flatten())
        chain = self.run_bridge(ctx.repeat_interleave(k), x, cond, eta, generator=generator)
        plans = self.to_plan(chain.samples[:, -1]).reshape(*obs.shape[:-2], k, PLAN_DIM)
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
        """Denoiser L1 + anchor cross-entropy on a batch of demonstrations.

        obs (B, N, F); expert_plan (B, D) in the planner's space (`target`), raw unless
        `normalized`. With y the anchor nearest to the expert plan x_0 and t ~ U(0, T) (T the
        chain's start), the denoiser predicts x_0 from
            bridge     x_t = a_t y + b_t x_0 + c_t eps (the bridge marginal, paper Alg. 1),
            full       x_t = alpha_t x_0 + sigma_t eps,
            truncated  x_t = alpha_t y + sigma_t eps (the noised anchor, DiffusionDrive);
        the classifier learns y's index (no classifier term for full diffusion).
        Returns {loss, loss_bridge, loss_cls, cls_accuracy} and, with anchors, the classifier's
        (B, K) anchor_logits (detached); only `loss` is meant for backward.
        """
        x0 = expert_plan if normalized else self.normalize(expert_plan)
        target = nearest_anchor(x0, self.anchors)
        y = self.anchors[target]
        t = self.schedule.T * torch.rand(
            x0.shape[0], generator=generator, dtype=x0.dtype, device=x0.device
        )
        noise = torch.randn(x0.shape, generator=generator, dtype=x0.dtype, device=x0.device)
        clean = self.gen.regressed_from(x0, y)
        x_t = bridge_sample(self.schedule, clean, y, t.unsqueeze(-1), noise)
        ctx = self.encode(obs)
        loss_bridge = (self.denoise(ctx, x_t, t, self.condition(target)) - x0).abs().mean()
        terms = self.gen.anchor.imitation_terms(self, ctx, target)
        loss = self.cfg.w_bridge * loss_bridge + self.cfg.w_cls * terms["loss_cls"]
        return {"loss": loss, "loss_bridge": loss_bridge, **terms}


def check_observation_layout(net: NetConfig, path: object) -> None:
    """A checkpoint's network reads the observation these envs give (an older one may not)."""
    reads, given = (net.n_tokens, net.n_features), (N_TOKENS, N_FEATURES)
    if reads != given:
        raise CheckpointError(
            f"checkpoint {path} reads observations of shape {reads}, these envs give {given} "
            "(each vehicle's acceleration joined them, docs/scenarios.md); train it again"
        )


def planner_from_state(cfg: PlannerConfig, state: dict, path: object) -> BridgePlanner:
    """A checkpoint's planner, rebuilt strictly; an observation layout or a state that does not
    fit its config names the checkpoint at ``path``."""
    check_observation_layout(cfg.net, path)
    try:
        return BridgePlanner.from_state_dict(cfg, state)
    except (RuntimeError, ValueError, KeyError) as exc:
        reason = str(exc).splitlines()[0]
        raise CheckpointError(
            f"checkpoint {path} does not match its planner config (anchors, plan layout or "
            f"network sizes): {reason}"
        ) from None
