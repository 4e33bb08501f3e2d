"""Expert demonstrations: episodes of the privileged expert, filtered and written as a dataset.

Each frame holds the observation the policy will see, the expert's plan (the imitation target),
its temporal waypoints (10 points every 0.25 s, for the ablation) and episode / step / seed /
family ids. Episodes come from the demo seed range only and run on worker processes.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from tqdm import tqdm

from envs import FAMILIES
from envs.claims import share_tasks, worker_claims
from envs.expert import Expert
from envs.plan import N_PATH_POINTS
from envs.scenario import family_name
from envs.seeds import SEED_RANGES
from envs.wrappers import make_plan_env
from rl_bridge.config import param, to_dict
from rl_bridge.data import FRAME_KEYS, FilterStats, changed_frames, filter_frames, write_dataset
from rl_bridge.errors import ConfigError
from rl_bridge.families import load_families


@dataclass
class FilterConfig:
    enabled: bool = param(True, "the paper's frame filter (App. D.1); off keeps every frame")
    speed_tol: float = param(0.1, "[m/s] keep a frame whose target speed changed by more", ge=0)
    angle_tol_deg: float = param(
        0.5, "[deg] keep a frame whose bearing to any path point changed by more", ge=0
    )
    keep_fraction: float = param(0.14, "share of the unchanged frames kept at random", ge=0, le=1)


@dataclass
class PerturbConfig:
    """Recovery data: some plans are executed with an error, the label stays the expert's plan.

    Imitation alone never sees the ego off the lane centre, so a small closed-loop error grows
    into a drift off the road (covariate shift); perturbed executions show how to recover.
    """

    prob: float = param(0.25, "share of plan steps executed with a perturbation", ge=0, le=1)
    lateral: float = param(1.5, "[m] max lateral shift of the executed path", ge=0)
    speed: float = param(3.0, "[m/s] max change of the executed target speed", ge=0)


@dataclass
class CollectConfig:
    out: str = param("runs/demos", "dataset directory to create")
    families: list[str] = param(
        ["clear", "parked", "stop-and-go"],
        "families to demonstrate: role demo, names or scenario YAML paths",
    )
    episodes: int = param(1000, "episodes per family", ge=1)
    seed_start: int = param(0, "first episode seed; seeds must lie in the demo range", ge=0)
    workers: int = param(2, "worker processes", ge=1)
    control_steps: int = param(5, "control steps per plan (10 Hz control, 2 Hz plans)", ge=1)
    seed: int = param(0, "seed of the filter's random 14%")
    filter: FilterConfig = field(default_factory=FilterConfig)
    perturb: PerturbConfig = field(default_factory=PerturbConfig)


def episode_seeds(cfg: CollectConfig) -> list[int]:
    """The demo seeds of this config; refuses any that fall outside the demo range."""
    demo = SEED_RANGES["demo"]
    stop = cfg.seed_start + cfg.episodes * len(cfg.families)
    if cfg.seed_start < demo.start or stop > demo.stop:
        clash = [
            name
            for name, r in SEED_RANGES.items()
            if name != "demo" and cfg.seed_start < r.stop and r.start < stop
        ]
        also = f" (it overlaps the {', '.join(clash)} seeds)" if clash else ""
        raise ConfigError(
            f"config key 'seed_start': seeds {cfg.seed_start}..{stop - 1} leave the demo range "
            f"{demo.start}..{demo.stop - 1}{also}"
        )
    return list(range(cfg.seed_start, stop))


_ENVS: dict[tuple[str, int], object] = {}  # one env per family in each worker process


def perturb_plan(plan: np.ndarray, rng: np.random.Generator, cfg: PerturbConfig) -> np.ndarray:
    """The plan shifted sideways (ramping in over the first 20 m) and with a speed error."""
    out = plan.copy()
    ramp = np.minimum(1.0, np.arange(1, N_PATH_POINTS + 1) * 5.0 / 20.0)
    out[1:-1:2] += rng.uniform(-cfg.lateral, cfg.lateral) * ramp
    out[-1] = max(0.0, out[-1] + rng.uniform(-cfg.speed, cfg.speed))
    return out


def record_expert_episode(
    family: str, seed: int, control_steps: int = 5, perturb: PerturbConfig | None = None
) -> dict[str, np.ndarray | bool]:
    """One expert episode -> its frames, whether it succeeded, and at how many of its plans
    oncoming traffic held the expert back (one env per family and process, kept for the next
    episode)."""
    perturb = PerturbConfig() if perturb is None else perturb
    rng = np.random.default_rng([seed, 1])
    env = _ENVS.get((family, control_steps))
    if env is None:
        env = _ENVS[(family, control_steps)] = make_plan_env(family, control_steps)
    expert = Expert()
    obs, info = env.reset(seed=seed)
    observations, plans, temporals = [], [], []
    held_back = 0
    done = False
    while not done:
        plan, temporal = expert.plan_with_temporal(env)
        held_back += expert.held_back
        observations.append(obs)
        plans.append(plan)
        temporals.append(temporal)
        if rng.random() < perturb.prob:
            plan = perturb_plan(plan, rng, perturb)
        obs, _, terminated, truncated, info = env.step(plan)
        done = terminated or truncated
    return {
        "observation": np.stack(observations).astype(np.float32),
        "expert_plan": np.stack(plans).astype(np.float32),
        "temporal": np.stack(temporals).astype(np.float32),
        "success": bool(info["success"]),
        "held_back": held_back,
    }


def _record_task(task: tuple[str, int, int, PerturbConfig]) -> dict[str, np.ndarray | bool]:
    family, seed, control_steps, perturb = task
    return record_expert_episode(family, seed, control_steps, perturb)


def _record_claimed(tasks: list[tuple[str, int, int, PerturbConfig]]) -> dict[int, dict]:
    """Pool worker: the episodes of the tasks it claims, by task index."""
    torch.set_num_threads(1)
    return {i: _record_task(tasks[i]) for i in worker_claims(len(tasks))}


def record_episodes(
    tasks: list[tuple[str, int, int, PerturbConfig]], workers: int
) -> list[dict[str, np.ndarray | bool]]:
    """Every task's episode, in task order, over ``workers`` processes: this one and
    ``workers - 1`` spawned, each claiming its next task (envs.claims), so a collection of a few
    episodes ends before a worker has started, and does not wait for one."""
    bar = tqdm(total=len(tasks), desc="demos", unit="ep")

    def own(claims: Iterator[int]) -> dict[int, dict]:
        episodes = {}
        for i in claims:
            episodes[i] = _record_task(tasks[i])
            bar.n = i + 1  # every task below i is claimed, by one process or another
            bar.refresh()
        return episodes

    parts = share_tasks(
        len(tasks),
        workers,
        own,
        functools.partial(_record_claimed, tasks),
        "a demonstration worker",
    )
    bar.n = len(tasks)
    bar.close()
    episodes = {i: ep for part in parts for i, ep in part.items()}
    return [episodes[i] for i in range(len(tasks))]


class FrameBuilder:
    """Episodes -> dataset frames: the frame filter applied to each, ids attached, then stacked.

    Shared by the demonstrations and the expert-relabelled rollouts of data aggregation, so both
    datasets keep frames by the same rule.
    """

    def __init__(self, cfg: FilterConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.parts: dict[str, list[torch.Tensor]] = {k: [] for k in FRAME_KEYS}
        self.stats = FilterStats(0, 0, 0)
        self.episodes = 0
        self.family_names = list(FAMILIES)  # the dataset's "family" ids index this list

    def family_id(self, family: str) -> int:
        """Built-in families keep their ``FAMILIES`` index; one given by path is appended."""
        name = family_name(family)
        if name not in self.family_names:
            self.family_names.append(name)
        return self.family_names.index(name)

    def add(
        self,
        episode: dict[str, np.ndarray],
        family: str,
        seed: int,
        eligible: np.ndarray | None = None,
    ) -> None:
        """episode: observation (T, V, F), expert_plan (T, P), temporal (T, M, 2) arrays;
        eligible: (T,) bool, the frames that may be kept at all. The filter still judges each
        frame against its true predecessor, so the eligible ones are kept by the same rule."""
        n = len(episode["expert_plan"])
        if self.cfg.enabled:
            keep, stats = filter_frames(
                episode["expert_plan"],
                self.rng,
                self.cfg.speed_tol,
                self.cfg.angle_tol_deg,
                self.cfg.keep_fraction,
            )
        else:
            keep, stats = np.ones(n, dtype=bool), FilterStats(n, n, 0)
        if eligible is not None:
            changed = (
                changed_frames(episode["expert_plan"], self.cfg.speed_tol, self.cfg.angle_tol_deg)
                if self.cfg.enabled
                else keep
            )
            keep = keep & eligible
            stats = FilterStats(
                int(eligible.sum()), int((keep & changed).sum()), int((keep & ~changed).sum())
            )
        self.stats = FilterStats(
            self.stats.frames + stats.frames,
            self.stats.kept_changed + stats.kept_changed,
            self.stats.kept_random + stats.kept_random,
        )
        for key in ("observation", "expert_plan", "temporal"):
            self.parts[key].append(torch.from_numpy(episode[key][keep]))
        kept = int(keep.sum())
        self.parts["episode"].append(torch.full((kept,), self.episodes))
        self.parts["step"].append(torch.from_numpy(np.flatnonzero(keep)).long())
        self.parts["seed"].append(torch.full((kept,), seed))
        self.parts["family"].append(torch.full((kept,), self.family_id(family)))
        self.episodes += 1

    def build(self) -> TensorDict:
        if not self.episodes:
            raise ValueError("no episodes were added")
        return TensorDict(
            {k: torch.cat(v) for k, v in self.parts.items()}, batch_size=[self.stats.kept]
        )


def collect_demos(cfg: CollectConfig) -> Path:
    """Run the expert, filter, write the dataset; returns its directory."""
    load_families(cfg.families, "families", roles=("demo",))
    out = Path(cfg.out)
    if (out / "meta.json").exists():
        raise ConfigError(f"{out} already holds a dataset; choose another out=DIR")
    seeds = episode_seeds(cfg)
    tasks = [
        (family, seeds[i * cfg.episodes + j], cfg.control_steps, cfg.perturb)
        for i, family in enumerate(cfg.families)
        for j in range(cfg.episodes)
    ]
    frames = FrameBuilder(cfg.filter, np.random.default_rng(cfg.seed))
    successes = dict.fromkeys(cfg.families, 0)
    plans, held_back = dict.fromkeys(cfg.families, 0), dict.fromkeys(cfg.families, 0)
    for task, ep in zip(tasks, record_episodes(tasks, cfg.workers), strict=True):
        family, seed = task[:2]
        successes[family] += ep["success"]
        plans[family] += len(ep["expert_plan"])
        held_back[family] += ep["held_back"]
        frames.add(ep, family, seed)
    totals = frames.stats
    meta = {
        "config": to_dict(cfg),
        "families": list(cfg.families),
        "family_names": frames.family_names,
        "seeds": [seeds[0], seeds[-1]],
        "filter": {**asdict(totals), "kept": totals.kept},
        "expert_success": {f: successes[f] / cfg.episodes for f in cfg.families},
        # plans at which the oncoming-traffic check held back or aborted an overtake the expert
        # would otherwise have started or continued: 0 in demonstrations that never wait for it
        "oncoming_decision_share": {f: held_back[f] / plans[f] for f in cfg.families},
    }
    write_dataset(out, frames.build(), meta)
    print(
        f"demos: {len(tasks)} episodes, {totals.frames} frames, kept {totals.kept} "
        f"({totals.kept_changed} changed + {totals.kept_random} random); expert success "
        + ", ".join(f"{f} {100 * s / cfg.episodes:.1f}%" for f, s in successes.items())
    )
    print(
        "demos: plans at which oncoming traffic changed the expert's decision: "
        + ", ".join(
            f"{f} {100 * share:.1f}%" for f, share in meta["oncoming_decision_share"].items()
        )
    )
    return out
