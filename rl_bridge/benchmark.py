"""Planner latency and throughput, the imitation update per planner variant, RL collection
speed and the split of a PPO iteration: scripts/bench.py sections.

Random weights and anchors suffice: the cost of a plan does not depend on what was learned.
"""

from __future__ import annotations

import gc
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from rl_bridge.actor import ActorConfig, BridgeActor
from rl_bridge.checkpoint import Checkpoint, save_checkpoint
from rl_bridge.config import load_config, to_dict
from rl_bridge.data import frames_from, write_dataset
from rl_bridge.optim import adamw
from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.report import read_scalars
from rl_bridge.train.collection import CollectorConfig, TrainEnvConfig, make_env, open_collector
from rl_bridge.train.finetune import FinetuneConfig, finetune
from rl_bridge.train.pretrain import PretrainOptimConfig
from rl_bridge.trajectory import PLAN_DIM, Normalizer


def _median_seconds(fn: Callable[[], object], repeats: int, warmup: int) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _observations(cfg: PlannerConfig, batch: int, generator: torch.Generator) -> torch.Tensor:
    obs = torch.randn(batch, cfg.net.n_tokens, cfg.net.n_features, generator=generator)
    obs[..., 0] = (torch.rand(batch, cfg.net.n_tokens, generator=generator) < 0.7).float()
    return obs


