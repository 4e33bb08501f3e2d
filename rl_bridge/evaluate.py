"""Loading a planner from any rl-bridge checkpoint, and running it in the envs' evaluation.

Pretraining and fine-tuning checkpoints load into the same `BridgeActor` (the Gaussian
baseline's into its `GaussianPolicy`); evaluation runs it deterministically (classifier argmax,
eta = 0; the Gaussian's median plan), so `scripts/evaluate.py --checkpoint` evaluates
exactly the weights and procedure that training evaluated.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from envs.observation import N_FEATURES, N_TOKENS
from rl_bridge.actor import ActorConfig, BridgeActor
from rl_bridge.checkpoint import Checkpoint, load_checkpoint
from rl_bridge.config import from_dict
from rl_bridge.errors import CheckpointError, ConfigError
from rl_bridge.gaussian import GaussianConfig, GaussianPolicy
from rl_bridge.nets import NetConfig
from rl_bridge.policy import BridgePlanner, PlannerConfig


def check_observation_layout(net: NetConfig, path: Path | str) -> None:
    """A checkpoint's network reads the observation these envs give (an older one may not)."""
    reads, given = (net.n_tokens, net.n_features), (N_TOKENS, N_FEATURES)
    if reads != given:
        raise CheckpointError(
            f"checkpoint {path} reads observations of shape {reads}, these envs give {given} "
            "(each vehicle's acceleration joined them, docs/scenarios.md); train it again"
        )


def planner_from_state(cfg: PlannerConfig, state: dict, path: Path | str) -> BridgePlanner:
    """Strict rebuild; a layout that does not match the config names the checkpoint."""
    check_observation_layout(cfg.net, path)
    try:
        return BridgePlanner.from_state_dict(cfg, state)
    except (RuntimeError, ValueError, KeyError) as exc:
        reason = str(exc).splitlines()[0]
        raise CheckpointError(
            f"checkpoint {path} does not match its planner config (anchors, plan layout or "
            f"network sizes): {reason}"
        ) from None


def actor_from_checkpoint(ckpt: Checkpoint, path: Path | str) -> BridgeActor | GaussianPolicy:
    """The actor a checkpoint describes: a pretrained planner, a fine-tuned one, or a fine-tuned
    Gaussian baseline; each plans with ``act(obs, stochastic)``."""
    try:
        if ckpt.kind == "pretrain":
            planner_cfg = from_dict(PlannerConfig, ckpt.config["planner"])
            planner = planner_from_state(planner_cfg, ckpt.model, path)
            return BridgeActor(planner, ActorConfig(finetune_steps=None))
        if ckpt.kind == "finetune" and ckpt.extra.get("policy") == "gaussian":
            net = from_dict(NetConfig, ckpt.extra["net_config"])
            check_observation_layout(net, path)
            policy = GaussianPolicy(
                net,
                from_dict(GaussianConfig, ckpt.extra["gaussian_config"]),
            )
            policy.load_state_dict(ckpt.model["gaussian"])
            return policy
        if ckpt.kind == "finetune":
            planner_cfg = from_dict(PlannerConfig, ckpt.extra["planner_config"])
            actor_cfg = from_dict(ActorConfig, ckpt.config["actor"])
            planner = planner_from_state(planner_cfg, ckpt.model["planner"], path)
            reference = None
            if "reference" in ckpt.model:
                reference = planner_from_state(planner_cfg, ckpt.model["reference"], path)
            return BridgeActor(planner, actor_cfg, reference)
    except RuntimeError as exc:  # a Gaussian state that does not fit its config
        reason = str(exc).splitlines()[0]
        raise CheckpointError(f"checkpoint {path} does not match its config: {reason}") from None
    except (KeyError, ConfigError) as exc:
        raise CheckpointError(f"checkpoint {path} lacks or mangles its config: {exc}") from None
    raise CheckpointError(f"checkpoint {path} is of kind '{ckpt.kind}', not a planner")


def load_actor(path: str | Path) -> BridgeActor | GaussianPolicy:
    return actor_from_checkpoint(load_checkpoint(path), path)


def describe_anchors(actor: BridgeActor | GaussianPolicy, path: str | Path) -> str:
    """The anchors of a checkpoint's planner as driven (raw geometric plans): how many, the
    range of their target speeds, and each one's speed and lateral offset at 50 m."""
    planner = getattr(actor, "planner", None)
    if planner is None or not planner.uses_anchors:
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


def check_anchor_rank(actor: BridgeActor | GaussianPolicy, rank: int, path: str | Path) -> None:
    """Refuse an anchor rank the checkpoint's planner cannot plan with, naming both."""
    if rank == 1:
        return
    planner = getattr(actor, "planner", None)
    if planner is None or not planner.uses_anchors:
        raise ConfigError(f"anchor rank {rank}: checkpoint {path} plans without anchors")
    if not 1 <= rank <= planner.cfg.n_anchors:
        raise ConfigError(
            f"anchor rank {rank}: must be in 1..{planner.cfg.n_anchors}, the anchors of {path}"
        )


# Rows per planner call in evaluation: the pool of envs/rollout.py (64) plans in one call, at
# about 1.1 ms a plan on one thread (16 rows: 2.0 ms, 1 row: 15 ms).
PLAN_CHUNK = 64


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
        """obs (n, 11, 9) -> plans (n, 21), in chunks of PLAN_CHUNK rows, the last one padded.

        A CPU matmul rounds a row differently with the number of rows beside it, so a plan
        would depend on which episodes happen to run with it; at a fixed chunk size it does
        not (tests/test_rollout.py), and an evaluation's results do not depend on its workers,
        its pool or the order in which episodes end.
        """
        n = len(obs)
        rows = -(-n // PLAN_CHUNK) * PLAN_CHUNK
        padded = torch.as_tensor(np.concatenate([obs, np.repeat(obs[-1:], rows - n, 0)]))
        plans = [self._plan(chunk) for chunk in padded.float().split(PLAN_CHUNK)]
        return torch.cat(plans)[:n].numpy()

    def _plan(self, obs: torch.Tensor) -> torch.Tensor:
        if self.anchor_rank == 1:
            return self.actor.act(obs, stochastic=False)["action"]
        return self.actor.act(obs, stochastic=False, anchor_rank=self.anchor_rank)["action"]
