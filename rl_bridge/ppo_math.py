"""PPO maths on plain tensors: the clipped objective over a chain of decisions, KL and diagnostics.

One planning step is a chain of J decisions (the anchor choice and the fine-tuned denoising
transitions). Each decision gets its own ratio and its own clip range; all share the planning
step's advantage (DPPO's per-transition objective).

Shapes:
    B: planning steps in a minibatch, J: decisions per planning step (1 anchor + K_ft transitions).
    log_prob, old_log_prob: (B, J)   advantage: (B,)   clip: (J,)
"""

from __future__ import annotations

import torch
from torch import Tensor


def clipped_objective(
    log_prob: Tensor, old_log_prob: Tensor, advantage: Tensor, clip: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """Clipped surrogate loss (scalar, to minimise), clip fraction (J,) and approx KL (J,).

    The loss averages the J decisions, so the anchor and every transition weigh the same; no
    decisions (J = 0) cost 0. The KL estimate is E[(r - 1) - log r] (Schulman's k3: non-negative,
    unbiased).
    """
    log_ratio = log_prob - old_log_prob
    ratio = log_ratio.exp()
    adv = advantage.unsqueeze(-1)
    unclipped = ratio * adv
    clipped = ratio.clamp(1.0 - clip, 1.0 + clip) * adv
    surrogate = torch.minimum(unclipped, clipped)
    loss = -surrogate.sum() / max(surrogate.numel(), 1)
    with torch.no_grad():
        clip_fraction = ((ratio - 1.0).abs() > clip).float().mean(0)
        approx_kl = ((ratio - 1.0) - log_ratio).mean(0)
    return loss, clip_fraction, approx_kl


def clip_schedule(n_transitions: int, first: float, last: float) -> Tensor:
    """Clip ranges (n_transitions,) growing geometrically from the noisiest step to the last one."""
    if n_transitions == 1:
        return torch.tensor([last])
    return torch.logspace(
        torch.log10(torch.tensor(first)), torch.log10(torch.tensor(last)), n_transitions
    )


def explained_variance(prediction: Tensor, target: Tensor) -> float:
    """1 - Var[target - prediction] / Var[target]; nan when the target has no variance."""
    var = target.var()
    if var == 0:
        return float("nan")
    return float(1.0 - (target - prediction).var() / var)
