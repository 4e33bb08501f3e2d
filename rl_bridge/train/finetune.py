"""PPO post-training of a pretrained bridge planner on the overtaking families.

Wiring, in a fixed order: envs (a family mixture per worker, seeds from the RL-training range) ->
actor (the pretrained planner, a frozen copy for the steps not fine-tuned) -> critic (separate,
its encoder initialised from the planner's) -> loss (per-decision clipped PPO + IL regulariser)
-> collector (torchrl MultiSyncCollector, synchronous) -> GAE at the planning step -> PPO epochs
over minibatches drawn without replacement. The first iterations train only the critic.
``policy=gaussian`` swaps the actor and loss for the Gaussian baseline (rl_bridge.gaussian,
torchrl's ClipPPOLoss) behind the same ``PolicyKit``; everything else is shared.
Evaluation is deterministic, on validation seeds (disjoint from evaluate.py's evaluation seeds,
so choosing best.pt does not bias the final evaluation), and loads the checkpoint just written,
so it measures the same weights and procedure as ``scripts/evaluate.py --checkpoint``.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.collectors import MultiSyncCollector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import EnvBase, RewardSum, SerialEnv, TransformedEnv
from torchrl.objectives import LossModule
from torchrl.objectives.value import GAE
from torchrl.record.loggers import TensorboardLogger
from tqdm import tqdm

from envs.mixture import make_mixed_torchrl_env
from envs.rollout import evaluate as evaluate_families
from envs.scenario import ScenarioError, family_name, with_reward
from envs.seeds import SEED_RANGES
from rl_bridge import keys
from rl_bridge.actor import ActorConfig, BridgeActor, ValueNet
from rl_bridge.checkpoint import (
    Checkpoint,
    capture_rng,
    load_checkpoint,
    restore_rng,
    save_checkpoint,
)
from rl_bridge.config import from_dict, param, save_config, to_dict
from rl_bridge.data import DemoDataset
from rl_bridge.errors import CheckpointError, ConfigError, UserError
from rl_bridge.evaluate import CheckpointPlanner, planner_from_state
from rl_bridge.families import TRAINABLE, load_families
from rl_bridge.gaussian import (
    GaussianConfig,
    GaussianPolicy,
    GaussianPPOLoss,
    behaviour_cloning,
    make_actor,
)
from rl_bridge.loss import BridgePPOLoss, PPOLossConfig
from rl_bridge.nets import NetConfig
from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.ppo_math import explained_variance
from rl_bridge.train.common import NonFiniteGuard, seed_everything
from rl_bridge.trajectory import Normalizer

CHECKPOINT_KIND = "finetune"
# Training-time evaluations choose best.pt, so they run on seeds of their own: the "eval" seeds of
# scripts/evaluate.py then measure the chosen checkpoint on episodes that played no part in it.
VALIDATION_SEEDS = "validation"


class CollectorError(UserError):
    """A collector worker died or stopped answering: the run stops with its progress saved."""


@dataclass
class TrainEnvConfig:
    families: list[str] = param(
        ["oncoming", "clear", "parked"], "training families, names or YAML paths (no held_out)"
    )
    weights: list[float] = param([0.6, 0.2, 0.2], "share of episodes of each family")
    reward: dict[str, float] = param(
        {}, "reward weights overriding every training family's (env.reward.collision=-20)"
    )
    control_steps: int = param(5, "control steps per plan (10 Hz control, 2 Hz plans)", ge=1)
    envs_per_worker: int = param(8, "envs each collector worker steps in series", ge=1)


@dataclass
class CollectorConfig:
    workers: int = param(2, "collector worker processes (synchronous)", ge=1)
    frames_per_batch: int = param(640, "planning steps per PPO iteration, all workers", ge=2)
    total_frames: int = param(128_000, "planning steps of the whole run", ge=2)


@dataclass
class OptimConfig:
    lr_actor: float = param(3e-5, "AdamW learning rate of the scene encoder and denoiser", gt=0)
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
class EvalConfig:
    every: int = param(20, "PPO iterations between evaluations (and at the end)", ge=1)
    episodes: int = param(50, "evaluation episodes per family", ge=1)
    families: list[str] = param(
        ["oncoming", "clear", "parked"],
        "families evaluated during training (names or YAML paths; held-out ones are left to "
        "evaluate.py, and only training families choose best.pt)",
    )
    workers: int = param(2, "evaluation worker processes", ge=1)


@dataclass
class FinetuneConfig:
    init: str = param("runs/pretrain/checkpoints/best.pt", "pretrained checkpoint to start from")
    data: str | None = param(None, "demonstrations for the IL term (default: init's dataset)")
    out: str = param("runs/finetune", "run directory")
    seed: int = param(0, "seed of the run; worker w uses seed + w")
    threads: int = param(
        2,
        "torch threads of the learner process: its update runs while the collector workers "
        "wait, so 2 uses both cores of a 2-core CPU; set 1 when another job shares the CPU",
        ge=1,
    )
    policy: str = param(
        "bridge",
        "the policy PPO trains: the pretrained bridge planner, or the Gaussian baseline "
        "(init's encoder architecture, new weights; rl_bridge/gaussian.py)",
        choices=["bridge", "gaussian"],
    )
    actor: ActorConfig = field(default_factory=ActorConfig)
    gaussian: GaussianConfig = field(default_factory=GaussianConfig)
    loss: PPOLossConfig = field(default_factory=PPOLossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    env: TrainEnvConfig = field(default_factory=TrainEnvConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)


def check_config(cfg: FinetuneConfig) -> None:
    train = load_families(cfg.env.families, "env.families", roles=TRAINABLE)
    load_families(cfg.eval.families, "eval.families")
    try:
        for scenario in train:
            with_reward(scenario, cfg.env.reward)
    except ScenarioError as exc:
        raise ConfigError(f"config key 'env.reward': {exc}") from None
    if not {family_name(f) for f in cfg.eval.families} & {s.name for s in train}:
        raise ConfigError(
            "config key 'eval.families': evaluate at least one training family "
            f"({', '.join(cfg.env.families)}); they choose best.pt"
        )
    if len(cfg.env.weights) != len(cfg.env.families):
        raise ConfigError(
            f"config key 'env.weights': {len(cfg.env.weights)} weights for "
            f"{len(cfg.env.families)} families"
        )


def make_env(
    cfg: TrainEnvConfig, worker: int, seed: int, n_workers: int, start_frames: int = 0
) -> EnvBase:
    """Worker `worker`'s envs, stepped in series so the policy plans for all of them in one batch
    (a plan costs about the same at batch 1 and batch 8); each env has its own slice of the
    RL-training seeds, and episode returns are summed (``episode_reward``).

    It runs in the worker process and seeds that process's torch generator, from which the
    policy samples anchors and bridge noise, so the same config and seed give the same run. A run
    resumed at ``start_frames`` reseeds from that count: it is reproducible, but it is not
    bit-identical to the same run left uninterrupted (nor are its envs mid-episode).
    """
    state = np.random.SeedSequence([seed, worker, start_frames]).generate_state(1)
    torch.manual_seed(int(state[0]))
    train = SEED_RANGES["rl_train"]
    n_envs = n_workers * cfg.envs_per_worker
    per_env = len(train) // n_envs
    offset = (seed * 7_919) % per_env

    def one(i: int) -> EnvBase:
        first = train.start + i * per_env + offset
        seeds = range(first, train.start + (i + 1) * per_env)
        return make_mixed_torchrl_env(
            cfg.families, cfg.weights, seeds[0], cfg.control_steps, seeds[1:], reward=cfg.reward
        )

    fns = [
        functools.partial(one, worker * cfg.envs_per_worker + j) for j in range(cfg.envs_per_worker)
    ]
    return TransformedEnv(SerialEnv(cfg.envs_per_worker, fns), RewardSum())


def selection_score(results: dict[str, dict[str, float]], train_families: list[str]) -> float:
    """Mean evaluation success over the training families, which picks ``best.pt``.

    Other evaluated families (held-out ones: oncoming-hard) are logged but never choose it,
    so their numbers stay a test of generalisation.
    """
    names = [family_name(f) for f in train_families]
    picked = [results[f]["success_rate"] for f in names if f in results]
    return sum(picked) / len(picked)


def _actor_optimizer(planner: BridgePlanner, cfg: OptimConfig) -> torch.optim.AdamW:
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


def _init_planner(path: str) -> tuple[PlannerConfig, dict, str | None]:
    ckpt = load_checkpoint(path, kind="pretrain")
    try:
        planner_cfg = ckpt.config["planner"]
    except KeyError:
        raise CheckpointError(f"checkpoint {path} has no planner config") from None
    return planner_cfg, ckpt.model, ckpt.config.get("data")


class _DemoSampler:
    """Random demonstration batches for the IL regulariser (the training split's frames)."""

    def __init__(self, directory: str, batch: int, obs_shape: tuple[int, int]) -> None:
        dataset = DemoDataset.load(directory)
        dataset.check_layout(obs_shape, 21)
        self.frames = dataset.frames
        self.batch = batch

    def __call__(self) -> TensorDictBase:
        idx = torch.randint(self.frames.batch_size[0], (self.batch,))
        return self.frames[idx].select(keys.OBSERVATION, "expert_plan")


def _batches(collector: MultiSyncCollector) -> Iterator[TensorDictBase]:
    """The collector's batches; a failed worker (torchrl raises RuntimeError) -> CollectorError."""
    batches = iter(collector)
    while True:
        try:
            batch = next(batches)
        except StopIteration:
            return
        except RuntimeError as exc:  # e.g. "At least one process failed: worker 0 (exit code -9)."
            reason = str(exc).splitlines()[0].split(". ")[0].rstrip(".")
            raise CollectorError(f"a collector worker failed ({reason})") from None
        yield batch


def _log_batch(
    logger: TensorboardLogger, batch: TensorDictBase, step: int, families: list[str]
) -> None:
    """Episode return and success per family (``families``: the mixture's, in its order, as
    ``family_id`` counts them) from the episodes that ended in this batch."""
    done = batch.get(("next", keys.DONE)).reshape(-1)
    if not done.any():
        return
    ret = batch.get(("next", "episode_reward")).reshape(-1)[done]
    success = batch.get(("next", "success")).reshape(-1)[done].float()
    family = batch.get(("next", "family_id")).reshape(-1)[done]
    logger.log_scalar("train/episode_return", ret.mean().item(), step)
    logger.log_scalar("train/success", success.mean().item(), step)
    logger.log_scalar("train/episodes", int(done.sum()), step)
    for i, name in enumerate(map(family_name, families)):
        mask = family == i
        if mask.any():
            logger.log_scalar(f"train/success_{name}", success[mask].mean().item(), step)
    for term in batch.get(("next", "rewards")).keys():  # noqa: SIM118 (iterating a TensorDict walks its batch)
        value = batch.get(("next", "rewards", term)).float().sum() / done.sum()
        logger.log_scalar(f"reward_terms/{term}", value.item(), step)


@dataclass
class PolicyKit:
    """What the PPO loop needs of a policy, whichever it is: the collector's actor, the critic,
    the loss, the policy's parameters and optimiser, and its part of a checkpoint."""

    actor: TensorDictModuleBase
    critic: TensorDictModule
    loss: LossModule
    parameters: list[nn.Parameter]
    optimizer: torch.optim.Optimizer
    state: Callable[[], dict[str, dict]]  # the policy's part of a checkpoint's model
    load: Callable[[dict[str, dict]], object]  # ... and back (the critic is the loop's)
    extra: dict[str, Any]
    bc_losses: list[float] = field(default_factory=list)


def _critic(encoder: nn.Module, net: NetConfig) -> TensorDictModule:
    return TensorDictModule(
        ValueNet(encoder, net), in_keys=[keys.OBSERVATION], out_keys=[keys.VALUE]
    )


def _demos(
    cfg: FinetuneConfig, init_data: str | None, net: NetConfig, needed: bool
) -> _DemoSampler | None:
    """Demonstrations for the IL term (and behaviour cloning): ``data``, else init's dataset."""
    if not needed:
        return None
    data = cfg.data or init_data
    if data is None:
        raise ConfigError("config key 'data': the IL term needs demonstrations; set data=DIR")
    return _DemoSampler(data, cfg.optim.demo_batch, (net.n_tokens, net.n_features))


def _bridge_kit(cfg: FinetuneConfig, planner_cfg: PlannerConfig, state: dict, data) -> PolicyKit:
    planner = planner_from_state(planner_cfg, state, cfg.init)
    actor = BridgeActor(planner, cfg.actor)  # holds a frozen copy if not all steps are tuned
    critic = _critic(planner.encoder, planner_cfg.net)
    demos = _demos(cfg, data, planner_cfg.net, cfg.loss.il_coef > 0)

    def model_state() -> dict[str, dict]:
        model = {"planner": planner.state_dict()}
        if actor.reference is not None:
            model["reference"] = actor.reference.state_dict()
        return model

    return PolicyKit(
        actor,
        critic,
        BridgePPOLoss(actor, critic, cfg.loss, demos),
        list(planner.parameters()),
        _actor_optimizer(planner, cfg.optim),
        model_state,
        lambda model: planner.load_state_dict(model["planner"]),
        {"planner_config": to_dict(planner_cfg)},
    )


def _gaussian_kit(cfg: FinetuneConfig, net: NetConfig, data, resume: bool) -> PolicyKit:
    g = cfg.gaussian
    policy = GaussianPolicy(net, g)
    demos = _demos(cfg, data, net, cfg.loss.il_coef > 0 or g.bc_epochs > 0)
    if demos is not None:
        policy.plan_scale.copy_(Normalizer.fit(demos.frames["expert_plan"]).std)
    bc_losses = []
    if g.bc_epochs and not resume:
        frames = demos.frames.select(keys.OBSERVATION, "expert_plan")
        generator = torch.Generator().manual_seed(cfg.seed)
        bar = tqdm(total=g.bc_epochs, desc="behaviour cloning", unit="epoch")
        for epoch_loss in behaviour_cloning(policy, frames, g, generator):
            bc_losses.append(epoch_loss)
            bar.update(1)
            bar.set_postfix(loss=f"{epoch_loss:.4f}")
        bar.close()
    actor = make_actor(policy)
    critic = _critic(policy.encoder, net)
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
        bc_losses,
    )


