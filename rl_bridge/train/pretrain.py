"""Imitation pretraining of the bridge planner (paper Alg. 1) on expert demonstrations.

Fits the plan normalisation and the K anchors on the training episodes, then trains encoder,
denoiser and classifier with L1 bridge loss + nearest-anchor cross-entropy (weights 1 and 1),
AdamW and cosine annealing with warm restarts. Checkpoints at every epoch end (``last``) and at
the best validation loss (``best``), never from a model whose validation loss is NaN/inf (a run
that diverged keeps its last good checkpoint); ``resume`` continues from ``last`` with optimiser,
scheduler, counters and RNG states restored, so an interrupted run ends where an uninterrupted
one would. An update skipped as non-finite is logged at once (``train/skipped_updates``).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.record.loggers import TensorboardLogger
from tqdm import tqdm

from rl_bridge.anchors import fit_anchors, nearest_anchor
from rl_bridge.checkpoint import (
    Checkpoint,
    capture_rng,
    load_checkpoint,
    restore_rng,
    same_architecture,
    save_checkpoint,
)
from rl_bridge.config import from_dict, param, save_config, to_dict
from rl_bridge.data import DemoDataset, minibatches
from rl_bridge.errors import CheckpointError, ConfigError
from rl_bridge.optim import adamw
from rl_bridge.policy import BridgePlanner, PlannerConfig, demo_target, planner_from_state
from rl_bridge.train.augment import swap_ego_motion
from rl_bridge.train.common import NonFiniteGuard, seed_everything
from rl_bridge.train.threads import ThreadTuner
from rl_bridge.trajectory import PLAN_DIM, Normalizer

CHECKPOINT_KIND = "pretrain"


@dataclass
class PretrainOptimConfig:
    lr: float = param(2e-3, "AdamW learning rate (the paper's 3e-4 under-fits here)", gt=0)
    weight_decay: float = param(1e-2, "AdamW weight decay", ge=0)
    batch_size: int = param(256, "demonstration frames per update", ge=1)
    epochs: int = param(14, "passes over the training frames (14: one cosine cycle)", ge=1)
    t0: int = param(14, "epochs of the first cosine cycle (CosineAnnealingWarmRestarts T_0)", ge=1)
    t_mult: int = param(1, "growth of each next cycle (T_mult)", ge=1)
    grad_clip: float = param(1.0, "max gradient norm", gt=0)
    nonfinite_patience: int = param(10, "non-finite updates in a row before the run stops", ge=1)


@dataclass
class PretrainConfig:
    data: str = param("runs/demos", "demonstration dataset directory (collect_demos.py out=)")
    aggregate: list[str] = param([], "more datasets trained on with data (aggregation rounds)")
    init: str | None = param(
        None, "warm start from this pretraining checkpoint: its anchors, normalisation, weights"
    )
    out: str = param("runs/pretrain", "run directory")
    seed: int = param(0, "seed of the split, anchors, initialisation and batches")
    val_fraction: float = param(0.1, "share of episodes held out for validation", gt=0, lt=1)
    threads: int = param(
        2, "torch CPU threads (2 on an idle 2-core CPU; 1 when other processes share it)", ge=1
    )
    adapt_threads: bool = param(
        True,
        "run updates at one thread while that is faster (another process keeps a core busy); "
        "false keeps `threads`, bit-reproducible whatever the machine's load",
    )
    log_every: int = param(20, "updates between TensorBoard training scalars", ge=1)
    val_batch: int = param(1024, "validation frames per forward pass", ge=1)
    val_plan_frames: int = param(
        1024, "validation frames whose deterministic plan is scored (ADE, FDE, speed error)", ge=1
    )
    ego_motion_swap: float = param(
        0.3,
        "share of training frames given another frame's ego speed and acceleration (against "
        "copycat inertia, rl_bridge/train/augment.py); validation frames are never changed",
        ge=0,
        le=1,
    )
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    optim: PretrainOptimConfig = field(default_factory=PretrainOptimConfig)


def _build(cfg: PretrainConfig, train: TensorDict) -> BridgePlanner:
    if cfg.init is not None:
        return _warm_start(cfg)
    targets = demo_target(train, cfg.planner.plan_space)
    normalizer = Normalizer.fit(targets)
    k = cfg.planner.n_anchors
    if train.batch_size[0] < k:
        raise ConfigError(
            f"config key 'planner.n_anchors': {k} anchors need at least as many training "
            f"frames, the dataset has {train.batch_size[0]}"
        )
    anchors = fit_anchors(normalizer.normalize(targets), k, cfg.seed, **_stops(cfg, targets))
    return BridgePlanner(cfg.planner, anchors, normalizer)


def _stops(cfg: PretrainConfig, targets: torch.Tensor) -> dict:
    """fit_anchors' stop arguments: which raw plans (N, D) are stops, and how many anchors."""
    n_stops = cfg.planner.stop_anchors
    if not n_stops:
        return {}
    if cfg.planner.plan_space != "geometric":
        raise ConfigError(
            "config key 'planner.stop_anchors' needs plan_space geometric (a target speed), "
            f"got {cfg.planner.plan_space!r}; set it to 0"
        )
    stops = targets[:, -1] < cfg.planner.stop_speed
    if n_stops >= cfg.planner.n_anchors or int(stops.sum()) < n_stops:
        raise ConfigError(
            f"config key 'planner.stop_anchors': {n_stops} must be below n_anchors "
            f"({cfg.planner.n_anchors}) and at most the training plans below stop_speed "
            f"{cfg.planner.stop_speed} m/s ({int(stops.sum())})"
        )
    return {"stops": stops, "n_stops": n_stops}


