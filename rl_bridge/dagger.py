"""Data aggregation (DAgger): the expert relabels the states the imitation planner itself visits.

Imitation sees the expert's states only; a planner that drifts from them (overtakes a moment
late, speeds up behind a lead) meets states no demonstration covers, and its errors compound.
Each round rolls the current planner out on the demonstrated families, asks the privileged
expert at every visited state what it would plan (the expert runs alongside, deciding on the
planner's states), keeps those frames by the demonstrations' filter, and fine-tunes the planner
on demonstrations plus every round so far (a warm start: anchors and normalisation unchanged).
A frame at which oncoming traffic changed the expert's decision (it held back or aborted an
overtake, ``Expert.held_back``) is dropped, so aggregated data, like the demonstrations, never
shows a reaction to oncoming traffic; ``meta.json`` keeps the share per family. With
``reactions: true`` DAgger is instead a baseline for fine-tuning: it may roll out on the
families fine-tuning trains on (role ``train``) and keeps the expert's waits and aborts there,
the imitation-side answer to the states the demonstrations never show.

A run directory holds ``round_<r>/demos`` (a dataset), ``round_<r>/pretrain`` (a pretraining
run) per round, ``rounds.json`` (per round: the planner's success on its own rollouts, frames)
and, once the last round is trained, ``checkpoints/best.pt`` (the aggregated planner). Every
round's dataset and training are resumable stages, so re-running continues where it stopped.
Seeds come from the demo range, after the demonstrations' own; without ``reactions`` families
must be among those the demonstrations come from, so `oncoming` never enters imitation.
"""

from __future__ import annotations

import functools
import json
import multiprocessing as mp
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from envs.errors import worker_errors
from envs.expert import Expert
from envs.observation import EGO_LATERAL
from envs.rollout import POOL, run_lockstep
from envs.seeds import SEED_RANGES
from envs.wrappers import PlanEnv
from rl_bridge.checkpoint import Checkpoint, finished, load_checkpoint
from rl_bridge.collect import FilterConfig, FrameBuilder
from rl_bridge.config import from_dict, param, save_config, to_dict
from rl_bridge.data import DemoDataset, write_dataset
from rl_bridge.errors import ConfigError
from rl_bridge.evaluate import CheckpointPlanner
from rl_bridge.families import TRAINABLE, load_families
from rl_bridge.policy import PlannerConfig
from rl_bridge.train.pretrain import CHECKPOINT_KIND, PretrainConfig, PretrainOptimConfig, pretrain

FRAME_KEYS = ("observation", "expert_plan", "temporal")


@dataclass
class DaggerTrainConfig:
    epochs: int = param(4, "epochs per round over demonstrations + all rounds so far", ge=1)
    lr: float = param(1e-4, "AdamW learning rate, cosine-annealed to 0 within each round", gt=0)
    batch_size: int = param(256, "frames per update", ge=1)


@dataclass
class DaggerConfig:
    data: str = param("runs/demos", "the demonstrations (collect_demos.py out=)")
    init: str = param("runs/pretrain/checkpoints/best.pt", "the pretrained planner to improve")
    out: str = param("runs/dagger", "run directory")
    rounds: int = param(3, "aggregation rounds (0: none, the pretrained planner is kept)", ge=0)
    families: list[str] = param(
        ["clear", "parked"], "families rolled out; among the demos', role demo"
    )
    episodes: int = param(150, "planner episodes per family and round", ge=1)
    seed_start: int = param(50_000, "first rollout seed (demo range, after the demos' seeds)")
    expert_prob: float = param(
        0.0, "share of plan steps executed by the expert instead of the planner", ge=0, le=1
    )
    max_lateral: float = param(
        2.0,
        "[lane widths] keep only states with the ego this near its lane centre (0.25: the "
        "choice to start an overtake, no aborts; 2: every state)",
        gt=0,
    )
    reactions: bool = param(
        False,
        "keep the frames at which oncoming traffic changed the expert's decision (its waits and "
        "aborts) and allow train families: DAgger as a baseline taught what fine-tuning must "
        "find; false keeps imitation free of them",
    )
    workers: int = param(2, "rollout worker processes", ge=1)
    threads: int = param(2, "torch CPU threads of the training", ge=1)
    seed: int = param(0, "seed of the filter, split and batches")
    filter: FilterConfig = field(default_factory=FilterConfig)
    train: DaggerTrainConfig = field(default_factory=DaggerTrainConfig)


