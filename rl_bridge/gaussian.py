"""The Gaussian baseline: the planner's scene encoder with a tanh-squashed Gaussian head over the
21-number plan, for PPO without a bridge (from scratch, or warm-started by behaviour cloning).

plan = low + (high - low) (tanh(u) + 1) / 2 with u ~ N(mu(z), diag sigma^2): torchrl's
``TanhNormal`` over the env's plan box (``envs.wrappers.PLAN_LOW`` / ``PLAN_HIGH``). mu reads the
encoded scene the way the critic does (the ego token beside the mean of the others); log sigma
is one learned vector, the usual PPO choice. Deterministic planning uses the median,
``low + (high - low) (tanh(mu) + 1) / 2``. PPO is torchrl's ``ClipPPOLoss``, plus the imitation
regulariser the bridge has: here an L1 regression of that median onto the expert plan, in units of
the demonstrations' per-number std, floored at 0.1 (m, m/s) as the bridge's normaliser is.
Behaviour cloning minimises the same regression before PPO starts.

Shapes: B batch, N, F observation rows and features, D = 21.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.modules import ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, LossModule

from envs.wrappers import PLAN_HIGH, PLAN_LOW
from rl_bridge import keys
from rl_bridge.config import param
from rl_bridge.nets import NetConfig
from rl_bridge.nets.encoder import SceneEncoder
from rl_bridge.nets.heads import pooled_scene
from rl_bridge.optim import adamw
from rl_bridge.trajectory import PLAN_DIM

LOC, SCALE = "loc", "scale"


@dataclass
class GaussianConfig:
    lr: float = param(3e-4, "AdamW learning rate of the Gaussian policy (PPO and BC)", gt=0)
    hidden: int = param(256, "hidden width of the mean's MLP", ge=1)
    init_std: float = param(
        0.2,
        "initial sigma of the pre-tanh Gaussian; near the box centre it spreads a plan by about "
        "this x the half-widths (0.2: 5 m sideways, 4 m/s), the road being 8 m wide",
        gt=0,
    )
    clip: float = param(0.2, "PPO clip range of the plan's ratio", gt=0)
    bc_epochs: int = param(0, "behaviour-cloning epochs on the demos before PPO (0: none)", ge=0)
    bc_batch: int = param(256, "frames per behaviour-cloning update", ge=1)


class GaussianPolicy(nn.Module):
    """obs (B, N, F) -> (loc (B, D), scale (B, D)) of the pre-tanh Gaussian."""

    anchor_planner = None  # it plans without anchors

    def __init__(self, net: NetConfig, cfg: GaussianConfig) -> None:
        super().__init__()
        self.encoder = SceneEncoder(net)
        self.mean = nn.Sequential(
            nn.Linear(2 * net.d_model, cfg.hidden),
            nn.Tanh(),
            nn.Linear(cfg.hidden, cfg.hidden),
            nn.Tanh(),
            nn.Linear(cfg.hidden, PLAN_DIM),
        )
        self.log_std = nn.Parameter(torch.full((PLAN_DIM,), math.log(cfg.init_std)))
        self.register_buffer("low", torch.as_tensor(PLAN_LOW))
        self.register_buffer("high", torch.as_tensor(PLAN_HIGH))
        # units of the imitation regression: the demonstrations' per-number std once known (as
        # the bridge's normaliser), the box's half-widths until then
        self.register_buffer("plan_scale", (self.high - self.low) / 2)

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        flat = obs.reshape(-1, *obs.shape[-2:])
        loc = self.mean(pooled_scene(self.encoder(flat)))
        scale = self.log_std.exp().expand_as(loc)
        lead = obs.shape[:-2]
        return loc.reshape(*lead, PLAN_DIM), scale.reshape(*lead, PLAN_DIM)

    def plan(self, obs: Tensor) -> Tensor:
        """The deterministic plan (B, D), the distribution's median, raw [m, m/s]: what
        evaluation drives."""
        loc, _ = self(obs)
        return self.low + (self.high - self.low) * (torch.tanh(loc) + 1) / 2

    def act(self, obs: Tensor, stochastic: bool = False) -> dict[str, Tensor]:
        """The evaluation interface of ``rl_bridge.evaluate``: {"action": plans (B, D)}."""
        if not stochastic:
            return {keys.ACTION: self.plan(obs)}
        loc, scale = self(obs)
        return {keys.ACTION: self.distribution(loc, scale).sample()}

    def distribution(self, loc: Tensor, scale: Tensor) -> TanhNormal:
        return TanhNormal(loc, scale, low=self.low, high=self.high)

    def regression_loss(self, obs: Tensor, expert_plan: Tensor) -> Tensor:
        """Mean absolute error of the median plan in units of ``plan_scale`` (L1, as the
        bridge's denoiser loss)."""
        return ((self.plan(obs) - expert_plan) / self.plan_scale).abs().mean()


def make_actor(policy: GaussianPolicy) -> ProbabilisticActor:
    """The collector's policy: samples under exploration, the median otherwise; writes the
    plan's log-prob under ``keys.LOG_PROB`` as ClipPPOLoss reads it."""
    module = TensorDictModule(policy, in_keys=[keys.OBSERVATION], out_keys=[LOC, SCALE])
    return ProbabilisticActor(
        module,
        in_keys=[LOC, SCALE],
        out_keys=[keys.ACTION],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": policy.low, "high": policy.high},
        return_log_prob=True,
        log_prob_key=keys.LOG_PROB,
    )


class GaussianPPOLoss(LossModule):
    """torchrl's ClipPPOLoss plus the imitation regulariser; the same output keys as
    ``BridgePPOLoss`` (``approx_kl`` and ``clip_fraction`` as one-element vectors)."""

    def __init__(
        self,
        actor: ProbabilisticActor,
        critic: TensorDictModule,
        policy: GaussianPolicy,
        clip: float,
        entropy_coef: float,
        value_coef: float,
        il_coef: float,
        normalize_advantage: bool,
        demos=None,
    ) -> None:
        super().__init__()
        self.ppo = ClipPPOLoss(
            actor,
            critic,
            clip_epsilon=clip,
            entropy_coeff=entropy_coef,
            critic_coeff=value_coef,
            loss_critic_type="l2",
            normalize_advantage=normalize_advantage,
        )
        self.ppo.set_keys(sample_log_prob=keys.LOG_PROB, value=keys.VALUE)
        self.critic = critic
        self.policy = policy
        self.il_coef = il_coef
        self.demos = demos

    def forward(self, td: TensorDictBase) -> TensorDict:
        out = self.ppo(td.copy())
        result = {
            "loss_objective": out["loss_objective"],
            "loss_critic": out["loss_critic"],
            "loss_entropy": out["loss_entropy"],
            "plan_entropy": out["entropy"].detach(),
            "clip_fraction": out["clip_fraction"].detach().reshape(1),
            "approx_kl": out["kl_approx"].detach().reshape(1),
        }
        if self.demos is not None and self.il_coef > 0:
            demo = self.demos()
            loss = self.policy.regression_loss(demo.get(keys.OBSERVATION), demo.get("expert_plan"))
            result["loss_il"] = self.il_coef * loss
            result["il_regression"] = loss.detach()
        return TensorDict(result, batch_size=[])

    def branches(self, td: TensorDictBase) -> list[Callable[[], dict[str, Tensor]]]:
        """One computation, the learner's to run (``BridgePPOLoss.branches``): torchrl's loss
        may sample the plan's entropy, and its draws must stay in order with the imitation
        batch's."""
        return [lambda: dict(self(td).items())]


def behaviour_cloning(
    policy: GaussianPolicy,
    frames: TensorDictBase,
    cfg: GaussianConfig,
    generator: torch.Generator,
) -> list[float]:
    """``cfg.bc_epochs`` epochs of the median-plan regression over demonstration frames
    (observation, expert_plan); returns each epoch's mean loss."""
    optimizer = adamw(policy.parameters(), cfg.lr, weight_decay=0.0)
    n = frames.batch_size[0]
    losses = []
    for _ in range(cfg.bc_epochs):
        order = torch.randperm(n, generator=generator)
        total, count = 0.0, 0
        for start in range(0, n, cfg.bc_batch):
            batch = frames[order[start : start + cfg.bc_batch]]
            loss = policy.regression_loss(batch.get(keys.OBSERVATION), batch.get("expert_plan"))
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
            optimizer.step()
            total, count = total + float(loss.detach()) * len(batch), count + len(batch)
        losses.append(total / count)
    return losses
