"""PPO post-training of a pretrained bridge planner on the overtaking families.

The loop, in a fixed order: the learner (rl_bridge.train.learner: the policy kit, critic and
optimisers, on ``device``) -> the collector of ``collector.backend`` (rl_bridge.train.collection:
local worker processes or Ray actors, synchronous, stepping a CPU copy of the actor) -> per
batch, one PPO iteration -> every ``eval.every`` iterations an evaluation on validation seeds
(rl_bridge.train.validation) that chooses ``best.pt``, beside training by default -> ``last.pt``
after every iteration.
``policy=gaussian`` swaps the bridge for the Gaussian baseline behind the same policy kit.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.record.loggers import TensorboardLogger
from tqdm import tqdm

from envs.scenario import ScenarioError, family_name, with_reward
from rl_bridge.checkpoint import load_checkpoint, save_checkpoint
from rl_bridge.config import save_config, to_dict
from rl_bridge.errors import ConfigError
from rl_bridge.families import TRAINABLE, load_families
from rl_bridge.policies import POLICIES, Init, KitSettings, PolicyKit
from rl_bridge.train.collection import (
    CollectorError,
    WorkerLogs,
    batches,
    log_batch,
    open_collector,
    sync_weights,
)
from rl_bridge.train.common import resolve_device, seed_everything
from rl_bridge.train.finetune_config import FinetuneConfig
from rl_bridge.train.learner import CHECKPOINT_KIND, Learner
from rl_bridge.train.threads import ThreadTuner
from rl_bridge.train.validation import (
    BackgroundValidator,
    draw_as_a_validation_here,
    evaluate_checkpoint,
    log_evaluation,
    selection_score,
    summary,
)


def check_config(cfg: FinetuneConfig) -> None:
    if cfg.init is None and POLICIES[cfg.policy].starts_from_imitation:
        raise ConfigError(
            f"config key 'init': policy {cfg.policy!r} fine-tunes a pretrained checkpoint; "
            "set init=PATH (only the Gaussian starts without one)"
        )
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
    weights = cfg.env.weights
    if len(weights) != len(cfg.env.families):
        raise ConfigError(
            f"config key 'env.weights': {len(weights)} weights for {len(cfg.env.families)} families"
        )
    if not all(math.isfinite(w) and w >= 0 for w in weights) or not sum(weights) > 0:
        raise ConfigError(
            f"config key 'env.weights': must be finite and >= 0 with a positive sum, got {weights}"
        )
    collector = cfg.collector
    if collector.backend == "ray" and collector.frames_per_batch % collector.workers:
        raise ConfigError(
            f"config key 'collector.frames_per_batch': {collector.frames_per_batch} does not "
            f"split evenly over {collector.workers} Ray workers (collector.workers)"
        )


def build_policy(cfg: FinetuneConfig, device: torch.device, resume: bool = False) -> PolicyKit:
    """The kit of ``cfg.policy`` on ``device``, from the few settings a policy reads; the init
    checkpoint gives the bridge its weights and the Gaussian its encoder's architecture (and,
    for both, the default demonstrations)."""
    settings = KitSettings(
        cfg.data,
        cfg.seed,
        cfg.actor,
        cfg.loss,
        cfg.gaussian,
        cfg.optim.lr_actor,
        cfg.optim.lr_classifier,
        cfg.optim.demo_batch,
    )
    init = Init.load(cfg.init) if cfg.init is not None else Init.none()
    return POLICIES[cfg.policy].build_kit(settings, init, device, resume)


def build_learner(cfg: FinetuneConfig, device: torch.device, resume: bool = False) -> Learner:
    """The run's learner: its policy kit, and of the config only what an update reads."""
    tuner = ThreadTuner(cfg.threads, cfg.adapt_threads)
    kit = build_policy(cfg, device, resume)
    return Learner(kit, cfg.optim, cfg.collector.frames_per_batch, tuner, device)


def bc_checkpoint(out: str | Path) -> Path:
    """Where a run that starts with behaviour cloning keeps the cloned policy, before PPO."""
    return Path(out) / "checkpoints" / "bc.pt"


class _Run:
    """A run directory's checkpoints and wall clock (earlier sessions of a resumed run count)."""

    def __init__(self, cfg: FinetuneConfig, learner: Learner, start: float) -> None:
        root = Path(cfg.out)
        self.last, self.best = root / "checkpoints" / "last.pt", root / "checkpoints" / "best.pt"
        self.learner = learner
        self.start = start
        self.config = to_dict(cfg)  # what each checkpoint records to rebuild the run

    def elapsed_s(self) -> float:
        return self.learner.elapsed_before + time.monotonic() - self.start

    def save(self, path: Path, evaluation: dict | None = None) -> None:
        save_checkpoint(path, self.learner.checkpoint(self.config, self.elapsed_s(), evaluation))