def check_families(cfg: DaggerConfig, demonstrated: list[str]) -> None:
    """The rolled-out families: demo families that the demonstrations hold, or, with
    ``reactions``, any family fine-tuning may train on."""
    if cfg.reactions:
        load_families(cfg.families, "families", roles=TRAINABLE)
        return
    load_families(cfg.families, "families", roles=("demo",))
    unknown = [f for f in cfg.families if f not in demonstrated]
    if unknown:
        raise ConfigError(
            f"config key 'families': {unknown} are not demonstrated ({', '.join(demonstrated)}); "
            "imitation never sees other families (reactions: true makes DAgger a baseline that "
            "may)"
        )


def round_seeds(cfg: DaggerConfig, demo_seeds: tuple[int, int], r: int) -> list[int]:
    """Round r's seeds (one block per family); refuses seeds outside the demo range or shared
    with the demonstrations (demo_seeds: their first and last seed)."""
    n = cfg.episodes * len(cfg.families)
    start = cfg.seed_start + r * n
    stop = cfg.seed_start + cfg.rounds * n
    demo = SEED_RANGES["demo"]
    if cfg.seed_start < demo.start or stop > demo.stop:
        raise ConfigError(
            f"config key 'seed_start': rollout seeds {cfg.seed_start}..{stop - 1} leave the "
            f"demo range {demo.start}..{demo.stop - 1}"
        )
    if cfg.seed_start <= demo_seeds[1] and demo_seeds[0] < stop:
        raise ConfigError(
            f"config key 'seed_start': rollout seeds {cfg.seed_start}..{stop - 1} overlap the "
            f"demonstrations' seeds {demo_seeds[0]}..{demo_seeds[1]}"
        )
    return list(range(start, start + n))


def _relabel(
    checkpoint: str, tasks: list[tuple[str, int]], control_steps: int, expert_prob: float
) -> list[dict]:
    """Worker: the planner drives each (family, seed) episode, the expert labels every state.

    ``envs.rollout.run_lockstep`` drives up to POOL at a time (one planner call for all); each
    has its own expert, so the expert's overtake-or-follow state follows the planner's episode.
    """
    torch.set_num_threads(1)
    experts = [Expert() for _ in tasks]
    rngs = [np.random.default_rng([seed, 2]) for _, seed in tasks]
    records = [
        {"observation": [], "expert_plan": [], "temporal": [], "held_back": []} for _ in tasks
    ]

    def label(i: int, env: PlanEnv, obs: np.ndarray, plan: np.ndarray) -> np.ndarray:
        expert_plan, temporal = experts[i].plan_with_temporal(env)
        records[i]["observation"].append(obs)
        records[i]["expert_plan"].append(expert_plan)
        records[i]["temporal"].append(temporal)
        records[i]["held_back"].append(experts[i].held_back)
        return expert_plan if rngs[i].random() < expert_prob else plan

    metrics = run_lockstep(
        CheckpointPlanner(checkpoint),
        [(family, seed, False) for family, seed in tasks],
        control_steps,
        on_step=label,
    )
    return [
        {
            **{k: np.stack(rec[k]).astype(np.float32) for k in FRAME_KEYS},
            "held_back": np.array(rec["held_back"], dtype=bool),
            "success": m.success,
        }
        for rec, m in zip(records, metrics, strict=True)
    ]


def relabel_rollouts(
    cfg: DaggerConfig, checkpoint: str, seeds: list[int], out: Path, control_steps: int
) -> dict[str, float]:
    """Roll ``checkpoint`` out on the round's seeds, write the relabelled frames as a dataset
    at ``out``; returns the planner's success rate [%] per family on those rollouts."""
    tasks = [
        (family, seeds[i * cfg.episodes + j])
        for i, family in enumerate(cfg.families)
        for j in range(cfg.episodes)
    ]
    # One pool of episodes per job: workers load the planner once per job, the bar moves per group.
    chunks = [tasks[i : i + POOL] for i in range(0, len(tasks), POOL)]
    work = functools.partial(
        _relabel, checkpoint, control_steps=control_steps, expert_prob=cfg.expert_prob
    )
    parts = []
    with (
        mp.get_context("spawn").Pool(cfg.workers) as pool,
        tqdm(total=len(tasks), desc="rollouts", unit="ep") as bar,
        worker_errors("a rollout worker"),
    ):
        for part in pool.imap(work, chunks):
            parts.append(part)
            bar.update(len(part))
    by_task = {
        t: ep
        for chunk, part in zip(chunks, parts, strict=True)
        for t, ep in zip(chunk, part, strict=True)
    }
    frames = FrameBuilder(cfg.filter, np.random.default_rng([cfg.seed, seeds[0]]))
    successes, held_back, plans = (dict.fromkeys(cfg.families, 0) for _ in range(3))
    for family, seed in tasks:
        ep = by_task[(family, seed)]
        successes[family] += ep["success"]
        held_back[family] += int(ep["held_back"].sum())
        plans[family] += len(ep["held_back"])
        lateral = np.abs(ep["observation"][:, 0, EGO_LATERAL])
        # a label where oncoming traffic changed the expert's decision would teach imitation the
        # waits and aborts it must not see: those frames are dropped, but for the baseline
        eligible = lateral <= cfg.max_lateral
        frames.add(
            ep, family, seed, eligible=eligible if cfg.reactions else eligible & ~ep["held_back"]
        )
    rates = {f: 100.0 * n / cfg.episodes for f, n in successes.items()}
    meta = {
        "config": to_dict(cfg),
        "planner": checkpoint,
        "families": list(cfg.families),
        "family_names": frames.family_names,
        "seeds": [seeds[0], seeds[-1]],
        "filter": {**asdict(frames.stats), "kept": frames.stats.kept},
        "planner_success": rates,
        # the share of plans at which oncoming traffic changed the expert's decision: dropped,
        # or kept with reactions
        "oncoming_decisions": {f: held_back[f] / max(plans[f], 1) for f in cfg.families},
        "reactions_kept": cfg.reactions,
    }
    write_dataset(out, frames.build(), meta)
    return rates