def bench_planner(
    cfg: PlannerConfig | None = None, batch: int = 64, repeats: int = 30, warmup: int = 5
) -> dict[str, float]:
    """Median plan latency at batch 1, plans/s at `batch`, and the encoder's share of a plan.

    One torch thread, as in every process of a collection run (two threads on the loaded 2-core
    machine were 100x slower). `encoder_share` is the time of `encode` plus the classifier over
    the time of a whole plan, both at batch 1: the part that does not repeat per bridge step.
    """
    cfg = cfg or PlannerConfig()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        gen = torch.Generator().manual_seed(0)
        anchors = torch.randn(cfg.n_anchors, PLAN_DIM, generator=gen)
        planner = BridgePlanner(cfg, anchors, Normalizer.identity()).eval()
        obs1, obs_b = _observations(cfg, 1, gen), _observations(cfg, batch, gen)
        with torch.inference_mode():
            plan1 = _median_seconds(lambda: planner.plan(obs1), repeats, warmup)
            plan_b = _median_seconds(lambda: planner.plan(obs_b), max(3, repeats // 3), warmup)
            encode1 = _median_seconds(
                lambda: planner.anchor_logits(planner.encode(obs1)), repeats, warmup
            )
    finally:
        torch.set_num_threads(threads)
    return {
        "batch1_ms": 1e3 * plan1,
        "batch64_plans_per_s": batch / plan_b,
        "encoder_share": encode1 / plan1,
    }


# The generators and anchor counts of the ablation sweep, as its variants' planner overrides
# (configs/sweeps/ablations.yaml less `pretrain.planner.`; a test checks each is one of them).
# The first is the default, which every ratio is taken against.
PRETRAIN_VARIANTS: dict[str, list[str]] = {
    "bridge-K60": [],
    "bridge-K20": ["n_anchors=20"],
    "bridge-K120": ["n_anchors=120"],
    "truncated-K60": ["generator=truncated", "beta_d=19.9"],
    "full": ["generator=full", "beta_d=19.9"],
}


def bench_pretrain(batch: int | None = None, rounds: int = 10, warmup: int = 2) -> dict[str, float]:
    """Median milliseconds of one imitation update (loss, backward, AdamW step, pretraining's AdamW
    settings) at a batch (default: pretraining's) per planner variant, and each one's ratio to
    the default.

    The variants take turns round by round, so a busy machine slows them alike and the ratios
    hold; one torch thread, steadier than pretraining's two on a shared machine. The anchor
    classifier scores every anchor as a query over the scene, so its cost grows with K, and full
    diffusion, which has none, pays for the denoiser only.
    """
    optim = PretrainOptimConfig()
    batch = optim.batch_size if batch is None else batch
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        gen = torch.Generator().manual_seed(0)
        updates = {}
        for name, overrides in PRETRAIN_VARIANTS.items():
            planner = random_planner(load_config(PlannerConfig, None, overrides)).train()
            optimizer = adamw(planner.parameters(), optim.lr, optim.weight_decay)
            obs = _observations(planner.cfg, batch, gen)
            plans = torch.randn(batch, PLAN_DIM, generator=gen)

            def update(planner=planner, optimizer=optimizer, obs=obs, plans=plans) -> None:
                loss = planner.il_loss(obs, plans, normalized=True)["loss"]
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()

            updates[name] = update
        times: dict[str, list[float]] = {name: [] for name in updates}
        for i in range(warmup + rounds):
            for name, update in updates.items():
                start = time.perf_counter()
                update()
                if i >= warmup:
                    times[name].append(time.perf_counter() - start)
    finally:
        torch.set_num_threads(threads)
    ms = {name: 1e3 * statistics.median(t) for name, t in times.items()}
    default = ms[next(iter(PRETRAIN_VARIANTS))]
    return {
        **{f"{name}_ms": v for name, v in ms.items()},
        **{f"{name}_vs_default": v / default for name, v in ms.items()},
        "batch": batch,
    }


def random_planner(cfg: PlannerConfig, seed: int = 0) -> BridgePlanner:
    """Random weights; anchors and normaliser that give straight plans at about 15 m/s."""
    gen = torch.Generator().manual_seed(seed)
    anchors = torch.randn(cfg.n_anchors, PLAN_DIM, generator=gen) * 0.1
    path_mean = torch.tensor([5.0 * (i // 2 + 1) if i % 2 == 0 else 0.0 for i in range(20)])
    normalizer = Normalizer(torch.cat([path_mean, torch.tensor([15.0])]), torch.ones(PLAN_DIM))
    return BridgePlanner(cfg, anchors, normalizer)


def synthetic_demos(directory: Path, n: int = 2_048, seed: int = 0) -> None:
    """A demonstration set of the real layout (random scenes, straight plans) for the IL term."""
    gen = torch.Generator().manual_seed(seed)
    net = PlannerConfig().net
    obs = torch.randn(n, net.n_tokens, net.n_features, generator=gen)
    obs[..., 0] = (torch.rand(n, net.n_tokens, generator=gen) < 0.7).float()
    xs = 5.0 * torch.arange(1, 11).float()
    path = torch.stack([xs.expand(n, -1), torch.zeros(n, 10)], dim=-1).reshape(n, 20)
    speed = 15.0 + 3.0 * torch.randn(n, 1, generator=gen)
    frames = frames_from(obs, torch.cat([path, speed], -1), episode_length=32)
    write_dataset(directory, frames, {"synthetic": True})


def write_random_init(root: Path, planner_cfg: PlannerConfig) -> Path:
    """A pretraining checkpoint of a random planner (``root/init.pt``) whose dataset is a
    synthetic demonstration set (``root/demos``): fine-tuning's start, without pretraining."""
    synthetic_demos(root / "demos")
    return save_checkpoint(
        root / "init.pt",
        Checkpoint(
            kind="pretrain",
            model=random_planner(planner_cfg).state_dict(),
            config={"planner": to_dict(planner_cfg), "data": str(root / "demos")},
        ),
    )


def bench_finetune(
    config: str | None = "configs/finetune.yaml", iterations: int = 6
) -> dict[str, float]:
    """Seconds of collection and of the learner's update per PPO iteration of the fine-tuning
    config (its PPO settings, envs and collector), from a random planner and synthetic demos.

    Runs ``iterations`` real iterations of ``finetune`` without critic warm-up (every iteration
    updates the actor, as after warm-up) and reads its ``time/*`` scalars; the medians leave out
    the first iteration, whose collection includes the workers' start-up. Evaluation is not
    timed (one episode at the end only).
    """
    base = load_config(FinetuneConfig, config, [])
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        init = write_random_init(root, PlannerConfig())
        frames = base.collector.frames_per_batch
        cfg = replace(
            base,
            init=str(init),
            data=str(root / "demos"),
            out=str(root / "run"),
            collector=replace(base.collector, total_frames=frames * iterations),
            optim=replace(base.optim, critic_warmup=0),
            eval=replace(base.eval, every=iterations, episodes=1, families=["clear"]),
        )
        finetune(cfg)
        scalars = read_scalars(root / "run" / "tensorboard")
    collect_s = scalars["time/collect_s"][1][1:]
    learn_s = scalars["time/learn_s"][1][1:]
    collect, learn = statistics.median(collect_s.tolist()), statistics.median(learn_s.tolist())
    return {
        "collect_s_per_iter": collect,
        "learn_s_per_iter": learn,
        "plans_per_iter": frames,
        "plans_per_s": frames / (collect + learn),
    }


def _plans_per_s(
    backend: str, actor: BridgeActor, env_cfg: TrainEnvConfig, batch: int, n: int, workers: int
) -> float:
    """Planning steps per second of fine-tuning's collector of ``backend`` over ``n`` batches,
    after a first one (which includes the workers' start-up and, under Ray, the runtime's)."""
    cfg = CollectorConfig(
        backend=backend, workers=workers, frames_per_batch=batch, total_frames=batch * (n + 1)
    )
    got, start = 0, 0.0
    with open_collector(cfg, env_cfg, actor, seed=0, start_frames=0, threads=1) as collector:
        for i, batch in enumerate(collector):
            if i == 0:
                start = time.perf_counter()
                continue
            got += batch.numel()
        elapsed = time.perf_counter() - start
    # torchrl 0.14's weight-sync scheme finalises by starting a queue thread, which hangs if it
    # is left to interpreter exit; free it while the interpreter still runs.
    del collector
    gc.collect()
    return got / elapsed


def bench_collect(
    batch: int = 640,
    batches: int = 8,
    workers: int = 2,
    policy_steps: int = 150,
    backend: str = "local",
) -> dict[str, float]:
    """Collection speed with the stochastic actor: planning steps/s of the 2-worker collector
    fine-tuning runs (``local``: torchrl MultiSyncCollector) at its default batch of 640 plans,
    control steps/s, and the share of a planning step spent in the policy (timed in one
    process: actor call vs PlanEnv step).
    ``backend="ray"`` also times the Ray backend on the same envs per worker, right after the
    local one (``ray_plans_per_s``), and gives ``ratio`` = ray / local.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        actor = BridgeActor(random_planner(PlannerConfig()).eval(), ActorConfig())
        env_cfg = TrainEnvConfig()

        env = make_env(env_cfg, 0, 0, 1)
        td = env.reset()
        policy_s = env_s = 0.0
        with set_exploration_type(ExplorationType.RANDOM):
            actor(td.clone())  # the actor traces itself at its first call: not a plan's cost
            for _ in range(policy_steps):
                start = time.perf_counter()
                td = actor(td)
                mid = time.perf_counter()
                td = env.step(td)
                env_s += time.perf_counter() - mid
                policy_s += mid - start
                td = step_mdp(td)
                if td.get("done").any():
                    td = env.reset()
        env.close()
        speeds = {"plans_per_s": _plans_per_s("local", actor, env_cfg, batch, batches, workers)}
        if backend == "ray":
            speeds["ray_plans_per_s"] = _plans_per_s("ray", actor, env_cfg, batch, batches, workers)
            speeds["ratio"] = speeds["ray_plans_per_s"] / speeds["plans_per_s"]
    finally:
        torch.set_num_threads(threads)
    return {
        **speeds,
        "control_steps_per_s": speeds["plans_per_s"] * env_cfg.control_steps,
        "policy_share": policy_s / (policy_s + env_s),
        "workers": workers,
        "envs_per_worker": env_cfg.envs_per_worker,
        "plans_per_batch": batch,
    }
