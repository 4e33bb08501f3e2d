"""Closed-loop evaluation of a planner on scenario families, over worker processes.

A planner is any callable ``planner(obs, env) -> plan``: obs the (11, 9) observation, env the
``PlanEnv`` (privileged planners read the true state through it, learned ones ignore it), plan a
(21,) array. If it has a ``reset()`` method, it is called before every episode; if it has
``plan_batch(obs (n, 11, 9)) -> (n, 21)`` (it needs no privileged state), each worker drives
up to POOL episodes at once with one call per plan step. The caller passes a picklable
zero-argument ``planner_factory`` (a module-level function or a ``functools.partial``); each
worker process calls it once, so a learned planner loads its checkpoint once per worker. Workers
run with one torch thread: two processes on two cores is the fast configuration here, more
threads oversubscribe the CPU. The calling process is one of the workers, and every worker
claims its next episode from a shared counter when one of its own ends: a spawned worker's
start-up (5 s of imports) then costs one core those seconds instead of stalling the run, the
workers finish together whatever their episodes' lengths, and an evaluation of a few episodes,
which the calling process finishes before a worker has started, does not wait for one.

Episodes are (family, seed) pairs, a family given by name or scenario YAML path and reported by
name: the first ``episodes`` seeds of ``seed_stage``'s range (envs.seeds) for every family, so
every planner meets the same episodes. Results do not depend on the number of workers as long as
a batch planner's plan for a row does not depend on the rows planned beside it (rl_bridge's
checkpoint planner plans in fixed-size chunks for that reason).

``record_episode`` runs one episode in the calling process and returns its frames (the plan drawn
on them); ``write_gif`` writes frames at the GIF rate used everywhere here.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Protocol

import imageio.v3 as iio
import numpy as np
import torch
from PIL import Image

from envs.claims import share_tasks, worker_claims
from envs.metrics import EpisodeMetrics, aggregate
from envs.scenario import FAMILIES, family_name, load_scenario
from envs.seeds import seeds as seed_list
from envs.wrappers import PlanEnv, make_plan_env

POOL = 64  # episodes a batch planner drives at once in each worker
GIF_EVERY = 2  # keep every 2nd control-step frame: 5 frames per simulated second
GIF_FRAME_MS = 100  # [ms] so a GIF plays at twice real time


class Planner(Protocol):
    def __call__(self, obs: np.ndarray, env: PlanEnv) -> np.ndarray: ...


class BatchPlanner(Planner, Protocol):
    """A planner that needs only observations, so many episodes can share one call."""

    def plan_batch(self, obs: np.ndarray) -> np.ndarray:
        """obs (n, 11, 9) -> plans (n, 21)."""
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
    picked = frames[::every]
    durations = [GIF_FRAME_MS] * len(picked)
    durations[-1] = max(durations[-1], last_ms)
    indexed = _indexed(picked)
    if indexed is None:  # Pillow quantizes each frame (lossy, 3.6x slower)
        iio.imwrite(path, np.stack(picked), duration=durations, loop=0)
        return
    colours, indices = indexed
    images = [Image.fromarray(index, "P") for index in indices]
    for image in images:
        image.putpalette(colours.tobytes())
    images[0].save(path, save_all=True, append_images=images[1:], duration=durations, loop=0)


def _indexed(frames: Sequence[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]] | None:
    """(palette (k, 3) uint8, each frame's (H, W) uint8 palette indices) of frames with at most
    256 colours in all, else None. A rendered scene holds a few dozen, a report's labelled
    panels about 200 (214 in the tiny quickstart's): one exact palette for every frame saves
    Pillow's quantization of each (8.7 -> 2.4 s for that report's 191 frames of 546 x 800)."""
    codes = []  # each frame's colours as 0xRRGGBB
    for frame in frames:
        rgb = frame.astype(np.uint32)
        codes.append((rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2])
    seen = np.zeros(1 << 24, dtype=bool)
    for code in codes:
        seen[code] = True
    palette = np.flatnonzero(seen)
    if len(palette) > 256:
        return None
    index = np.zeros(1 << 24, dtype=np.uint8)
    index[palette] = np.arange(len(palette))
    colours = np.stack([palette >> 16, (palette >> 8) & 255, palette & 255], -1).astype(np.uint8)
    return colours, [index[code] for code in codes]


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


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """torch at n threads inside, the caller's count back after: one plan at a time is fastest
    on one thread here (more oversubscribe the cores), and the calling process of an evaluation
    is one of its workers."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _run_tasks(
    planner_factory: Callable[[], Planner],
    control_steps: int,
    video_dir: str | None,
    tasks: Sequence[tuple[str, int, bool]],
    order: Iterable[int] | None = None,
) -> list[EpisodeMetrics]:
    """Worker body: run the (family, seed, record_video) tasks that ``order`` yields (every
    task, in turn, by default) with one planner instance, at one torch thread."""
    with torch_threads(1):
        return _run_planner(planner_factory(), control_steps, video_dir, tasks, order)


def _pool_worker(
    planner_factory: Callable[[], Planner],
    control_steps: int,
    video_dir: str | None,
    tasks: Sequence[tuple[str, int, bool]],
) -> list[EpisodeMetrics]:
    return _run_tasks(planner_factory, control_steps, video_dir, tasks, worker_claims(len(tasks)))


