"""PPO for the bridge actor, in torchrl's LossModule style, with the imitation regulariser.

Per planning step the objective has one clipped ratio per decision: the anchor choice and each
fine-tuned bridge transition, all sharing the step's advantage; the anchor's term and the mean of
the transitions' terms are added with equal weight. The critic is separate. Every
forward also draws a batch of demonstrations and adds lambda_IL x (bridge L1 + classifier CE), so
the in-distribution skill is held while PPO changes the out-of-distribution behaviour.

Shapes: B planning steps in the minibatch, K fine-tuned transitions, J = 1 + K decisions.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.objectives import LossModule

from rl_bridge import keys
from rl_bridge.actor import BridgeActor
from rl_bridge.config import param
from rl_bridge.ppo_math import clip_schedule, clipped_objective


@dataclass
class PPOLossConfig:
    clip_anchor: float = param(0.2, "clip range of the anchor choice's ratio", gt=0)
    clip_first: float = param(0.001, "clip range of the noisiest fine-tuned transition", gt=0)
    clip_last: float = param(0.01, "clip range of the last transition (geometric in between)", gt=0)
    value_coef: float = param(0.5, "weight of the critic's squared error", ge=0)
    entropy_coef: float = param(0.01, "weight of the anchor distribution's entropy bonus", ge=0)
    # 0.3: with stop-and-go in the demonstrations the term keeps PPO from pulling out past a
    # standing column from too close; at 0.1 one seed in three rear-ended in 2.5 % of its
    # stop-and-go episodes, at 0.3 none did (first benchmark: docs/history.md); on this one the
    # baselines sweep finds bridge-il0 ahead on stop-and-go (docs/results.md): not re-chosen yet
    il_coef: float = param(0.3, "lambda_IL: weight of the imitation loss on demonstrations", ge=0)
    normalize_advantage: bool = param(True, "z-score advantages within each minibatch")


class BridgePPOLoss(LossModule):
    """Returns loss_objective, loss_critic, loss_entropy, loss_il and per-decision diagnostics.

    `demos` yields demonstration TensorDicts (observation, expert_plan, temporal); None disables the
    imitation term (as does il_coef = 0).
    """

    def __init__(
        self,
        actor: BridgeActor,
        critic: TensorDictModule,
        cfg: PPOLossConfig,
        demos: Callable[[], TensorDictBase] | None = None,
    ) -> None:
        super().__init__()
        self.actor = actor
        self.critic = critic
        self.cfg = cfg
        self.demos = demos
        steps = clip_schedule(actor.finetune_steps, cfg.clip_first, cfg.clip_last)
        self.register_buffer("clip", torch.cat([torch.tensor([cfg.clip_anchor]), steps]))

    def forward(self, td: TensorDictBase) -> TensorDict:
        out: dict[str, torch.Tensor] = {}
        for branch in self.branches(td):
            out.update(branch())
        return TensorDict(out, batch_size=[])

    def branches(self, td: TensorDictBase) -> list[Callable[[], dict[str, torch.Tensor]]]:
        """The loss as two computations whose graphs meet only at parameters: the policy's PPO
        terms, and the critic's with the imitation term. The learner runs them on two threads.
        Each uses every parameter at most once, so a parameter's gradient is one sum from each,
        and two-term float sums commute: the gradients are one backward pass's, bit for bit
        (tests/test_learner.py). Only the second draws random numbers (the demonstrations and
        the bridge's noise), so the draws come in the same order as well."""
        return [functools.partial(self._policy_terms, td), functools.partial(self._side_terms, td)]

    def _policy_terms(self, td: TensorDictBase) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        log_prob, entropy = self.actor.evaluate(
            td.get(keys.OBSERVATION), td.get(keys.ANCHOR), td.get(keys.CHAIN)
        )
        advantage = td.get(keys.ADVANTAGE).reshape(-1)
        if cfg.normalize_advantage and advantage.numel() > 1:
            advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(1e-8)
        old_log_prob = td.get(keys.LOG_PROB)
        # The anchor is one decision and the chain another: each gets a full-weight term (the
        # chain's transitions averaged), so a long chain does not dilute the anchor's gradient.
        loss_chain, clip_c, kl_c = clipped_objective(
            log_prob[:, 1:], old_log_prob[:, 1:], advantage, self.clip[1:]
        )
        # Full diffusion makes no anchor decision: its constant-0 column is left out (n = 0).
        n = self.actor.planner.gen.anchor.decisions
        loss_anchor, clip_a, kl_a = clipped_objective(
            log_prob[:, :n], old_log_prob[:, :n], advantage, self.clip[:n]
        )
        return {
            "loss_objective": loss_anchor + loss_chain,
            "anchor_objective": loss_anchor.detach(),
            "chain_objective": loss_chain.detach(),
            "loss_entropy": -cfg.entropy_coef * entropy.mean(),
            "anchor_entropy": entropy.mean().detach(),
            "clip_fraction": torch.cat([clip_a, clip_c]),
            "approx_kl": torch.cat([kl_a, kl_c]),
        }

    def _side_terms(self, td: TensorDictBase) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        value = self.critic(td.select(keys.OBSERVATION).copy()).get(keys.VALUE).reshape(-1)
        target = td.get(keys.VALUE_TARGET).reshape(-1)
        out = {"loss_critic": cfg.value_coef * (value - target).square().mean()}
        if self.demos is not None and cfg.il_coef > 0:
            demo = self.demos()
            planner = self.actor.planner
            il = planner.il_loss(demo.get(keys.OBSERVATION), planner.target(demo))
            out["loss_il"] = cfg.il_coef * il["loss"]
            out["il_bridge"] = il["loss_bridge"].detach()
            out["il_cls"] = il["loss_cls"].detach()
        return out