def build_policy(cfg: FinetuneConfig, resume: bool = False) -> PolicyKit:
    """The policy of ``cfg.policy``; the init checkpoint gives the bridge its weights and the
    Gaussian its encoder's architecture (and, for both, the default demonstrations)."""
    planner_cfg_dict, init_state, init_data = _init_planner(cfg.init)
    planner_cfg = from_dict(PlannerConfig, planner_cfg_dict)
    if cfg.policy == "gaussian":
        return _gaussian_kit(cfg, planner_cfg.net, init_data, resume)
    return _bridge_kit(cfg, planner_cfg, init_state, init_data)


def finetune(cfg: FinetuneConfig, resume: bool = False) -> Path:
    """Run (or resume) PPO fine-tuning; returns the path of the best checkpoint."""
    start = time.monotonic()
    check_config(cfg)
    torch.set_num_threads(cfg.threads)
    run = Path(cfg.out)
    last_path, best_path = run / "checkpoints" / "last.pt", run / "checkpoints" / "best.pt"
    if not resume and last_path.exists():
        raise ConfigError(f"{run} already holds a run; pass --resume or choose another out=DIR")
    seed_everything(cfg.seed)

    kit = build_policy(cfg, resume)
    actor, critic, actor_opt = kit.actor, kit.critic, kit.optimizer
    critic_opt = torch.optim.AdamW(critic.parameters(), lr=cfg.optim.lr_critic, weight_decay=0.0)
    gae = GAE(gamma=cfg.optim.gamma, lmbda=cfg.optim.lmbda, value_network=critic)
    counters = {"iteration": 0, "frames": 0}
    elapsed_before = 0.0  # wall time of the earlier sessions of a resumed run
    best = -1.0
    if resume:
        if not last_path.exists():
            raise CheckpointError(f"--resume: {last_path} does not exist")
        ckpt = load_checkpoint(last_path, kind=CHECKPOINT_KIND)
        kit.load(ckpt.model)
        critic.module.load_state_dict(ckpt.model["critic"])
        actor_opt.load_state_dict(ckpt.optimizer["actor"])
        critic_opt.load_state_dict(ckpt.optimizer["critic"])
        counters.update(ckpt.counters)
        best = ckpt.extra["best_success"]
        elapsed_before = ckpt.extra.get("elapsed_s", 0.0)
        restore_rng(ckpt.rng)
    save_config(cfg, run)
    logger = TensorboardLogger(exp_name="tensorboard", log_dir=str(run))
    for epoch, value in enumerate(kit.bc_losses, 1):
        logger.log_scalar("bc/regression_loss", value, epoch)

    def elapsed_s() -> float:
        return elapsed_before + time.monotonic() - start

    def checkpoint(path: Path, evaluation: dict | None = None) -> None:
        model = {**kit.state(), "critic": critic.module.state_dict()}
        save_checkpoint(
            path,
            Checkpoint(
                kind=CHECKPOINT_KIND,
                model=model,
                optimizer={"actor": actor_opt.state_dict(), "critic": critic_opt.state_dict()},
                counters=dict(counters),
                rng=capture_rng(),
                config=to_dict(cfg),
                extra={
                    **kit.extra,
                    "best_success": best,
                    "elapsed_s": elapsed_s(),
                    "eval": evaluation or {},
                },
            ),
        )

    def evaluate_now() -> dict[str, dict[str, float]]:
        checkpoint(last_path)
        return evaluate_families(
            functools.partial(CheckpointPlanner, str(last_path)),
            cfg.eval.families,
            cfg.eval.episodes,
            seed_stage=VALIDATION_SEEDS,
            workers=cfg.eval.workers,
            control_steps=cfg.env.control_steps,
        )

    n = cfg.collector.workers
    collector = MultiSyncCollector(
        [
            functools.partial(make_env, cfg.env, w, cfg.seed, n, counters["frames"])
            for w in range(n)
        ],
        actor,
        frames_per_batch=cfg.collector.frames_per_batch,
        total_frames=max(cfg.collector.total_frames - counters["frames"], 1),
        num_threads=cfg.threads,  # torchrl sets this process's threads to it; workers get 1
    )
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(cfg.collector.frames_per_batch),
        sampler=SamplerWithoutReplacement(),
        batch_size=cfg.optim.minibatch,
    )
    guard = NonFiniteGuard(cfg.optim.nonfinite_patience)
    n_iters = -(-cfg.collector.total_frames // cfg.collector.frames_per_batch)
    bar = tqdm(total=n_iters, initial=counters["iteration"], desc="finetune", unit="iter")
    tick = time.monotonic()
    try:
        for batch in _batches(collector):
            counters["iteration"] += 1
            counters["frames"] += batch.numel()
            it, step = counters["iteration"], counters["frames"]
            collect_s = time.monotonic() - tick
            _log_batch(logger, batch, step, cfg.env.families)
            batch.set(
                ("next", keys.REWARD), batch.get(("next", keys.REWARD)) * cfg.optim.reward_scale
            )
            with torch.no_grad():
                gae(batch)
            flat = batch.reshape(-1)
            warmup = it <= cfg.optim.critic_warmup
            learn_tick = time.monotonic()
            stats = _ppo_epochs(flat, buffer, kit, critic_opt, guard, cfg, warmup)
            collector.update_policy_weights_()
            learn_s = time.monotonic() - learn_tick
            with torch.no_grad():
                values = critic(flat.select(keys.OBSERVATION).copy()).get(keys.VALUE)
            stats["explained_variance"] = explained_variance(
                values.reshape(-1), flat.get(keys.VALUE_TARGET).reshape(-1)
            )
            _log_stats(logger, stats, cfg, step)
            logger.log_scalar("train/env_steps_per_s", batch.numel() / collect_s, step)
            logger.log_scalar(
                "train/control_steps_per_s", batch.numel() * cfg.env.control_steps / collect_s, step
            )
            logger.log_scalar("time/collect_s", collect_s, step)
            logger.log_scalar("time/learn_s", learn_s, step)
            if it % cfg.eval.every == 0 or counters["frames"] >= cfg.collector.total_frames:
                eval_tick = time.monotonic()
                results = evaluate_now()
                logger.log_scalar("time/eval_s", time.monotonic() - eval_tick, step)
                score = selection_score(results, cfg.env.families)
                for fam, r in results.items():
                    for metric in ("success_rate", "driving_score", "collision_rate"):
                        logger.log_scalar(f"eval/{metric}_{fam}", r[metric], step)
                logger.log_scalar("eval/mean_success", score, step)
                if score >= best:  # a tie goes to the later, longer-trained weights
                    best = score
                    checkpoint(best_path, results)
                bar.write(
                    f"iter {it} frames {step}: eval success "
                    + ", ".join(f"{f} {r['success_rate']:.2f}" for f, r in results.items())
                )
            logger.log_scalar("time/elapsed_s", elapsed_s(), step)
            checkpoint(last_path)
            bar.update(1)
            bar.set_postfix(
                kl=f"{stats['approx_kl_mean']:.2e}", ev=f"{stats['explained_variance']:.2f}"
            )
            tick = time.monotonic()
    except CollectorError as exc:
        checkpoint(last_path)
        raise CollectorError(
            f"{exc}; the run is saved in {last_path} (iteration {counters['iteration']}), "
            "continue it with --resume"
        ) from None
    finally:
        collector.shutdown()
        bar.close()
        logger.experiment.flush()
    if not best_path.exists():
        checkpoint(best_path)
    return best_path


def _ppo_epochs(
    flat: TensorDictBase,
    buffer: ReplayBuffer,
    kit: PolicyKit,
    critic_opt: torch.optim.Optimizer,
    guard: NonFiniteGuard,
    cfg: FinetuneConfig,
    warmup: bool,
) -> dict[str, torch.Tensor | float]:
    """PPO epochs over one batch; returns the mean of every loss and diagnostic."""
    loss_module, actor_opt = kit.loss, kit.optimizer
    sums: dict[str, torch.Tensor] = {}
    count = 0
    n_mb = max(flat.numel() // cfg.optim.minibatch, 1)
    stop = False
    for _ in range(cfg.optim.epochs):
        if stop:
            break
        buffer.empty()
        buffer.extend(flat)
        for _ in range(n_mb):
            mb = buffer.sample()
            out = loss_module(mb)
            critic_loss = out["loss_critic"]
            actor_loss = out["loss_objective"] + out["loss_entropy"]
            if "loss_il" in out:
                actor_loss = actor_loss + out["loss_il"]
            actor_opt.zero_grad(set_to_none=True)
            critic_opt.zero_grad(set_to_none=True)
            (critic_loss if warmup else critic_loss + actor_loss).backward()
            groups = [loss_module.critic.parameters()]
            if not warmup:
                groups.append(kit.parameters)
            if guard.check_groups(critic_loss + actor_loss.detach(), groups, cfg.optim.grad_clip):
                critic_opt.step()
                if not warmup:
                    actor_opt.step()
            for k, v in out.items():
                sums[k] = sums.get(k, 0) + v.detach()
            norms = guard.last_grad_norms
            sums["grad_norm_critic"] = sums.get("grad_norm_critic", 0) + torch.tensor(norms[0])
            if not warmup:
                sums["grad_norm_actor"] = sums.get("grad_norm_actor", 0) + torch.tensor(norms[1])
            count += 1
            target = cfg.optim.target_kl
            if not warmup and target is not None and float(out["approx_kl"][0]) > target:
                stop = True
                break
    stats: dict[str, torch.Tensor | float] = {k: v / count for k, v in sums.items()}
    stats["approx_kl_mean"] = float(stats["approx_kl"].mean())
    stats["skipped_updates"] = guard.skipped
    stats["warmup"] = float(warmup)
    stats["minibatches"] = count
    return stats


def _log_stats(logger: TensorboardLogger, stats: dict, cfg: FinetuneConfig, step: int) -> None:
    for k, v in stats.items():
        if isinstance(v, torch.Tensor) and v.ndim == 1:
            for j, x in enumerate(v.tolist()):
                name = "anchor" if j == 0 else f"step_{j:02d}"
                if cfg.policy == "gaussian":
                    name = "plan"
                logger.log_scalar(f"ppo/{k}/{name}", x, step)
        else:
            group = "losses" if k.startswith("loss") else "train"
            logger.log_scalar(f"{group}/{k}", float(v), step)
    logger.log_scalar("train/min_std_sample", cfg.actor.min_std_sample, step)
    logger.log_scalar("train/min_std_logprob", cfg.actor.min_std_logprob, step)
