"""The pretrained bridge planner as the PPO policy (rl_bridge.actor, rl_bridge.loss): the paper's
method, and what pretraining checkpoints hold."""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path

import torch

from rl_bridge.actor import ActorConfig, BridgeActor
from rl_bridge.checkpoint import Checkpoint
from rl_bridge.config import from_dict, to_dict
from rl_bridge.loss import BridgePPOLoss
from rl_bridge.optim import adamw
from rl_bridge.policies.base import (
    Init,
    KitSettings,
    Policy,
    PolicyKit,
    critic,
    demos,
)
from rl_bridge.policy import BridgePlanner, PlannerConfig, planner_from_state


def actor_optimizer(
    planner: BridgePlanner, lr: float, lr_classifier: float | None
) -> torch.optim.AdamW:
    """Two parameter groups: the anchor classifier makes the choice that waiting hinges on (a
    slow anchor or an overtaking one), so it may move faster than the bridge's denoiser."""
    classifier = list(planner.classifier.parameters())
    ids = {id(p) for p in classifier}
    rest = [p for p in planner.parameters() if id(p) not in ids]
    groups = [
        {"params": rest, "lr": lr},
        {"params": classifier, "lr": lr_classifier or lr},
    ]
    return adamw(groups, lr, weight_decay=0.0)


def decision_name(decisions: int) -> Callable[[int], str]:
    """Names of a plan's PPO columns: the anchor's (where the planner makes that decision), then
    the chain's fine-tuned steps from step_01. Full diffusion has no anchor column, so its
    column 0 is its first step."""
    return lambda j: "anchor" if j < decisions else f"step_{j - decisions + 1:02d}"


class BridgePolicy(Policy):
    name = "bridge"
    starts_from_imitation = True

    def build_kit(
        self, settings: KitSettings, init: Init, device: torch.device, resume: bool
    ) -> PolicyKit:
        planner = planner_from_state(init.planner_cfg, init.state, init.path)
        cpu_planner = copy.deepcopy(planner) if device.type != "cpu" else None
        planner.to(device)
        actor = BridgeActor(planner, settings.actor).to(device)  # a frozen copy if not all tuned
        value = critic(planner.encoder, init.planner_cfg.net).to(device)
        sampler = demos(settings, init, init.planner_cfg.net, settings.loss.il_coef > 0, device)
        if cpu_planner is None:
            collect_actor = actor
        else:
            reference = None if actor.reference is None else copy.deepcopy(actor.reference).cpu()
            collect_actor = BridgeActor(cpu_planner, settings.actor, reference=reference)

        def model_state() -> dict[str, dict]:
            model = {"planner": planner.state_dict()}
            if actor.reference is not None:
                model["reference"] = actor.reference.state_dict()
            return model

        return PolicyKit(
            actor,
            value,
            BridgePPOLoss(actor, value, settings.loss, sampler).to(device),
            list(planner.parameters()),
            actor_optimizer(planner, settings.lr_actor, settings.lr_classifier),
            model_state,
            lambda model: planner.load_state_dict(model["planner"]),
            {"policy": self.name, "planner_config": to_dict(init.planner_cfg)},
            collect_actor,
            decision_name(planner.gen.anchor.decisions),
        )

    def load(self, ckpt: Checkpoint, path: Path | str) -> BridgeActor:
        """A pretraining checkpoint's planner (every step deterministic and its own), or a
        fine-tuned one with the frozen copy of its first steps."""
        if ckpt.kind == "pretrain":
            planner_cfg = from_dict(PlannerConfig, ckpt.config["planner"])
            planner = planner_from_state(planner_cfg, ckpt.model, path)
            return BridgeActor(planner, ActorConfig(finetune_steps=None))
        planner_cfg = from_dict(PlannerConfig, ckpt.extra["planner_config"])
        actor_cfg = from_dict(ActorConfig, ckpt.config["actor"])
        planner = planner_from_state(planner_cfg, ckpt.model["planner"], path)
        reference = None
        if "reference" in ckpt.model:
            reference = planner_from_state(planner_cfg, ckpt.model["reference"], path)
        return BridgeActor(planner, actor_cfg, reference)