def _run_planner(
    planner: Planner | BatchPlanner,
    control_steps: int,
    video_dir: str | None,
    tasks: Sequence[tuple[str, int, bool]],
    order: Iterable[int] | None,
) -> list[EpisodeMetrics]:
    def save_gif(i: int, env: PlanEnv) -> None:
        if tasks[i][2] and video_dir is not None:
            write_gif(Path(video_dir) / f"{family_name(tasks[i][0])}.gif", env.frames)

    if hasattr(planner, "plan_batch"):
        return run_lockstep(planner, tasks, control_steps, on_end=save_gif, order=order)
    envs: dict[tuple[str, bool], PlanEnv] = {}
    out = []
    for i in range(len(tasks)) if order is None else order:
        family, seed, record = tasks[i]
        key = (family, record)
        if key not in envs:
            envs[key] = make_plan_env(family, control_steps, record_frames=record)
        out.append(run_episode(envs[key], planner, seed, family))
        save_gif(i, envs[key])
    for env in envs.values():
        env.close()
    return out


StepHook = Callable[[int, PlanEnv, np.ndarray, np.ndarray], np.ndarray]


def run_lockstep(
    planner: BatchPlanner,
    tasks: Sequence[tuple[str, int, bool]],
    control_steps: int,
    on_step: StepHook | None = None,
    on_end: Callable[[int, PlanEnv], None] | None = None,
    order: Iterable[int] | None = None,
) -> list[EpisodeMetrics]:
    """(family, seed, record_frames) episodes, up to POOL at once: one ``plan_batch`` call plans
    for every running episode, and an episode that ends hands its env to the next task, so the
    planner's batch stays full until the last tasks. Returns the metrics of the tasks run (those
    ``order`` yields; every task, in turn, by default) in task order.

    on_step(i, env, obs, plan) -> the plan to execute: called before every step of task i, so a
    caller can watch each state (or replace the plan) without a loop of its own; on_end(i, env)
    after task i's last step, before its env is reused (its frames, when recorded, are whole).
    """
    free: dict[tuple[str, bool], list[PlanEnv]] = {}
    # every family loaded, and so checked, before the first episode; a pool then builds up to
    # POOL envs per family from its one copy
    scenarios = {family: load_scenario(family) for family in {task[0] for task in tasks}}
    results: dict[int, EpisodeMetrics] = {}  # task index -> its metrics
    running: dict[int, tuple[PlanEnv, np.ndarray]] = {}  # task index -> its env, last obs
    waiting = iter(range(len(tasks)) if order is None else order)

    def start(i: int) -> None:
        family, seed, record = tasks[i]
        envs = free.setdefault((family, record), [])
        if envs:
            env = envs.pop()
        else:
            env = make_plan_env(scenarios[family], control_steps, record_frames=record)
        running[i] = env, env.reset(seed=seed)[0]

    for i in itertools.islice(waiting, POOL):
        start(i)
    while running:
        order = list(running)
        plans = planner.plan_batch(np.stack([running[i][1] for i in order]))
        for i, plan in zip(order, plans, strict=True):
            env, obs = running[i]
            if on_step is not None:
                plan = on_step(i, env, obs, plan)
            obs, _, terminated, truncated, info = env.step(plan)
            if not (terminated or truncated):
                running[i] = env, obs
                continue
            family, seed, record = tasks[i]
            results[i] = EpisodeMetrics.from_info(info, family_name(family), seed)
            if on_end is not None:
                on_end(i, env)
            del running[i]
            free[(family, record)].append(env)
            following = next(waiting, None)
            if following is not None:
                start(following)
    for env in (e for envs in free.values() for e in envs):
        env.close()
    return [results[i] for i in sorted(results)]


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
    tasks = evaluation_tasks(families, episodes, seed_stage, seed_offset, video_dir is not None)
    video = None
    if video_dir is not None:
        Path(video_dir).mkdir(parents=True, exist_ok=True)
        video = str(video_dir)
    parts = share_tasks(
        len(tasks),
        workers,
        functools.partial(_run_tasks, planner_factory, control_steps, video, tasks),
        functools.partial(_pool_worker, planner_factory, control_steps, video, tasks),
        "an evaluation worker",
    )
    return in_family_order([m for part in parts for m in part], families)


def evaluation_tasks(
    families: Sequence[str], episodes: int, seed_stage: str, seed_offset: int, video: bool
) -> list[tuple[str, int, bool]]:
    """The (family, seed, record_video) episodes of an evaluation: the same seeds for every
    family, each family's first recorded when ``video``."""
    episode_seeds = seed_list(seed_stage, episodes, seed_offset)
    return [
        (family, seed, video and i == 0)
        for family in families
        for i, seed in enumerate(episode_seeds)
    ]


def run_share(
    planner_factory: Callable[[], Planner],
    control_steps: int,
    tasks: Sequence[tuple[str, int, bool]],
    share: int,
    shares: int,
) -> list[EpisodeMetrics]:
    """Tasks share, share + shares, ...: a fixed split of an evaluation over processes that
    outlive it (fine-tuning's validations). The results are ``evaluate_episodes``'s, since no
    episode depends on the process that runs it."""
    return _run_tasks(planner_factory, control_steps, None, tasks, range(share, len(tasks), shares))


def in_family_order(
    results: Iterable[EpisodeMetrics], families: Sequence[str]
) -> list[EpisodeMetrics]:
    """Episodes sorted by (family order, seed), whichever process ran each."""
    order = {family_name(f): i for i, f in enumerate(families)}
    return sorted(results, key=lambda m: (order[m.family], m.seed))


def by_family(
    episodes: Sequence[EpisodeMetrics], families: Sequence[str]
) -> dict[str, dict[str, float]]:
    """Aggregated metrics per family, in family order (envs.metrics)."""
    names = [family_name(f) for f in families]
    return {f: aggregate([m for m in episodes if m.family == f]) for f in names}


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
    return by_family(eps, families)
