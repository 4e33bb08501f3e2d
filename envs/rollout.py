"""Closed-loop evaluation of a planner on scenario families, over worker processes.

A planner is any callable ``planner(obs, env) -> plan``: obs the (11, 8) observation, env the
``PlanEnv`` (privileged planners read the true state through it, learned ones ignore it), plan a
(21,) array. If it has a ``reset()`` method, it is called before every episode; if it has
``plan_batch(obs (n, 11, 8)) -> (n, 21)`` (it needs no privileged state), each worker drives
LOCKSTEP episodes at once with one call per plan step (recorded episodes still run alone). The
caller passes
a picklable zero-argument ``planner_factory`` (a module-level function or a
``functools.partial``); each worker process calls it once, so a learned planner loads its
checkpoint once per worker. Workers run with one torch thread: two processes on two cores is the
fast configuration here, more threads oversubscribe the CPU.

Episodes are (family, seed) pairs, a family given by name or scenario YAML path and reported by
name: the first ``episodes`` seeds of ``seed_stage``'s range (envs.seeds) for every family, so
every planner meets the same episodes. Results do not depend on
the number of workers.

``record_episode`` runs one episode in the calling process and returns its frames (the plan drawn
on them); ``write_gif`` writes frames at the GIF rate used everywhere here.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import imageio.v3 as iio
import numpy as np
import torch

from envs.metrics import EpisodeMetrics, aggregate
from envs.scenario import FAMILIES, family_name
from envs.seeds import seeds as seed_list
from envs.wrappers import PlanEnv, make_plan_env

LOCKSTEP = 16  # episodes a batch planner drives together in each worker
GIF_EVERY = 2  # keep every 2nd control-step frame: 5 frames per simulated second
GIF_FRAME_MS = 100  # [ms] so a GIF plays at twice real time


class Planner(Protocol):
    def __call__(self, obs: np.ndarray, env: PlanEnv) -> np.ndarray: ...


class BatchPlanner(Planner, Protocol):
    """A planner that needs only observations, so many episodes can share one call."""

    def plan_batch(self, obs: np.ndarray) -> np.ndarray:
        """obs (n, 11, 8) -> plans (n, 21)."""
        ...


def run_episode(env: PlanEnv, planner: Planner, seed: int, family: str) -> EpisodeMetrics:
    """One episode from ``reset(seed=seed)`` to its end."""
    if hasattr(planner, "reset"):
        planner.reset()
    obs, info = env.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(planner(obs, env))
        done = terminated or truncated
    return EpisodeMetrics.from_info(info, family_name(family), seed)


def write_gif(
    path: str | Path, frames: Sequence[np.ndarray], every: int = GIF_EVERY, last_ms: int = 0
) -> None:
    """frames: control-step frames (H, W, 3) -> a looping GIF of every ``every``-th one,
    GIF_FRAME_MS each (``every=1`` for frames already picked); ``last_ms`` [ms] holds the last
    frame longer, so the end is seen before the loop restarts."""
    picked = np.stack(frames[::every])
    durations = [GIF_FRAME_MS] * len(picked)
    durations[-1] = max(durations[-1], last_ms)
    iio.imwrite(path, picked, duration=durations, loop=0)


def record_episode(
    planner: Planner,
    family: str,
    seed: int,
    control_steps: int = 5,
    draw_plan: bool = True,
) -> tuple[list[np.ndarray], EpisodeMetrics]:
    """One rendered episode: (its control-step frames (H, W, 3), its metrics)."""
    env = make_plan_env(family, control_steps, record_frames=True, draw_plan=draw_plan)
    try:
        metrics = run_episode(env, planner, seed, family)
        return env.frames, metrics
    finally:
        env.close()


def _run_tasks(
    planner_factory: Callable[[], Planner],
    tasks: Sequence[tuple[str, int, bool]],
    control_steps: int,
    video_dir: str | None,
) -> list[EpisodeMetrics]:
    """Worker body: run (family, seed, record_video) tasks with one planner instance."""
    torch.set_num_threads(1)
    planner = planner_factory()
    envs: dict[tuple[str, bool], PlanEnv] = {}
    out = []
    if hasattr(planner, "plan_batch"):
        out = run_lockstep(planner, [t for t in tasks if not t[2]], control_steps)
        tasks = [t for t in tasks if t[2]]
    for family, seed, record in tasks:
        key = (family, record)
        if key not in envs:
            envs[key] = make_plan_env(family, control_steps, record_frames=record)
        env = envs[key]
        out.append(run_episode(env, planner, seed, family))
        if record and video_dir is not None:
            write_gif(Path(video_dir) / f"{family_name(family)}.gif", env.frames)
    for env in envs.values():
        env.close()
    return out


StepHook = Callable[[int, PlanEnv, np.ndarray, np.ndarray], np.ndarray]


def run_lockstep(
    planner: BatchPlanner,
    tasks: Sequence[tuple[str, int, bool]],
    control_steps: int,
    on_step: StepHook | None = None,
) -> list[EpisodeMetrics]:
    """Episodes in groups of LOCKSTEP that advance together: one ``plan_batch`` call plans for
    every running episode of the group (a learned plan costs about as much for 16 as for 1).

    on_step(i, env, obs, plan) -> the plan to execute: called before every step of task i, so a
    caller can watch each state (or replace the plan) without a loop of its own.
    """
    pool: dict[str, list[PlanEnv]] = {}
    out = []
    for start in range(0, len(tasks), LOCKSTEP):
        group = tasks[start : start + LOCKSTEP]
        taken: dict[str, int] = {}
        envs = []
        for family, _, _ in group:
            free = pool.setdefault(family, [])
            taken[family] = taken.get(family, 0) + 1
            if taken[family] > len(free):
                free.append(make_plan_env(family, control_steps))
            envs.append(free[taken[family] - 1])
        obs = [env.reset(seed=seed)[0] for env, (_, seed, _) in zip(envs, group, strict=True)]
        results: list[EpisodeMetrics | None] = [None] * len(group)
        running = list(range(len(group)))
        while running:
            plans = planner.plan_batch(np.stack([obs[i] for i in running]))
            still = []
            for i, plan in zip(running, plans, strict=True):
                if on_step is not None:
                    plan = on_step(start + i, envs[i], obs[i], plan)
                obs[i], _, terminated, truncated, info = envs[i].step(plan)
                if terminated or truncated:
                    name = family_name(group[i][0])
                    results[i] = EpisodeMetrics.from_info(info, name, group[i][1])
                else:
                    still.append(i)
            running = still
        out.extend(r for r in results if r is not None)
    for env in (e for envs_of_family in pool.values() for e in envs_of_family):
        env.close()
    return out


def evaluate_episodes(
    planner_factory: Callable[[], Planner],
    families: Sequence[str] = FAMILIES,
    episodes: int = 50,
    seed_stage: str = "eval",
    seed_offset: int = 0,
    workers: int = 2,
    control_steps: int = 5,
    video_dir: str | Path | None = None,
) -> list[EpisodeMetrics]:
    """Every episode's metrics, sorted by (family order, seed).

    video_dir: write ``<family>.gif`` of each family's first episode there (rendered frames).
    """
    episode_seeds = seed_list(seed_stage, episodes, seed_offset)
    tasks = [
        (family, seed, video_dir is not None and i == 0)
        for family in families
        for i, seed in enumerate(episode_seeds)
    ]
    video = None
    if video_dir is not None:
        Path(video_dir).mkdir(parents=True, exist_ok=True)
        video = str(video_dir)
    if workers <= 1:
        results = _run_tasks(planner_factory, tasks, control_steps, video)
    else:
        chunks = [tasks[i::workers] for i in range(workers)]
        with mp.get_context("spawn").Pool(workers) as pool:
            parts = pool.starmap(
                _run_tasks, [(planner_factory, c, control_steps, video) for c in chunks]
            )
        results = [m for part in parts for m in part]
    order = {family_name(f): i for i, f in enumerate(families)}
    return sorted(results, key=lambda m: (order[m.family], m.seed))


def evaluate(
    planner_factory: Callable[[], Planner],
    families: Sequence[str] = FAMILIES,
    episodes: int = 50,
    seed_stage: str = "eval",
    seed_offset: int = 0,
    workers: int = 2,
    control_steps: int = 5,
    video_dir: str | Path | None = None,
) -> dict[str, dict[str, float]]:
    """Aggregated metrics per family: ``{family: {"success_rate": ..., ..., "episodes": n}}``.

    Arguments as ``evaluate_episodes``; summary keys and units in envs.metrics.
    """
    eps = evaluate_episodes(
        planner_factory,
        families,
        episodes,
        seed_stage,
        seed_offset,
        workers,
        control_steps,
        video_dir,
    )
    names = [family_name(f) for f in families]
    return {f: aggregate([m for m in eps if m.family == f]) for f in names}
