"""Where fine-tuning's batches come from: the training envs and the collector backend.

The backend is chosen here and nowhere else. ``local`` is torchrl's ``MultiSyncCollector``
(worker processes on this machine); ``ray`` is torchrl's ``RayCollector`` with one synchronous
``Collector`` per remote actor, on a local Ray or a cluster. Both step the same envs from the
same seeds, one worker's envs in series, so for the same weights they yield the same batches,
(workers, envs per worker, steps); only ``("collector", "traj_ids")`` is numbered per worker
under Ray.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
import socket
import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import BaseCollector, Collector, MultiSyncCollector
from torchrl.envs import EnvBase, RewardSum, TransformedEnv
from torchrl.record.loggers import TensorboardLogger

from envs.batch import PlanEnvBatch
from envs.mixture import FamilyMixEnv
from envs.scenario import family_name
from envs.seeds import SEED_RANGES
from rl_bridge import keys
from rl_bridge.config import param
from rl_bridge.errors import ConfigError, UserError

RAY_HINT = "install it with pip install -e '.[ray]'"
# RayCollector warns when iterated before its own weight sync is set up; ours replaces it.
warnings.filterwarnings("ignore", "RayCollector iteration started before weight synchronization")


class CollectorError(UserError):
    """A collector worker died or stopped answering: the run stops with its progress saved."""


@dataclass
class TrainEnvConfig:
    # abort-wide, not abort: its starts cover every stage of a pull-out (abort's among them);
    # stop-and-go at 0.2 keeps a PPO run from pulling out of a standing column too close
    # (docs/training.md, "How the fine-tuning recipe was chosen")
    families: list[str] = param(
        ["oncoming", "abort-wide", "clear", "parked", "stop-and-go"],
        "training families, names or YAML paths (no held_out)",
    )
    weights: list[float] = param([0.35, 0.35, 0.05, 0.05, 0.2], "share of episodes of each family")
    reward: dict[str, float] = param(
        {}, "reward weights overriding every training family's (env.reward.collision=-20)"
    )
    control_steps: int = param(5, "control steps per plan (10 Hz control, 2 Hz plans)", ge=1)
    envs_per_worker: int = param(
        8, "envs each collector worker (a process, or a Ray actor) steps in series", ge=1
    )


@dataclass
class RayConfig:
    address: str | None = param(
        None,
        "Ray cluster to join: 'auto' (the one started on this machine with `ray start`), "
        "'HOST:PORT' or 'ray://HOST:PORT'; null starts a local Ray for this run",
    )
    num_cpus: int | None = param(
        None, "CPUs of the local Ray a run starts (null: all of this machine's)", ge=1
    )
    cpus_per_worker: float = param(1.0, "CPUs each remote collector reserves", gt=0)


@dataclass
class CollectorConfig:
    backend: str = param(
        "local",
        "local: worker processes on this machine; ray: Ray actors (torchrl's RayCollector), "
        "on a local Ray or a cluster (collector.ray)",
        choices=["local", "ray"],
    )
    workers: int = param(2, "collector workers (processes, or Ray actors), synchronous", ge=1)
    frames_per_batch: int = param(640, "planning steps per PPO iteration, all workers", ge=2)
    total_frames: int = param(96_000, "planning steps of the whole run", ge=2)
    ray: RayConfig = field(default_factory=RayConfig)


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

    def one(i: int) -> FamilyMixEnv:
        first = train.start + i * per_env + offset
        seeds = range(first, train.start + (i + 1) * per_env)
        env = FamilyMixEnv(cfg.families, cfg.weights, cfg.control_steps, seeds[1:], cfg.reward)
        # an episode of the first seed, reset and left, as torchrl's GymWrapper.set_seed did
        # when each env was one: every recorded run keeps its episodes
        env.reset(seed=seeds[0])
        return env

    envs = [one(worker * cfg.envs_per_worker + j) for j in range(cfg.envs_per_worker)]
    return TransformedEnv(PlanEnvBatch(envs), RewardSum())


class _RemoteCollector(Collector):
    """torchrl's single-process collector as a Ray actor, without the policy's repr that
    RayCollector prints from every actor at start-up."""

    def print_remote_collector_info(self) -> None:
        pass


def _object_store_ray_collector():
    """torchrl's RayCollector with its weight updates sent through Ray's object store: one
    ``ray.put`` of the CPU weights that every actor loads. torchrl's default (a Gloo process
    group between the learner and the actors) needs open ports between nodes and a rendezvous
    within 60 s, which a loaded 2-core machine already misses."""
    ray = import_ray()
    from torchrl.collectors.distributed import RayCollector

    class ObjectStoreRayCollector(RayCollector):
        def update_policy_weights_(self, *args, **kwargs) -> None:
            weights = ray.put(TensorDict.from_module(self.policy).data.cpu())
            ray.get([c.update_policy_weights_.remote(weights) for c in self.remote_collectors])

    return ObjectStoreRayCollector


def import_ray(key: str = "collector.backend"):
    """The ray module, or a ConfigError on ``key`` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ConfigError(f"config key '{key}': ray is not installed; {RAY_HINT}") from None
    return ray


