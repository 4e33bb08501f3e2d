"""The policies PPO fine-tunes, one module each behind ``Policy`` (rl_bridge/policies/base.py),
looked up by name: the fine-tuning config's ``policy`` and the name every fine-tuning checkpoint
records (``extra["policy"]``; a pretraining checkpoint, or one written before the name was
recorded, holds the bridge). A new policy is one module and one line in ``POLICIES``.
"""

from __future__ import annotations

from pathlib import Path

from torch import nn

from rl_bridge.checkpoint import Checkpoint, load_checkpoint
from rl_bridge.errors import CheckpointError, ConfigError
from rl_bridge.policies.base import Init, KitSettings, Policy, PolicyKit
from rl_bridge.policies.bridge import BridgePolicy
from rl_bridge.policies.gaussian import GaussianBaseline

POLICIES: dict[str, Policy] = {p.name: p for p in (BridgePolicy(), GaussianBaseline())}

__all__ = ["POLICIES", "Init", "KitSettings", "Policy", "PolicyKit", "actor_from_checkpoint"]


def actor_from_checkpoint(ckpt: Checkpoint, path: Path | str) -> nn.Module:
    """The actor a pretraining or fine-tuning checkpoint holds; it plans with
    ``act(obs, stochastic)``."""
    if ckpt.kind not in ("pretrain", "finetune"):
        raise CheckpointError(f"checkpoint {path} is of kind '{ckpt.kind}', not a planner")
    name = ckpt.extra.get("policy", "bridge") if ckpt.kind == "finetune" else "bridge"
    if name not in POLICIES:
        raise CheckpointError(
            f"checkpoint {path} holds policy {name!r}; known: {', '.join(POLICIES)}"
        )
    try:
        return POLICIES[name].load(ckpt, path)
    except RuntimeError as exc:  # a state that does not fit its config
        reason = str(exc).splitlines()[0]
        raise CheckpointError(f"checkpoint {path} does not match its config: {reason}") from None
    except (KeyError, ConfigError) as exc:
        raise CheckpointError(f"checkpoint {path} lacks or mangles its config: {exc}") from None


def load_actor(path: str | Path) -> nn.Module:
    return actor_from_checkpoint(load_checkpoint(path), path)
