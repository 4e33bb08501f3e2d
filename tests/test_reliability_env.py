"""PlanEnv under abuse (issue 8): random and extreme plans for many steps never raise, the
observations stay finite, and every sanitised plan is counted in info."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from envs.plan import N_PATH_POINTS, PATH_ARC, PLAN_DIM, join_plan
from envs.scenario import FAMILIES
from envs.wrappers import PLAN_HIGH, PLAN_LOW, PlanEnv, make_plan_env

# the module-scoped fixtures are built once per process: its tests share one xdist worker
pytestmark = pytest.mark.xdist_group("reliability-env")

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)  # NaN, +-inf, +-1e308, subnormals
FINITE = st.floats(-1e6, 1e6)
SPEED = st.sampled_from([0.0, -0.1, -30.0, -1e9, 1e9, 1e300])  # zero, negative, absurd [m/s]


def _straight(sign: float, speed: float) -> np.ndarray:
    """Straight ahead (sign 1) or straight back (sign -1) at `speed`."""
    path = np.stack([sign * PATH_ARC, np.zeros(N_PATH_POINTS)], axis=-1)
    return join_plan(path, 0.0).astype(np.float64) + np.eye(PLAN_DIM)[-1] * speed


PLANS = st.one_of(
    hnp.arrays(np.float64, PLAN_DIM, elements=ANY_FLOAT),
    hnp.arrays(np.float64, PLAN_DIM, elements=FINITE),
    st.builds(_straight, st.just(-1.0), st.floats(-50.0, 50.0)),  # a reversed path
    st.builds(_straight, st.just(1.0), SPEED),
    st.builds(np.full, st.just(PLAN_DIM), st.sampled_from([np.nan, np.inf, -np.inf, 1e30])),
    hnp.arrays(np.float64, st.integers(0, 2 * PLAN_DIM), elements=FINITE),  # wrong size
)


def _expected(plan: np.ndarray) -> tuple[bool, bool]:
    """(non-finite, clipped) as PlanEnv must count it; a wrong size counts as non-finite."""
    if plan.shape != (PLAN_DIM,) or not np.isfinite(plan).all():
        return True, False
    return False, bool(((plan < PLAN_LOW) | (plan > PLAN_HIGH)).any())


@pytest.fixture(scope="module")
def plan_envs() -> Iterator[dict[str, PlanEnv]]:
    envs = {family: make_plan_env(family) for family in FAMILIES}
    yield envs
    for env in envs.values():
        env.close()


@settings(deadline=None, max_examples=40)  # ~1 ms a plan step: ~2,000 steps in ~3 s
@given(
    family=st.sampled_from(FAMILIES),
    seed=st.integers(0, 2**31 - 1),
    plans=st.lists(PLANS, min_size=20, max_size=80),
)
def test_plan_env_survives_any_plan(plan_envs, family, seed, plans):
    env = plan_envs[family]
    obs, info = env.reset(seed=seed)
    counts = np.zeros(2, dtype=int)  # non-finite, clipped plans since the last reset
    for plan in plans:
        obs, reward, terminated, truncated, info = env.step(plan)
        flags = _expected(plan)
        counts += flags
        assert obs.shape == (11, 9) and obs.dtype == np.float32
        assert np.isfinite(obs).all() and np.isfinite(reward)
        assert info["plan_sanitized"] == any(flags)
        assert (info["plans_nonfinite"], info["plans_clipped"]) == tuple(counts)
        if terminated or truncated:
            obs, info = env.reset()
            counts[:] = 0
            assert np.isfinite(obs).all() and info["plans_nonfinite"] == info["plans_clipped"] == 0
