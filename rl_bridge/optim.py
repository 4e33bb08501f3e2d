"""The optimiser of every training loop: AdamW on its multi-tensor (``foreach``) step.

On the CPU the multi-tensor step runs the same kernels tensor by tensor, so the same numbers
(tests/test_train_common.py), without the single-tensor loop's Python per tensor: half the
optimiser's time at these sizes (docs/speed.md). One helper, so no loop forgets it.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch


def adamw(
    params: Iterable[torch.Tensor] | Iterable[dict[str, Any]], lr: float, weight_decay: float
) -> torch.optim.AdamW:
    """AdamW over ``params`` (tensors, or parameter groups whose own ``lr`` overrides ``lr``)."""
    return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay, foreach=True)