def _round_config(
    cfg: DaggerConfig, init: Checkpoint, run: Path, planner: str, r: int
) -> PretrainConfig:
    """Round r's training: a warm start from ``planner`` on demonstrations + rounds 0..r."""
    return PretrainConfig(
        data=cfg.data,
        aggregate=[str(run / f"round_{i}" / "demos") for i in range(r + 1)],
        init=planner,
        out=str(run / f"round_{r}" / "pretrain"),
        seed=cfg.seed,
        threads=cfg.threads,
        planner=from_dict(PlannerConfig, init.config["planner"]),
        # the swap the planner was pretrained with (none before the option existed)
        ego_motion_swap=init.config.get("ego_motion_swap", 0.0),
        optim=PretrainOptimConfig(
            lr=cfg.train.lr,
            batch_size=cfg.train.batch_size,
            epochs=cfg.train.epochs,
            t0=cfg.train.epochs,
            t_mult=1,
        ),
    )


def final_checkpoint(out: str | Path) -> Path:
    """Where a finished aggregation run keeps its planner."""
    return Path(out) / "checkpoints" / "best.pt"


def dagger(cfg: DaggerConfig, resume: bool = False) -> Path:
    """Run (or continue) every round; returns the aggregated planner's checkpoint."""
    run = Path(cfg.out)
    if (run / "config.yaml").exists() and not resume:
        raise ConfigError(f"{run} already holds a run; pass --resume or choose another out=DIR")
    demos = DemoDataset.load(cfg.data)
    check_families(cfg, demos.meta.get("families", []))
    init = load_checkpoint(cfg.init, kind=CHECKPOINT_KIND)
    control_steps = demos.meta.get("config", {}).get("control_steps", 5)
    if not (run / "config.yaml").exists():
        save_config(cfg, run)
    summary = []
    planner = cfg.init
    for r in range(cfg.rounds):
        seeds = round_seeds(cfg, tuple(demos.meta["seeds"]), r)
        data = run / f"round_{r}" / "demos"
        if not (data / "meta.json").exists():
            if data.exists():  # an interrupted write: a dataset is complete once meta.json is
                shutil.rmtree(data)
            rates = relabel_rollouts(cfg, planner, seeds, data, control_steps)
            print(
                f"dagger round {r}: planner success on its own rollouts "
                + ", ".join(f"{f} {v:.1f}%" for f, v in rates.items()),
                flush=True,
            )
        meta = json.loads((data / "meta.json").read_text())
        summary.append(
            {
                "round": r,
                "planner": planner,
                "success": meta["planner_success"],
                "frames": meta["frames"],
            }
        )
        (run / "rounds.json").write_text(json.dumps(summary, indent=2) + "\n")
        round_cfg = _round_config(cfg, init, run, planner, r)
        last = Path(round_cfg.out) / "checkpoints" / "last.pt"
        if not finished(last, "epoch", cfg.train.epochs):
            pretrain(round_cfg, resume=last.exists())
        planner = str(Path(round_cfg.out) / "checkpoints" / "best.pt")
    final = final_checkpoint(run)
    final.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(planner, final.with_suffix(".tmp"))
    final.with_suffix(".tmp").replace(final)
    return final