def connect_ray(cfg: RayConfig, key: str = "collector.ray.address") -> bool:
    """Join the cluster at ``cfg.address``, or start a local Ray; True if this call started
    (and so must shut down) the runtime. A Ray already connected in this process is reused."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    if cfg.address is None:
        ray.init(
            num_cpus=cfg.num_cpus or os.cpu_count(), include_dashboard=False, log_to_driver=True
        )
        return True
    _check_reachable(cfg.address, key)
    try:
        ray.init(address=cfg.address, log_to_driver=True)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(
            f"config key '{key}': cannot join a Ray cluster at {cfg.address!r} ({reason}); "
            "start one with `ray start --head`, or set null for a local Ray"
        ) from None
    return True


def _check_reachable(address: str, key: str, timeout: float = 10.0) -> None:
    """A 'HOST:PORT' or 'ray://HOST:PORT' address must answer a TCP connection within
    ``timeout`` s: Ray itself retries an unreachable one for minutes. 'auto' is Ray's to find."""
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(
            f"config key '{key}': {address!r} is not 'auto', 'HOST:PORT' or 'ray://HOST:PORT'"
        )
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ConfigError(
            f"config key '{key}': no Ray cluster answers at {address!r} ({exc.strerror or exc}); "
            "start one with `ray start --head`, or set null for a local Ray"
        ) from None


@contextmanager
def open_collector(
    cfg: CollectorConfig,
    env: TrainEnvConfig,
    policy: TensorDictModuleBase,
    seed: int,
    start_frames: int,
    threads: int,
    logs: WorkerLogs | None = None,
) -> Iterator[BaseCollector]:
    """The collector of ``cfg.backend``, from ``start_frames`` to ``cfg.total_frames``; on exit
    its workers stop, and a Ray runtime it started is shut down.

    ``policy`` must live on the CPU: the workers run it there, and ``update_policy_weights_()``
    sends them its current weights. With ``logs``, each local worker writes its stderr there.
    """
    n = cfg.workers
    # a Ray actor runs in its node's working directory, not this one: scenario paths go absolute
    families = [f if family_name(f) == f else str(Path(f).resolve()) for f in env.families]
    env = replace(env, families=families)
    fns = [functools.partial(make_env, env, w, seed, n, start_frames) for w in range(n)]
    frames = max(cfg.total_frames - start_frames, 1)
    if cfg.backend == "local":
        with worker_start():
            collector = MultiSyncCollector(
                fns,
                policy,
                frames_per_batch=cfg.frames_per_batch,
                total_frames=frames,
                num_threads=threads,  # torchrl sets this process's threads to it; workers get 1
                init_fn=logs,
            )
        try:
            yield collector
        finally:
            collector.shutdown()
        return
    owns_ray = connect_ray(cfg.ray)
    try:
        collector = _object_store_ray_collector()(
            fns,
            policy,
            collector_class=_RemoteCollector,
            collector_kwargs={"auto_register_policy_transforms": False},
            frames_per_batch=cfg.frames_per_batch,
            total_frames=frames,
            sync=True,
            remote_configs={"num_cpus": cfg.ray.cpus_per_worker, "num_gpus": 0},
            weight_sync_schemes={},  # weights go through the object store (above)
        )
        try:
            yield collector
        finally:
            collector.shutdown()
    finally:
        if owns_ray:
            import_ray().shutdown()


