"""Expert demonstrations: any process that claims an episode records the same one."""

from __future__ import annotations

import multiprocessing as mp

import numpy as np

from envs import claims
from envs.seeds import seeds
from rl_bridge import collect
from rl_bridge.collect import PerturbConfig, record_episodes


def test_a_spawned_worker_records_the_episodes_the_caller_would():
    """Episodes go to whichever process claims them first, and the dataset adds them in task
    order: a worker's must be the caller's, array for array (perturbations included)."""
    tasks = [
        (family, seed, 5, PerturbConfig())
        for family in ("clear", "parked")
        for seed in seeds("demo", 1)
    ]
    alone = record_episodes(tasks, workers=1)
    ctx = mp.get_context("spawn")
    counter = ctx.Value("i", 0)
    with ctx.Pool(1, initializer=claims.share_claims, initargs=(counter,)) as pool:
        spawned = pool.apply(collect._record_claimed, (tasks,))
    assert sorted(spawned) == [0, 1]
    for i, episode in enumerate(alone):
        assert episode.keys() == spawned[i].keys()
        for key, value in episode.items():
            assert np.array_equal(value, spawned[i][key]), key
