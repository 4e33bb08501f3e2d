"""Torch threads that follow the machine's load: a training loop's updates run at the faster of
its configured threads and one thread, timed on the loop's own updates every so often.

On 2 cores, a 2-thread pretraining update beside one busy process ran 4.7x slower than alone
(OpenMP threads spin at every barrier while their partner's core is taken), and a 1-thread one
no slower at all. Waiting passively instead (OMP_WAIT_POLICY=PASSIVE) bounded the slowdown at
1.5x but cost 15-40 % on an idle machine. Timing the updates themselves catches both cases, and
whatever else a machine does.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import torch

MARGIN = 0.85  # one thread is kept when it takes under this share of the configured count's time


class ThreadTuner:
    """``with tuner.timed(): update()`` runs each update at the thread count chosen last.

    Every ``every`` updates it re-times: ``trials`` updates at each candidate (the configured
    count, then 1), after one warm-up each, and keeps one thread when its median is below MARGIN
    times the configured count's. A thread count changes how sums are split and so their
    rounding: a run whose choice flipped is not bit-identical to one whose choice did not.
    ``adapt=False`` keeps the configured count.
    """

    def __init__(
        self,
        threads: int,
        adapt: bool = True,
        every: int = 200,
        trials: int = 3,
        clock: Callable[[], float] = time.perf_counter,
    ):
        """clock: what the updates are timed with (tests give a fake one)."""
        self.candidates = [threads, 1] if adapt and threads > 1 else [threads]
        self.threads = threads
        self.every = every
        self.trials = trials
        self.calls = 0
        self.switches = 0
        self.clock = clock
        self._times: dict[int, list[float]] = {}
        torch.set_num_threads(threads)

    @property
    def probe_calls(self) -> int:
        return len(self.candidates) * (self.trials + 1) if len(self.candidates) > 1 else 0

    @contextmanager
    def timed(self) -> Iterator[None]:
        phase = self.calls % self.every
        probing = phase < self.probe_calls
        n = self.candidates[phase // (self.trials + 1)] if probing else self.threads
        if torch.get_num_threads() != n:
            torch.set_num_threads(n)
        start = self.clock()
        yield
        elapsed = self.clock() - start
        self.calls += 1
        if not probing:
            return
        if phase % (self.trials + 1):  # the first update at each candidate warms it up
            self._times.setdefault(n, []).append(elapsed)
        if phase == self.probe_calls - 1:
            median = {c: statistics.median(v) for c, v in self._times.items()}
            fewer = self.candidates[-1]
            # one thread must win clearly: alone it is 1.4-1.6x slower, and noise alone made it
            # win a tenth of the probes without this margin
            best = (
                fewer if median[fewer] < MARGIN * median[self.candidates[0]] else self.candidates[0]
            )
            self.switches += best != self.threads
            self.threads = best
            self._times = {}
            torch.set_num_threads(best)
