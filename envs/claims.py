"""Tasks shared by a calling process and its spawned pool workers, each run by exactly one.

Every process takes its next task index from one shared counter when it is ready for one, the
calling process included: a spawned worker needs 5-7 s of imports before its first task, in
which the caller has already run several, the processes finish together whatever their tasks'
lengths, and a run the caller finishes alone need not wait for a worker at all.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterator
from multiprocessing.sharedctypes import Synchronized
from typing import TypeVar

from envs.errors import worker_errors

R = TypeVar("R")

_counter: Synchronized | None = None  # in a pool worker: the counter its pool shares


def share_claims(counter: Synchronized) -> None:
    """Pool initializer: a synchronized value reaches a spawned worker only at its start."""
    global _counter
    _counter = counter


def worker_claims(n: int) -> Iterator[int]:
    """A pool worker's claims among n tasks (the pool started with ``share_claims``)."""
    assert _counter is not None, "a pool worker starts through share_claims"
    return claimed(n, _counter)


def claimed(
    n: int, counter: Synchronized, before: Callable[[], None] = lambda: None
) -> Iterator[int]:
    """Task indices below n, each yielded to exactly one of the processes sharing ``counter``.

    before() runs ahead of every claim: the calling process checks its pool workers there."""
    while True:
        before()
        with counter.get_lock():
            i = counter.value
            counter.value += 1
        if i >= n:
            return
        yield i


def share_tasks(
    n: int,
    workers: int,
    caller: Callable[[Iterator[int]], R],
    worker: Callable[[], R],
    what: str,
) -> list[R]:
    """n tasks over ``workers`` processes: ``caller(claims)`` runs here on the indices this
    process claims, ``worker()`` in each of ``workers - 1`` spawned ones (a picklable callable
    that claims through ``worker_claims(n)``). Returns the caller's result, then the workers'
    if any task was left to them: when the caller claimed every task, leaving the pool ends
    the workers' start-ups unwaited for. A worker's error ends the run at the caller's next
    claim, as a WorkerError naming ``what``."""
    if workers <= 1:
        return [caller(iter(range(n)))]
    ctx = mp.get_context("spawn")
    counter = ctx.Value("i", 0)
    with (
        ctx.Pool(workers - 1, initializer=share_claims, initargs=(counter,)) as pool,
        worker_errors(what),
    ):
        spawned = [pool.apply_async(worker) for _ in range(workers - 1)]

        def raise_a_workers_error() -> None:
            for part in spawned:
                if part.ready() and not part.successful():
                    part.get()

        taken = []  # the caller's claims

        def own_claims() -> Iterator[int]:
            for i in claimed(n, counter, before=raise_a_workers_error):
                taken.append(i)
                yield i

        own = caller(own_claims())
        if len(taken) == n:  # none was left to the workers
            return [own]
        return [own, *(part.get() for part in spawned)]
