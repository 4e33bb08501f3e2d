"""The one error envs raises on behalf of its worker processes (envs never imports rl_bridge)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


class WorkerError(RuntimeError):
    """An episode worker raised: the run stops at once, with the worker's error in one line.

    Scripts report it like a user error (one line, exit code 2): whatever failed in a worker,
    a bad planner, checkpoint or scenario, is named by its message."""


@contextmanager
def worker_errors(what: str) -> Iterator[None]:
    """Around the reading of a pool's results: a worker's exception -> WorkerError naming it."""
    try:
        yield
    except WorkerError:
        raise
    except Exception as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise WorkerError(f"{what} failed ({type(exc).__name__}: {reason})") from None
