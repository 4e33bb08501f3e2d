"""Evaluation gives per-family summaries independent of the worker count and of the pool."""

import functools
import multiprocessing as mp

import numpy as np
import pytest
from synthetic import random_obs

from envs import claims, rollout
from envs.baselines import keep_planner
from envs.metrics import SUMMARY_KEYS
from envs.rollout import evaluate, evaluate_episodes
from envs.seeds import seeds
from rl_bridge.benchmark import write_random_init
from rl_bridge.evaluate import PLAN_CHUNK, CheckpointPlanner
from rl_bridge.policy import PlannerConfig


@pytest.mark.expensive
def test_evaluate_two_workers_matches_one(tmp_path):
    families = ["clear", "parked"]
    one = evaluate(keep_planner, families, episodes=2, workers=1)
    two = evaluate(keep_planner, families, episodes=2, workers=2, video_dir=tmp_path)
    assert one == two
    assert set(one["clear"]) == set(SUMMARY_KEYS) and one["clear"]["episodes"] == 2
    assert one["clear"]["success_rate"] == 0.0
    assert (tmp_path / "clear.gif").stat().st_size > 0


def test_evaluate_in_process():
    result = evaluate(keep_planner, ["clear"], episodes=1, workers=1)
    assert result["clear"]["episodes"] == 1 and result["clear"]["timeout_rate"] == 100.0


def test_pooled_evaluation_plans_each_episode_as_if_it_ran_alone(tmp_path, monkeypatch):
    """Episodes that share planner calls, in any number, get the plans they would get alone.

    The default network's size: whether a CPU kernel rounds a row by its position in the batch
    depends on the shapes (at 2 heads of 32 it does), and the default's is what must hold.
    """
    checkpoint = write_random_init(tmp_path, PlannerConfig())
    planner = CheckpointPlanner(checkpoint)
    obs = random_obs(PLAN_CHUNK + 6).numpy()
    together = planner.plan_batch(obs)
    for n in range(1, PLAN_CHUNK + 7):  # every call size a pool makes, and past a chunk
        assert np.array_equal(planner.plan_batch(obs[:n]), together[:n]), n
    assert np.array_equal(planner.plan_batch(obs[PLAN_CHUNK:][::-1]), together[PLAN_CHUNK:][::-1])
    assert np.array_equal(planner(obs[3]), together[3])

    factory = functools.partial(CheckpointPlanner, checkpoint)
    pooled = evaluate_episodes(factory, ["clear", "parked"], episodes=3, workers=1)
    monkeypatch.setattr(rollout, "POOL", 1)
    alone = evaluate_episodes(factory, ["clear", "parked"], episodes=3, workers=1)
    assert pooled == alone and len(pooled) == 6

    # a spawned worker, claiming from the counter (here alone on it), plans as the caller does
    tasks = [(f, seed, False) for f in ("clear", "parked") for seed in seeds("eval", 3)]
    ctx = mp.get_context("spawn")
    counter = ctx.Value("i", 0)
    with ctx.Pool(1, initializer=claims.share_claims, initargs=(counter,)) as pool:
        child = pool.apply(rollout._pool_worker, (factory, 5, None, tasks))
    assert child == pooled


def test_processes_sharing_a_counter_claim_every_task_once():
    counter = mp.get_context("spawn").Value("i", 0)
    first, second = claims.claimed(7, counter), claims.claimed(7, counter)
    taken = [next(first), next(second), next(second), *first, *second]
    assert sorted(taken) == list(range(7)) and taken[:3] == [0, 1, 2]


def _planner_broken_in_a_spawned_worker():
    if mp.parent_process() is not None:
        raise ValueError("no planner in this worker")
    return keep_planner()


def _broken_planner():
    raise ValueError("no planner here\nsecond line")


def _planner_slow_to_start_in_a_spawned_worker():
    if mp.parent_process() is not None:
        import time

        time.sleep(600)
    return keep_planner()


def test_an_evaluation_the_caller_finishes_alone_does_not_wait_for_its_workers():
    """A spawned worker's start-up (5-7 s of imports) outlasts a few episodes: when the calling
    process has claimed every task, the run ends without waiting for the worker to start."""
    import time

    start = time.monotonic()
    metrics = evaluate_episodes(
        _planner_slow_to_start_in_a_spawned_worker, ["clear"], episodes=2, workers=2
    )
    assert [m.seed for m in metrics] == seeds("eval", 2)
    assert time.monotonic() - start < 120


def test_a_worker_error_stops_the_evaluation_at_once_in_one_line():
    """An exception in an evaluation worker ends the run with its first line (a pool's starmap
    would wait for every other worker's episodes first)."""
    import time

    from envs.errors import WorkerError
    from envs.rollout import evaluate_episodes

    start = time.monotonic()
    with pytest.raises(
        WorkerError, match=r"^an evaluation worker failed \(ValueError: no planner here\)$"
    ):
        evaluate_episodes(_broken_planner, ["clear"], episodes=4, workers=2)
    assert time.monotonic() - start < 30


def test_a_spawned_workers_error_stops_the_calling_process_at_its_next_episode():
    """The calling process runs episodes too: a spawned worker's error must end them at the
    next claim, not after the caller's share (600 keep-planner timeouts)."""
    import time

    from envs.errors import WorkerError

    start = time.monotonic()
    with pytest.raises(WorkerError, match=r"\(ValueError: no planner in this worker\)$"):
        evaluate_episodes(_planner_broken_in_a_spawned_worker, ["clear"], episodes=600, workers=2)
    assert time.monotonic() - start < 45
