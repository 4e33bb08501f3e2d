"""The Gaussian PPO baseline as the policy (rl_bridge.gaussian, torchrl's ClipPPOLoss): init's
encoder architecture with new weights, optionally warm-started by behaviour cloning."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from rl_bridge.checkpoint import Checkpoint
from rl_bridge.config import from_dict, to_dict
from rl_bridge.gaussian import (
    GaussianConfig,
    GaussianPolicy,
    GaussianPPOLoss,
    behaviour_cloning,
    make_actor,
)
from rl_bridge.nets import NetConfig
from rl_bridge.optim import adamw
from rl_bridge.policies.base import (
    Init,
    KitSettings,
    Policy,
    PolicyKit,
    critic,
    demos,
)
from rl_bridge.policy import check_observation_layout
from rl_bridge.trajectory import Normalizer


def _clone(policy: GaussianPolicy, frames, g: GaussianConfig, seed: int) -> list[float]:
    """Behaviour cloning's loss per epoch, with a progress bar."""
    losses = []
    bar = tqdm(total=g.bc_epochs, desc="behaviour cloning", unit="epoch")
    for epoch_loss in behaviour_cloning(policy, frames, g, torch.Generator().manual_seed(seed)):
        losses.append(epoch_loss)
        bar.update(1)
        bar.set_postfix(loss=f"{epoch_loss:.4f}")
    bar.close()
    return losses


class GaussianBaseline(Policy):
    name = "gaussian"
    starts_from_imitation = False

    def clones_first(self, settings: Any) -> bool:
        return settings.gaussian.bc_epochs > 0

    def build_kit(
        self, settings: KitSettings, init: Init, device: torch.device, resume: bool
    ) -> PolicyKit:
        g, net, loss_cfg = settings.gaussian, init.planner_cfg.net, settings.loss
        policy = GaussianPolicy(net, g).to(device)
        sampler = demos(settings, init, net, loss_cfg.il_coef > 0 or g.bc_epochs > 0, device)
        if sampler is not None:
            policy.plan_scale.copy_(Normalizer.fit(sampler.frames["expert_plan"].cpu()).std)
        bc_losses = (
            _clone(policy, sampler.frames, g, settings.seed) if g.bc_epochs and not resume else []
        )
        # the actor's squashing box is read at construction, so each actor is built on its device
        actor = make_actor(policy)
        collect_actor = actor if device.type == "cpu" else make_actor(copy.deepcopy(policy).cpu())
        value = critic(policy.encoder, net).to(device)
        loss = GaussianPPOLoss(
            actor,
            value,
            policy,
            g.clip,
            loss_cfg.entropy_coef,
            loss_cfg.value_coef,
            loss_cfg.il_coef,
            loss_cfg.normalize_advantage,
            sampler if loss_cfg.il_coef > 0 else None,
        )
        return PolicyKit(
            actor,
            value,
            loss,
            list(policy.parameters()),
            adamw(policy.parameters(), g.lr, weight_decay=0.0),
            lambda: {"gaussian": policy.state_dict()},
            lambda model: policy.load_state_dict(model["gaussian"]),
            {"policy": self.name, "net_config": to_dict(net), "gaussian_config": to_dict(g)},
            collect_actor,
            lambda j: "plan",  # one decision: the whole plan
            bc_losses,
        )

    def load(self, ckpt: Checkpoint, path: Path | str) -> GaussianPolicy:
        net = from_dict(NetConfig, ckpt.extra["net_config"])
        check_observation_layout(net, path)
        policy = GaussianPolicy(net, from_dict(GaussianConfig, ckpt.extra["gaussian_config"]))
        policy.load_state_dict(ckpt.model["gaussian"])
        return policy
