"""Optimisation helpers shared by the pretraining and fine-tuning loops."""

from __future__ import annotations

import math
import random
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import torch

from rl_bridge.errors import ConfigError, UserError


def seed_everything(seed: int) -> None:
    """The one seeding function: torch, numpy's global generator and `random`."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


class NonFiniteLossError(UserError):
    """Too many consecutive non-finite updates: the run stops, its last good checkpoint kept."""


class NonFiniteGuard:
    """Skips an update whose loss or gradient is NaN/inf; stops the run after `patience` in a row.

    Returns True from `step` when the optimiser should step; counts the skips so the loops can log
    them (``train/skipped_updates``).
    """

    def __init__(self, patience: int, checkpoint: Path | None = None) -> None:
        """checkpoint: the run's last checkpoint, named in the message that stops the run."""
        self.patience = patience
        self.checkpoint = checkpoint
        self.in_a_row = 0
        self.skipped = 0

    def check(
        self, loss: torch.Tensor, params: Iterable[torch.nn.Parameter], max_norm: float
    ) -> bool:
        """Clip to `max_norm`; False, with a warning, if the loss or gradients are not finite."""
        return self.check_groups(loss, [params], max_norm)

    def check_groups(
        self,
        loss: torch.Tensor,
        groups: Sequence[Iterable[torch.nn.Parameter]],
        max_norm: float,
    ) -> bool:
        """`check` with each group (one network) clipped to `max_norm` on its own, so one
        network's large gradient does not shrink another's; `last_grad_norms` holds each norm."""
        norms = []
        for params in groups:
            params = [p for p in params if p.grad is not None]
            norm = torch.nn.utils.clip_grad_norm_(params, max_norm) if params else torch.zeros(())
            norms.append(float(norm))
        self.last_grad_norms = norms
        self.last_grad_norm = math.sqrt(sum(n * n for n in norms))
        if torch.isfinite(loss) and math.isfinite(self.last_grad_norm):
            self.in_a_row = 0
            return True
        self.in_a_row += 1
        self.skipped += 1
        warnings.warn(
            f"non-finite loss ({float(loss.detach()):.3g}) or gradient norm "
            f"({self.last_grad_norm:.3g}): update skipped ({self.in_a_row} in a row)",
            RuntimeWarning,
            stacklevel=2,
        )
        if self.in_a_row >= self.patience:
            if self.checkpoint is None:
                kept = "the last good checkpoint is kept"
            elif self.checkpoint.exists():
                kept = f"the last good checkpoint is {self.checkpoint}"
            else:
                kept = "no checkpoint was written yet"
            raise NonFiniteLossError(
                f"{self.in_a_row} non-finite updates in a row; stopping ({kept}). "
                "Lower the learning rate or check the data."
            )
        return False


def resolve_device(name: str, key: str) -> torch.device:
    """``cpu``, ``cuda`` or ``auto`` (cuda when torch sees a GPU) as a torch device; asking for
    cuda where there is none is a ConfigError on ``key``, not a crash at the first tensor."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            f"config key '{key}': cuda was asked for but torch sees no GPU "
            f"(torch {torch.__version__}); use cpu or auto"
        )
    return torch.device(name)
