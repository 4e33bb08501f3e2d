"""The policy PPO fine-tunes, behind one interface (``PolicyKit``) whichever it is: the pretrained
bridge planner (rl_bridge.actor, rl_bridge.loss) or the Gaussian baseline (rl_bridge.gaussian,
torchrl's ClipPPOLoss). The kit's networks live on the learner's device; the collectors get a
CPU copy of its actor (``collect_actor``) that the learner refreshes after every update.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.objectives import LossModule
from tqdm import tqdm

from rl_bridge import keys
from rl_bridge.actor import BridgeActor, ValueNet
from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.config import from_dict, to_dict
from rl_bridge.data import DemoDataset
from rl_bridge.errors import CheckpointError, ConfigError
from rl_bridge.evaluate import check_observation_layout, planner_from_state
from rl_bridge.gaussian import GaussianPolicy, GaussianPPOLoss, behaviour_cloning, make_actor
from rl_bridge.loss import BridgePPOLoss
from rl_bridge.nets import NetConfig
from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.train.finetune_config import FinetuneConfig, OptimConfig
from rl_bridge.trajectory import Normalizer


@dataclass
class PolicyKit:
    """What the PPO loop needs of a policy: the learner's actor, the critic, the loss, the
    policy's parameters and optimiser, its part of a checkpoint, and the collectors' actor."""

    actor: TensorDictModuleBase
    critic: TensorDictModule
    loss: LossModule
    parameters: list[nn.Parameter]
    optimizer: torch.optim.Optimizer
    state: Callable[[], dict[str, dict]]  # the policy's part of a checkpoint's model
    load: Callable[[dict[str, dict]], object]  # ... and back (the critic is the loop's)
    extra: dict[str, Any]
    collect_actor: TensorDictModuleBase  # on the CPU: ``actor`` itself when that is there too
    # the name of the j-th decision of a plan, whose PPO figures are logged under it
    decision: Callable[[int], str] = lambda j: "anchor" if j == 0 else f"step_{j:02d}"
    bc_losses: list[float] = field(default_factory=list)

    def sync_collect_actor(self) -> None:
        """Copy the learner's weights into the collectors' CPU actor (a no-op when shared)."""
        if self.collect_actor is not self.actor:
            self.collect_actor.load_state_dict(
                {k: v.cpu() for k, v in self.actor.state_dict().items()}
            )


class DemoSampler:
    """Random demonstration batches for the IL regulariser (the training split's frames), on
    the learner's device; the indices come from the CPU generator, so a resume replays them."""

    def __init__(
        self, directory: str, batch: int, obs_shape: tuple[int, int], device: torch.device
    ) -> None:
        dataset = DemoDataset.load(directory)
        dataset.check_layout(obs_shape, 21)
        self.frames = dataset.frames.select(keys.OBSERVATION, "expert_plan", "temporal").to(device)
        self.batch = batch

    def __call__(self) -> TensorDictBase:
        idx = torch.randint(self.frames.batch_size[0], (self.batch,))
        return self.frames[idx.to(self.frames.device)]


def actor_optimizer(planner: BridgePlanner, cfg: OptimConfig) -> torch.optim.AdamW:
    """Two parameter groups: the anchor classifier makes the choice that waiting hinges on (a
    slow anchor or an overtaking one), so it may move faster than the bridge's denoiser."""
    classifier = list(planner.classifier.parameters())
    ids = {id(p) for p in classifier}
    rest = [p for p in planner.parameters() if id(p) not in ids]
    groups = [
        {"params": rest, "lr": cfg.lr_actor},
        {"params": classifier, "lr": cfg.lr_classifier or cfg.lr_actor},
    ]
    return torch.optim.AdamW(groups, weight_decay=0.0)


def _init_planner(path: str) -> tuple[dict, dict, str | None]:
    ckpt = load_checkpoint(path, kind="pretrain")
    try:
        planner_cfg = ckpt.config["planner"]
    except KeyError:
        raise CheckpointError(f"checkpoint {path} has no planner config") from None
    check_observation_layout(from_dict(NetConfig, planner_cfg.get("net", {})), path)
    return planner_cfg, ckpt.model, ckpt.config.get("data")


def _critic(encoder: nn.Module, net: NetConfig) -> TensorDictModule:
    return TensorDictModule(
        ValueNet(encoder, net), in_keys=[keys.OBSERVATION], out_keys=[keys.VALUE]
    )


def _demos(
    cfg: FinetuneConfig, init_data: str | None, net: NetConfig, needed: bool, device: torch.device
) -> DemoSampler | None:
    """Demonstrations for the IL term (and behaviour cloning): ``data``, else init's dataset."""
    if not needed:
        return None
    data = cfg.data or init_data
    if data is None:
        raise ConfigError("config key 'data': the IL term needs demonstrations; set data=DIR")
    return DemoSampler(data, cfg.optim.demo_batch, (net.n_tokens, net.n_features), device)


def _bridge_kit(
    cfg: FinetuneConfig, planner_cfg: PlannerConfig, state: dict, data, device: torch.device
) -> PolicyKit:
    planner = planner_from_state(planner_cfg, state, cfg.init)
    cpu_planner = copy.deepcopy(planner) if device.type != "cpu" else None
    planner.to(device)
    actor = BridgeActor(planner, cfg.actor).to(device)  # a frozen copy if not all steps tuned
    critic = _critic(planner.encoder, planner_cfg.net).to(device)
    demos = _demos(cfg, data, planner_cfg.net, cfg.loss.il_coef > 0, device)
    if cpu_planner is None:
        collect_actor = actor
    else:
        reference = None if actor.reference is None else copy.deepcopy(actor.reference).cpu()
        collect_actor = BridgeActor(cpu_planner, cfg.actor, reference=reference)

    def model_state() -> dict[str, dict]:
        model = {"planner": planner.state_dict()}
        if actor.reference is not None:
            model["reference"] = actor.reference.state_dict()
        return model

    return PolicyKit(
        actor,
        critic,
        BridgePPOLoss(actor, critic, cfg.loss, demos).to(device),
        list(planner.parameters()),
        actor_optimizer(planner, cfg.optim),
        model_state,
        lambda model: planner.load_state_dict(model["planner"]),
        {"planner_config": to_dict(planner_cfg)},
        collect_actor,
    )


def _gaussian_kit(
    cfg: FinetuneConfig, net: NetConfig, data, resume: bool, device: torch.device
) -> PolicyKit:
    g = cfg.gaussian
    policy = GaussianPolicy(net, g).to(device)
    demos = _demos(cfg, data, net, cfg.loss.il_coef > 0 or g.bc_epochs > 0, device)
    if demos is not None:
        policy.plan_scale.copy_(Normalizer.fit(demos.frames["expert_plan"].cpu()).std)
    bc_losses = []
    if g.bc_epochs and not resume:
        generator = torch.Generator().manual_seed(cfg.seed)
        bar = tqdm(total=g.bc_epochs, desc="behaviour cloning", unit="epoch")
        for epoch_loss in behaviour_cloning(policy, demos.frames, g, generator):
            bc_losses.append(epoch_loss)
            bar.update(1)
            bar.set_postfix(loss=f"{epoch_loss:.4f}")
        bar.close()
    # the actor's squashing box is read at construction, so each actor is built on its device
    actor = make_actor(policy)
    collect_actor = actor if device.type == "cpu" else make_actor(copy.deepcopy(policy).cpu())
    critic = _critic(policy.encoder, net).to(device)
    loss = GaussianPPOLoss(
        actor,
        critic,
        policy,
        g.clip,
        cfg.loss.entropy_coef,
        cfg.loss.value_coef,
        cfg.loss.il_coef,
        cfg.loss.normalize_advantage,
        demos if cfg.loss.il_coef > 0 else None,
    )

    return PolicyKit(
        actor,
        critic,
        loss,
        list(policy.parameters()),
        torch.optim.AdamW(policy.parameters(), lr=g.lr, weight_decay=0.0),
        lambda: {"gaussian": policy.state_dict()},
        lambda model: policy.load_state_dict(model["gaussian"]),
        {"policy": "gaussian", "net_config": to_dict(net), "gaussian_config": to_dict(g)},
        collect_actor,
        lambda j: "plan",  # one decision: the whole plan
        bc_losses,
    )


def build_policy(cfg: FinetuneConfig, device: torch.device, resume: bool = False) -> PolicyKit:
    """The policy of ``cfg.policy`` on ``device``; the init checkpoint gives the bridge its
    weights and the Gaussian its encoder's architecture (and, for both, the default
    demonstrations)."""
    planner_cfg_dict, init_state, init_data = _init_planner(cfg.init)
    planner_cfg = from_dict(PlannerConfig, planner_cfg_dict)
    if cfg.policy == "gaussian":
        return _gaussian_kit(cfg, planner_cfg.net, init_data, resume, device)
    return _bridge_kit(cfg, planner_cfg, init_state, init_data, device)
