"""The thread tuner keeps the faster thread count, timed on the loop's own updates."""

import pytest
import torch

from rl_bridge.train.threads import ThreadTuner


@pytest.fixture(autouse=True)
def _restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


class FakeClock:
    """Time that moves only when an update says what it cost."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _tuner(**kwargs) -> ThreadTuner:
    return ThreadTuner(2, clock=FakeClock(), **kwargs)


def _run(tuner: ThreadTuner, calls: int, cost: dict[int, float]) -> list[int]:
    used = []
    for _ in range(calls):
        with tuner.timed():
            used.append(torch.get_num_threads())
            tuner.clock.now += cost[torch.get_num_threads()]
    return used


def test_keeps_the_configured_threads_while_they_are_faster():
    tuner = _tuner(every=10, trials=2)
    used = _run(tuner, 20, {2: 0.001, 1: 0.004})
    assert used[:6] == [2, 2, 2, 1, 1, 1]  # a warm-up and two timed updates at each
    assert set(used[6:10]) == {2} and tuner.threads == 2 and tuner.switches == 0


def test_drops_to_one_thread_while_that_is_faster_and_re_times_later():
    tuner = _tuner(every=10, trials=2)
    used = _run(tuner, 10, {2: 0.004, 1: 0.001})
    assert set(used[6:10]) == {1} and tuner.threads == 1 and tuner.switches == 1
    used = _run(tuner, 10, {2: 0.001, 1: 0.004})  # the load went away
    assert used[:6] == [2, 2, 2, 1, 1, 1] and set(used[6:]) == {2} and tuner.threads == 2


def test_without_adapting_it_never_changes_the_threads():
    tuner = _tuner(adapt=False, every=4, trials=1)
    assert set(_run(tuner, 8, {2: 0.002, 1: 0.0})) == {2} and tuner.probe_calls == 0


def test_one_thread_must_win_clearly_to_be_kept():
    tuner = _tuner(every=10, trials=2)
    used = _run(tuner, 10, {2: 0.010, 1: 0.0095})  # 5 % faster: noise, not load
    assert set(used[6:]) == {2} and tuner.threads == 2
