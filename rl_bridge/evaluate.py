"""Running a checkpoint's planner in the envs' evaluation, and what can be asked of its anchors.

Checkpoints load through rl_bridge.policies (each policy loads its own; ``load_actor`` is
re-exported here for the evaluation's callers). Evaluation runs the actor deterministically
(classifier argmax, eta = 0; the Gaussian's median plan), so `scripts/evaluate.py --checkpoint`
evaluates exactly the weights and procedure that training evaluated.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from rl_bridge.errors import ConfigError
from rl_bridge.policies import load_actor


def describe_anchors(actor: torch.nn.Module, path: str | Path) -> str:
    """The anchors of a checkpoint's planner as driven (raw geometric plans): how many, the
    range of their target speeds, and each one's speed and lateral offset at 50 m."""
    planner = actor.anchor_planner
    if planner is None:
        raise ConfigError(f"--anchors: checkpoint {path} plans without anchors")
    with torch.no_grad():
        plans = planner.to_plan(planner.anchors)
    speeds, lateral = plans[:, -1], plans[:, -2]
    order = speeds.argsort()
    lines = [
        f"{len(plans)} anchors of {path}: target speed {float(speeds.min()):.1f} .. "
        f"{float(speeds.max()):.1f} m/s (median {float(speeds.median()):.1f})",
        "| anchor | target speed [m/s] | lateral offset at 50 m [m] |",
        "|---|---|---|",
        *(f"| {int(i)} | {float(speeds[i]):.1f} | {float(lateral[i]):+.1f} |" for i in order),
    ]
    return "\n".join(lines)


def check_anchor_rank(actor: torch.nn.Module, rank: int, path: str | Path) -> None:
    """Refuse an anchor rank the checkpoint's planner cannot plan with, naming both."""
    if rank == 1:
        return
    planner = actor.anchor_planner
    if planner is None:
        raise ConfigError(f"anchor rank {rank}: checkpoint {path} plans without anchors")
    if not 1 <= rank <= planner.cfg.n_anchors:
        raise ConfigError(
            f"anchor rank {rank}: must be in 1..{planner.cfg.n_anchors}, the anchors of {path}"
        )


# Rows per planner call in evaluation: the pool of envs/rollout.py (64) plans in one call, at
# about 0.9 ms a plan on one thread (more rows are no cheaper; 16 rows: 1.1 ms, 4 rows: 2.5 ms).
PLAN_CHUNK = 64
# A CPU matmul rounds a row alike in every call of at least 4 rows, but calls of 1-3 rows take
# other kernels (1e-7 apart): smaller calls are padded to this.
MIN_ROWS = 4


class CheckpointPlanner:
    """The envs' planner protocol, ``planner(obs, env) -> plan``, for a checkpoint's actor.

    Module-level and built from a path, so ``functools.partial(CheckpointPlanner, path)`` is the
    picklable factory that each evaluation worker calls once. ``anchor_rank`` > 1 plans with the
    classifier's rank-th most likely anchor instead of its argmax (the paper's sub-optimal-anchor
    study); a planner without anchors refuses it.
    """

    def __init__(self, path: str | Path, anchor_rank: int = 1) -> None:
        self.actor = load_actor(path).eval()
        self.anchor_rank = anchor_rank
        check_anchor_rank(self.actor, anchor_rank, path)

    def __call__(self, obs: np.ndarray, env: object = None) -> np.ndarray:
        return self.plan_batch(obs[None])[0]

    @torch.no_grad()
    def plan_batch(self, obs: np.ndarray) -> np.ndarray:
        """obs (n, 11, 9) -> plans (n, 21), in chunks of at most PLAN_CHUNK rows, a chunk of
        fewer than MIN_ROWS padded.

        A CPU matmul rounds a row differently in a call of 1-3 rows than in a larger one, so
        unpadded, a plan would depend on how many episodes happen to run with it; with at
        least MIN_ROWS it does not (tests/test_env_rollout.py checks every call size up to a
        chunk and more), and an evaluation's results do not depend on its workers, its pool or
        the order in which episodes end. Until 2026-12-22 every call was padded to 64 rows,
        which a pool's last plans paid as a full call each: the same plans, bit for bit.
        """
        chunks = torch.as_tensor(np.ascontiguousarray(obs)).float().split(PLAN_CHUNK)
        return torch.cat([self._plan_padded(chunk) for chunk in chunks]).numpy()

    def _plan_padded(self, obs: torch.Tensor) -> torch.Tensor:
        n = len(obs)
        if n >= MIN_ROWS:
            return self._plan(obs)
        return self._plan(torch.cat([obs, obs[-1:].expand(MIN_ROWS - n, *obs.shape[1:])]))[:n]

    def _plan(self, obs: torch.Tensor) -> torch.Tensor:
        if self.anchor_rank == 1:
            return self.actor.plan(obs)
        return self.actor.act(obs, stochastic=False, anchor_rank=self.anchor_rank)["action"]
