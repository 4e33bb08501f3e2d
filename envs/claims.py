"""Tasks shared by a calling process and its spawned pool workers, each run by exactly one.

Every process takes its next task index from one shared counter when it is ready for one, the
calling process included: a spawned worker needs 5-7 s of imports before its first task, in
which the caller has already run several, the processes finish together whatever their tasks'
lengths, and a run the caller finishes alone need not wait for a worker at all.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from multiprocessing.sharedctypes import Synchronized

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
