"""What every policy PPO can fine-tune implements (``Policy``), and what the PPO loop gets from it
(``PolicyKit``): the learner's actor, the critic, the loss, the optimiser and its checkpoint
state. A policy also loads its fine-tuned actor from a checkpoint for evaluation.

The kit is built from ``KitSettings``, the few settings a policy reads of a fine-tuning run
(not the run's whole config), and from the pretrained checkpoint it starts from (``Init``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.objectives import LossModule

from rl_bridge import keys
from rl_bridge.actor import ActorConfig, ValueNet
from rl_bridge.checkpoint import Checkpoint, load_checkpoint
from rl_bridge.config import from_dict
from rl_bridge.data import DemoDataset
from rl_bridge.errors import CheckpointError, ConfigError
from rl_bridge.gaussian import GaussianConfig
from rl_bridge.loss import PPOLossConfig
from rl_bridge.nets import NetConfig
from rl_bridge.policy import PlannerConfig, check_observation_layout


@dataclass(frozen=True)
class KitSettings:
    """What a policy reads of a fine-tuning run's config."""

    data: str | None  # demonstrations for the IL term (None: init's dataset)
    seed: int
    actor: ActorConfig
    loss: PPOLossConfig
    gaussian: GaussianConfig
    lr_actor: float
    lr_classifier: float | None
    demo_batch: int


@dataclass(frozen=True)
class Init:
    """The pretrained checkpoint a kit starts from: path, planner config, weights and dataset."""

    path: str | None
    planner_cfg: PlannerConfig
    state: dict[str, torch.Tensor]
    data: str | None

    @classmethod
    def load(cls, path: str) -> Init:
        ckpt = load_checkpoint(path, kind="pretrain")
        try:
            planner_cfg = from_dict(PlannerConfig, ckpt.config["planner"])
        except KeyError:
            raise CheckpointError(f"checkpoint {path} has no planner config") from None
        check_observation_layout(planner_cfg.net, path)
        return cls(path, planner_cfg, ckpt.model, ckpt.config.get("data"))

    @classmethod
    def none(cls) -> Init:
        """No checkpoint (``init: null``): the default planner's architecture, no weights."""
        return cls(None, PlannerConfig(), {}, None)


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
    extra: dict[str, Any]  # kept in the checkpoint: at least {"policy": its name}
    collect_actor: TensorDictModuleBase  # on the CPU: ``actor`` itself when that is there too
    decision: Callable[[int], str]  # the name of a plan's j-th decision, for the PPO figures
    bc_losses: list[float] = field(default_factory=list)

    def sync_collect_actor(self) -> None:
        """Copy the learner's weights into the collectors' CPU actor (a no-op when shared)."""
        if self.collect_actor is not self.actor:
            self.collect_actor.load_state_dict(
                {k: v.cpu() for k, v in self.actor.state_dict().items()}
            )


class Policy(ABC):
    """One method PPO fine-tunes; registered by name in ``rl_bridge.policies.POLICIES``."""

    name: ClassVar[str]
    starts_from_imitation: ClassVar[bool]  # whether its run starts from the imitation planner

    @abstractmethod
    def build_kit(
        self, settings: KitSettings, init: Init, device: torch.device, resume: bool
    ) -> PolicyKit:
        """The kit on ``device``; ``resume``: the loop restores its weights next."""

    @abstractmethod
    def load(self, ckpt: Checkpoint, path: Path | str) -> nn.Module:
        """A fine-tuning checkpoint's actor, which plans with ``act(obs, stochastic)``."""

    def clones_first(self, settings: Any) -> bool:
        """Whether a run of these fine-tuning settings (a ``FinetuneConfig``) starts with
        behaviour cloning, whose result it keeps as ``checkpoints/bc.pt`` before PPO."""
        return False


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


def demos(
    settings: KitSettings, init: Init, net: NetConfig, needed: bool, device: torch.device
) -> DemoSampler | None:
    """Demonstrations for the IL term (and behaviour cloning): ``data``, else init's dataset."""
    if not needed:
        return None
    data = settings.data or init.data
    if data is None:
        raise ConfigError("config key 'data': the IL term needs demonstrations; set data=DIR")
    return DemoSampler(data, settings.demo_batch, (net.n_tokens, net.n_features), device)


def critic(encoder: nn.Module, net: NetConfig) -> TensorDictModule:
    """The value network on the policy's scene encoder."""
    return TensorDictModule(
        ValueNet(encoder, net), in_keys=[keys.OBSERVATION], out_keys=[keys.VALUE]
    )