def _warm_start(cfg: PretrainConfig) -> BridgePlanner:
    """The planner of ``cfg.init``; anchors and normalisation stay those it was trained with."""
    ckpt = load_checkpoint(cfg.init, kind=CHECKPOINT_KIND)
    saved = ckpt.config.get("planner")
    # through from_dict, so a checkpoint saved before a planner option existed reads as its default
    if saved is None or to_dict(from_dict(PlannerConfig, saved)) != to_dict(cfg.planner):
        raise ConfigError(
            f"config key 'planner' differs from the planner of init={cfg.init}; a warm start "
            "keeps the checkpoint's planner config (anchors, plan layout, network sizes)"
        )
    return planner_from_state(cfg.planner, ckpt.model, cfg.init)


@torch.no_grad()
def validate(
    planner: BridgePlanner, frames: TensorDict, batch: int, plan_frames: int
) -> dict[str, float]:
    """Losses (fixed noise) and the classifier's top-1/top-3 accuracy, where there is one (full
    diffusion has none, and a 0 would read as a result), over every validation frame; plan
    ADE/FDE [m] and speed error over a fixed random subset of ``plan_frames`` of them, since
    each deterministic plan runs the whole chain and would cost most of the pass."""
    planner.eval()
    gen = torch.Generator().manual_seed(0)
    n = frames.batch_size[0]
    scored = torch.zeros(n, dtype=torch.bool)
    scored[torch.randperm(n, generator=torch.Generator().manual_seed(0))[:plan_frames]] = True
    sums: dict[str, float] = {}
    for start in range(0, n, batch):
        part = frames[start : start + batch]
        obs, expert = part["observation"], part["expert_plan"]
        targets = planner.target(part)
        losses = planner.il_loss(obs, targets, generator=gen)
        stats = {k: losses[k] * len(part) for k in ("loss", "loss_bridge", "loss_cls")}
        if "anchor_logits" in losses:  # a classifier to score (full diffusion has none)
            target = nearest_anchor(planner.normalize(targets), planner.anchors)
            top3 = losses["anchor_logits"].topk(min(3, planner.cfg.n_anchors), dim=-1).indices
            stats["top1"] = (top3[:, 0] == target).float().sum()
            stats["top3"] = (top3 == target.unsqueeze(-1)).any(-1).float().sum()
        pick = scored[start : start + batch]
        if pick.any():
            plan = planner.plan(obs[pick])
            dist = (plan[:, :-1] - expert[pick][:, :-1]).reshape(-1, PLAN_DIM // 2, 2).norm(dim=-1)
            stats["ade"] = dist.mean(-1).sum()
            stats["fde"] = dist[:, -1].sum()
            stats["speed_error"] = (plan[:, -1] - expert[pick][:, -1]).abs().sum()
        for k, v in stats.items():
            sums[k] = sums.get(k, 0.0) + float(v)
    planner.train()
    planned = int(scored.sum())
    return {k: v / (planned if k in ("ade", "fde", "speed_error") else n) for k, v in sums.items()}


def _checkpoint(
    planner: BridgePlanner,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    cfg: PretrainConfig,
    counters: dict[str, int],
    best: float,
    val: dict[str, float],
) -> Checkpoint:
    return Checkpoint(
        kind=CHECKPOINT_KIND,
        model=planner.state_dict(),
        optimizer=optimizer.state_dict(),
        counters=dict(counters),
        rng=capture_rng(),
        config=to_dict(cfg),
        extra={"scheduler": scheduler.state_dict(), "best_val_loss": best, "val": val},
    )


# (progress-bar label, validation metric, decimals)
SHOWN = [("val_loss", "loss", 3), ("ade", "ade", 2), ("top1", "top1", 2)]


def _frames(cfg: PretrainConfig) -> tuple[TensorDict, TensorDict]:
    """(train, validation) frames of ``data`` and the aggregated datasets, layout checked."""
    dataset = DemoDataset.load(cfg.data)
    if cfg.aggregate:
        dataset = DemoDataset.concat([dataset, *map(DemoDataset.load, cfg.aggregate)])
    dataset.check_layout((cfg.planner.net.n_tokens, cfg.planner.net.n_features), PLAN_DIM)
    return dataset.split(cfg.val_fraction, cfg.seed)


def _resume(
    last_path: Path,
    planner: BridgePlanner,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    counters: dict[str, int],
) -> float:
    """Restore ``last_path`` into the run's objects and counters; returns its best val loss."""
    if not last_path.exists():
        raise CheckpointError(f"--resume: {last_path} does not exist")
    ckpt = load_checkpoint(last_path, kind=CHECKPOINT_KIND)
    with same_architecture(ckpt, "planner", to_dict(planner.cfg)):
        planner.load_state_dict(ckpt.model)
    optimizer.load_state_dict(ckpt.optimizer)
    scheduler.load_state_dict(ckpt.extra["scheduler"])
    counters.update(ckpt.counters)
    restore_rng(ckpt.rng)
    return ckpt.extra["best_val_loss"]


LOSS_SCALARS = {"total": "loss", "bridge_l1": "loss_bridge", "anchor_ce": "loss_cls"}


def _update(
    cfg: PretrainConfig,
    planner: BridgePlanner,
    optimizer: torch.optim.Optimizer,
    guard: NonFiniteGuard,
    batch: TensorDict,
) -> tuple[dict[str, torch.Tensor], bool]:
    """One imitation update on a minibatch: (its losses, whether the optimiser stepped)."""
    obs = swap_ego_motion(batch["observation"], cfg.ego_motion_swap, torch.default_generator)
    losses = planner.il_loss(obs, planner.target(batch))
    optimizer.zero_grad(set_to_none=True)
    losses["loss"].backward()
    stepped = guard.check(losses["loss"], planner.parameters(), cfg.optim.grad_clip)
    if stepped:
        optimizer.step()
    return losses, stepped


def _keep_last_good(epoch: int, loss: float, last_path: Path) -> None:
    warnings.warn(
        f"epoch {epoch}: validation loss {loss}; the last good checkpoint is kept ({last_path} "
        "is not overwritten)",
        RuntimeWarning,
        stacklevel=1,
    )


def _log(logger: TensorboardLogger, scalars: dict[str, float], step: int) -> None:
    for name, value in scalars.items():
        logger.log_scalar(name, value, step)


def _steps_per_epoch(cfg: PretrainConfig, train: TensorDict) -> int:
    return -(-train.batch_size[0] // cfg.optim.batch_size)


def _train_epoch(
    cfg: PretrainConfig,
    planner: BridgePlanner,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    guard: NonFiniteGuard,
    tuner: ThreadTuner,
    logger: TensorboardLogger,
    train: TensorDict,
    counters: dict[str, int],
) -> None:
    """One shuffled pass of updates; the scheduler steps by fractions of an epoch."""
    steps_per_epoch = _steps_per_epoch(cfg, train)
    epoch = counters["epoch"]
    for i, batch in enumerate(minibatches(train, cfg.optim.batch_size, torch.default_generator)):
        with tuner.timed():
            losses, stepped = _update(cfg, planner, optimizer, guard, batch)
        scheduler.step(epoch + (i + 1) / steps_per_epoch)
        counters["step"] += 1
        if counters["step"] % cfg.log_every == 0 or not stepped:
            scalars = {
                **{f"losses/{k}": losses[n].item() for k, n in LOSS_SCALARS.items()},
                "train/lr": optimizer.param_groups[0]["lr"],
                "train/grad_norm": guard.last_grad_norm,
                "train/skipped_updates": guard.skipped,
                "train/threads": tuner.threads,
            }
            _log(logger, scalars, counters["step"])


def pretrain(cfg: PretrainConfig, resume: bool = False) -> Path:
    """Run (or resume) pretraining; returns the path of the best checkpoint."""
    tuner = ThreadTuner(cfg.threads, cfg.adapt_threads)
    cfg.planner.check()
    run = Path(cfg.out)
    last_path, best_path = run / "checkpoints" / "last.pt", run / "checkpoints" / "best.pt"
    if not resume and last_path.exists():
        raise ConfigError(f"{run} already holds a run; pass --resume or choose another out=DIR")
    seed_everything(cfg.seed)
    train, val = _frames(cfg)
    planner = _build(cfg, train)
    optimizer = adamw(planner.parameters(), cfg.optim.lr, cfg.optim.weight_decay)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(
        optimizer, T_0=cfg.optim.t0, T_mult=cfg.optim.t_mult
    )
    counters = {"epoch": 0, "step": 0}
    best = float("inf")
    if resume:
        best = _resume(last_path, planner, optimizer, scheduler, counters)
    else:
        save_config(cfg, run)
    logger = TensorboardLogger(exp_name="tensorboard", log_dir=str(run))
    guard = NonFiniteGuard(cfg.optim.nonfinite_patience, last_path)
    steps_per_epoch = _steps_per_epoch(cfg, train)
    n_params = sum(p.numel() for p in planner.parameters())
    print(
        f"pretrain: {train.batch_size[0]} train / {val.batch_size[0]} val frames, {n_params} "
        f"parameters, {cfg.optim.epochs} epochs x {steps_per_epoch} updates",
        flush=True,
    )
    bar = tqdm(total=cfg.optim.epochs, initial=counters["epoch"], desc="pretrain", unit="epoch")
    start = time.monotonic()
    try:
        while counters["epoch"] < cfg.optim.epochs:
            _train_epoch(cfg, planner, optimizer, scheduler, guard, tuner, logger, train, counters)
            counters["epoch"] += 1
            metrics = validate(planner, val, cfg.val_batch, cfg.val_plan_frames)
            scalars = {f"val/{k}": v for k, v in metrics.items()}
            _log(logger, {**scalars, "train/elapsed_s": time.monotonic() - start}, counters["step"])
            bar.update(1)
            bar.set_postfix({k: f"{metrics[m]:.{d}f}" for k, m, d in SHOWN if m in metrics})
            if not math.isfinite(metrics["loss"]):
                _keep_last_good(counters["epoch"], metrics["loss"], last_path)
                continue
            improved = metrics["loss"] < best
            best = min(best, metrics["loss"])
            ckpt = _checkpoint(planner, optimizer, scheduler, cfg, counters, best, metrics)
            save_checkpoint(last_path, ckpt)
            if improved:
                save_checkpoint(best_path, ckpt)
    finally:
        bar.close()
        logger.experiment.flush()
    return best_path