def _failure_types() -> tuple[type[BaseException], ...]:
    """What a dead worker raises: torchrl's RuntimeError locally, a RayError under Ray."""
    try:
        from ray.exceptions import RayError
    except ImportError:
        return (RuntimeError,)
    return (RuntimeError, RayError)


@contextmanager
def worker_start() -> Iterator[None]:
    """A worker that raises while building its envs -> CollectorError naming its error. torchrl
    re-raises it here but leaves the other workers waiting for orders, and the interpreter
    would wait for them at exit forever: they are stopped first."""
    try:
        yield
    except Exception as exc:
        for child in mp.active_children():
            child.terminate()
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CollectorError(
            f"a collector worker failed to start ({type(exc).__name__}: {reason})"
        ) from None


@dataclass(frozen=True)
class WorkerLogs:
    """Where each local collector worker writes its stderr (warnings, and the traceback of the
    error that kills it), one file per process: a failed run then ends in one line that names
    the error and the file, not in a worker's traceback printed over the progress bar."""

    folder: Path
    since: float = field(default_factory=time.time)

    def __call__(self) -> None:
        """torchrl's ``init_fn``: runs in each worker before it builds its envs."""
        self.folder.mkdir(parents=True, exist_ok=True)
        sys.stderr = open(self.folder / f"worker-{os.getpid()}.log", "a", buffering=1)  # noqa: SIM115 (the worker's stderr until it exits)

    def last_error(self) -> str | None:
        """'<error line>; its traceback: <file>' of the newest log of this run that holds a
        traceback (a worker killed by a signal leaves none)."""
        logs = self.folder.glob("worker-*.log") if self.folder.is_dir() else []
        recent = [p for p in logs if p.stat().st_mtime >= self.since]
        for path in sorted(recent, key=lambda p: p.stat().st_mtime, reverse=True):
            lines = path.read_text(errors="replace").strip().splitlines()
            if any(line.startswith("Traceback") for line in lines):
                return f"{lines[-1].strip()}; its traceback: {path}"
        return None


@contextmanager
def worker_failures(logs: WorkerLogs | None = None) -> Iterator[None]:
    """A dead collector worker inside the block -> CollectorError with its error line from
    ``logs``, else the collector's (wrap only collector calls: a RuntimeError of the learner's
    must not read as a worker's)."""
    try:
        yield
    except _failure_types() as exc:  # "At least one process failed: worker 0 (exit code -9)."
        reason = str(exc).strip().splitlines()[0].split(". ")[0].rstrip(".")
        raise CollectorError(
            f"a collector worker failed ({(logs and logs.last_error()) or reason})"
        ) from None


def batches(collector: BaseCollector, logs: WorkerLogs | None = None) -> Iterator[TensorDictBase]:
    """The collector's batches; a failed worker -> CollectorError."""
    it = iter(collector)
    while True:
        with worker_failures(logs):
            try:
                batch = next(it)
            except StopIteration:
                return
        yield batch


def sync_weights(collector: BaseCollector, logs: WorkerLogs | None = None) -> None:
    """Send the collectors' actor weights to every worker; a dead one -> CollectorError (under
    Ray a worker that dies between batches is first seen here)."""
    with worker_failures(logs):
        collector.update_policy_weights_()


def log_batch(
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