def _open_run(cfg: FinetuneConfig, resume: bool, start: float) -> _Run:
    """The run's learner: restored from ``last.pt``, or new, with its config saved."""
    check_config(cfg)
    device = resolve_device(cfg.device, "device")
    torch.set_num_threads(cfg.threads)
    last_path = Path(cfg.out) / "checkpoints" / "last.pt"
    if not resume and last_path.exists():
        raise ConfigError(f"{cfg.out} already holds a run; pass --resume or choose another out=DIR")
    seed_everything(cfg.seed)
    learner = build_learner(cfg, device, resume)
    run = _Run(cfg, learner, start)
    if resume:
        learner.restore(run.last)
    else:
        save_config(cfg, Path(cfg.out))
        if learner.kit.bc_losses:  # the behaviour-cloned start, a baseline of its own
            run.save(bc_checkpoint(cfg.out))
    return run


def finetune(cfg: FinetuneConfig, resume: bool = False) -> Path:
    """Run (or resume) PPO fine-tuning; returns the path of the best checkpoint."""
    run = _open_run(cfg, resume, time.monotonic())
    learner = run.learner
    logger = TensorboardLogger(exp_name="tensorboard", log_dir=cfg.out)
    for epoch, value in enumerate(learner.kit.bc_losses, 1):
        logger.log_scalar("bc/regression_loss", value, epoch)
    counters = learner.counters
    n_iters = -(-cfg.collector.total_frames // cfg.collector.frames_per_batch)
    bar = tqdm(total=n_iters, initial=counters["iteration"], desc="finetune", unit="iter")
    logs = WorkerLogs(Path(cfg.out) / "workers")
    validations = _Validations(run, logger, cfg, bar)
    try:
        if resume:
            validations.left_by_an_interrupted_run()
        actor, frames = learner.kit.collect_actor, counters["frames"]
        with open_collector(
            cfg.collector, cfg.env, actor, cfg.seed, frames, cfg.threads, logs
        ) as collector:
            tick = time.monotonic()
            for batch in batches(collector, logs):
                collect_s = time.monotonic() - tick
                stats = learner.iteration(batch)
                sync_weights(collector, logs)
                learn_s = time.monotonic() - tick - collect_s
                step = counters["frames"]
                _log_iteration(logger, cfg, batch, stats, (collect_s, learn_s), learner, step)
                last = step >= cfg.collector.total_frames
                validations.take_finished()
                if counters["iteration"] % cfg.eval.every == 0 or last:
                    validations.start(last)
                logger.log_scalar("time/elapsed_s", run.elapsed_s(), step)
                run.save(run.last)
                bar.update(1)
                bar.set_postfix({k: f"{stats[n]:{f}}" for k, n, f in SHOWN})
                tick = time.monotonic()
    except CollectorError as exc:
        run.save(run.last)
        raise CollectorError(
            f"{exc}; the run is saved in {run.last} (iteration {counters['iteration']}), "
            "continue it with --resume"
        ) from None
    finally:
        validations.close()
        bar.close()
        logger.experiment.flush()
    if not run.best.exists():
        run.save(run.best)
    return run.best


class _Validations:
    """A run's validations, which choose ``best.pt`` (ties: the later, longer-trained weights).
    With ``eval.background`` each validates a snapshot of its iteration's checkpoint while
    training goes on (rl_bridge.train.validation.BackgroundValidator); the last one, and every
    one of a run too short to have started the background workers, waits for its result."""

    def __init__(
        self, run: _Run, logger: TensorboardLogger, cfg: FinetuneConfig, bar: tqdm
    ) -> None:
        self.run, self.logger, self.cfg, self.bar = run, logger, cfg, bar
        self.snapshot = run.last.with_name("validating.pt")
        self.background = (
            BackgroundValidator(cfg.eval, cfg.env.control_steps, self.snapshot)
            if cfg.eval.background
            else None
        )
        self.pending: tuple[int, int, float] | None = None  # (frames, iteration, elapsed_s)

    def start(self, last: bool) -> None:
        """Validate the weights of the iteration just run."""
        counters = self.run.learner.counters
        if self.pending is not None:
            self._take()
        if self.background is None or (last and not self.background.started):
            tick = time.monotonic()
            self.run.save(self.run.last)
            results = evaluate_checkpoint(self.run.last, self.cfg.eval, self.cfg.env.control_steps)
            seconds = time.monotonic() - tick
            self._record(results, counters["frames"], counters["iteration"], seconds, False)
            return
        self.run.save(self.snapshot)
        draw_as_a_validation_here(self.snapshot)
        self.run.save(self.snapshot)  # again after the draws, the state an in-process best.pt holds
        self.background.submit()
        self.pending = counters["frames"], counters["iteration"], self.run.elapsed_s()
        if last:
            self._take()

    def take_finished(self) -> None:
        """Record the background validation if its result has come in."""
        if self.pending is not None and self.background.ready():
            self._take()

    def left_by_an_interrupted_run(self) -> None:
        """A snapshot whose validation an interrupted run did not finish is validated first."""
        if self.snapshot.exists():
            counters = load_checkpoint(self.snapshot, kind=CHECKPOINT_KIND).counters
            tick = time.monotonic()
            with torch.random.fork_rng(devices=[]):  # the run drew for it before it stopped
                results = evaluate_checkpoint(
                    self.snapshot, self.cfg.eval, self.cfg.env.control_steps
                )
            seconds = time.monotonic() - tick
            self._record(results, counters["frames"], counters["iteration"], seconds, True)

    def close(self) -> None:
        if self.background is not None:
            self.background.close()

    def _take(self) -> None:
        step, iteration, since = self.pending
        results = self.background.result()
        self.pending = None
        self._record(results, step, iteration, self.run.elapsed_s() - since, True)

    def _record(
        self, results: dict, step: int, iteration: int, seconds: float, from_snapshot: bool
    ) -> None:
        """Log a validation's readings at its iteration's step; best.pt if they are the best.
        ``seconds``: from its checkpoint to its readings."""
        learner, run = self.run.learner, self.run
        self.logger.log_scalar("time/eval_s", seconds, step)
        score = selection_score(results, self.cfg.env.families)
        log_evaluation(self.logger, results, score, step)
        if score >= learner.best:
            learner.best = score
            if from_snapshot:
                ckpt = load_checkpoint(self.snapshot, kind=CHECKPOINT_KIND)
                ckpt.extra = {**ckpt.extra, "best_success": score, "eval": results}
                save_checkpoint(run.best, ckpt)
            else:
                run.save(run.best, results)
        if from_snapshot:
            self.snapshot.unlink()
        self.bar.write(f"iter {iteration} frames {step}: eval success {summary(results)}")


# (progress-bar label, iteration statistic, format)
SHOWN = [("kl", "approx_kl_mean", ".2e"), ("ev", "explained_variance", ".2f")]


def _log_iteration(
    logger: TensorboardLogger,
    cfg: FinetuneConfig,
    batch: TensorDictBase,
    stats: dict,
    seconds: tuple[float, float],
    learner: Learner,
    step: int,
) -> None:
    """The batch's episodes, the update's statistics, and the iteration's (collect, learn) s."""
    log_batch(logger, batch, step, cfg.env.families)
    _log_stats(logger, stats, learner.kit, step)
    logger.log_scalar("train/min_std_sample", cfg.actor.min_std_sample, step)
    logger.log_scalar("train/min_std_logprob", cfg.actor.min_std_logprob, step)
    _log_timing(logger, cfg, batch.numel(), *seconds, step)
    logger.log_scalar("train/threads", learner.tuner.threads, step)


def _log_timing(
    logger: TensorboardLogger,
    cfg: FinetuneConfig,
    plans: int,
    collect_s: float,
    learn_s: float,
    step: int,
) -> None:
    logger.log_scalar("train/env_steps_per_s", plans / collect_s, step)
    logger.log_scalar("train/control_steps_per_s", plans * cfg.env.control_steps / collect_s, step)
    logger.log_scalar("time/collect_s", collect_s, step)
    logger.log_scalar("time/learn_s", learn_s, step)


def _log_stats(logger: TensorboardLogger, stats: dict, kit: PolicyKit, step: int) -> None:
    """An iteration's figures: per-decision PPO vectors as ppo/<name>/<decision> (the kit names
    its decisions), losses under losses/, the rest under train/."""
    for k, v in stats.items():
        if isinstance(v, torch.Tensor) and v.ndim == 1:
            for j, x in enumerate(v.tolist()):
                logger.log_scalar(f"ppo/{k}/{kit.decision(j)}", x, step)
        else:
            group = "losses" if k.startswith("loss") else "train"
            logger.log_scalar(f"{group}/{k}", float(v), step)
