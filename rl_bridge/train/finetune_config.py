"""The fine-tuning run's config (``FinetuneConfig``) and the learner's optimiser settings, at the
bottom of rl_bridge.train: the loop, the learner and the policy kits all read them, and none of
them is imported here."""

from __future__ import annotations

from dataclasses import dataclass, field

from rl_bridge.actor import ActorConfig
from rl_bridge.config import param
from rl_bridge.gaussian import GaussianConfig
from rl_bridge.loss import PPOLossConfig
from rl_bridge.policies import POLICIES
from rl_bridge.train.collection import CollectorConfig, TrainEnvConfig
from rl_bridge.train.validation import EvalConfig


@dataclass
class OptimConfig:
    lr_actor: float = param(1e-4, "AdamW learning rate of the scene encoder and denoiser", gt=0)
    lr_classifier: float | None = param(
        None, "AdamW learning rate of the anchor classifier (null: lr_actor)", gt=0
    )
    lr_critic: float = param(1e-3, "AdamW learning rate of the critic", gt=0)
    epochs: int = param(2, "PPO epochs per collected batch", ge=1)
    minibatch: int = param(64, "planning steps per PPO minibatch", ge=1)
    gamma: float = param(0.99, "discount per planning step (0.5 s)", gt=0, le=1)
    lmbda: float = param(0.95, "GAE lambda", ge=0, le=1)
    reward_scale: float = param(0.1, "multiplies rewards before GAE", gt=0)
    critic_warmup: int = param(3, "first iterations that train only the critic", ge=0)
    grad_clip: float = param(1.0, "max gradient norm of each network", gt=0)
    target_kl: float | None = param(
        None, "stop an iteration's PPO epochs once the anchor's approx KL passes this", gt=0
    )
    demo_batch: int = param(32, "demonstration frames per minibatch for the IL term", ge=1)
    nonfinite_patience: int = param(10, "non-finite updates in a row before the run stops", ge=1)


@dataclass
class FinetuneConfig:
    init: str | None = param(
        "runs/pretrain/checkpoints/best.pt",
        "pretrained checkpoint to start from; the Gaussian may leave it null (the default "
        "encoder architecture, and `data` for its demonstrations)",
    )
    data: str | None = param(None, "demonstrations for the IL term (default: init's dataset)")
    out: str = param("runs/finetune", "run directory")
    seed: int = param(0, "seed of the run; worker w uses seed + w")
    threads: int = param(
        1,
        "torch threads of the learner process and of each collector worker: at one the "
        "learner runs the loss's two branches on two threads (docs/speed.md)",
        ge=1,
    )
    adapt_threads: bool = param(
        False,
        "run learner updates at one thread while that is faster (another process keeps a core "
        "busy); false keeps `threads`, bit-reproducible whatever the machine's load",
    )
    device: str = param(
        "cpu",
        "the learner's device (networks, loss, optimiser); collectors and evaluation stay on "
        "the CPU. auto: cuda when torch sees a GPU, else cpu",
        choices=["cpu", "cuda", "auto"],
    )
    policy: str = param(
        "bridge",
        "the policy PPO trains: the pretrained bridge planner, or the Gaussian baseline "
        "(init's encoder architecture, or the default one without init; new weights; "
        "rl_bridge/gaussian.py)",
        choices=list(POLICIES),
    )
    actor: ActorConfig = field(default_factory=ActorConfig)
    gaussian: GaussianConfig = field(default_factory=GaussianConfig)
    loss: PPOLossConfig = field(default_factory=PPOLossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    env: TrainEnvConfig = field(default_factory=TrainEnvConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
