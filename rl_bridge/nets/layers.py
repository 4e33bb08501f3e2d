"""Building blocks: attention with reusable keys/values, feed-forward, time embedding, FiLM.

Shapes:
    B: batch, L: query tokens, M: key tokens (scene rows), d: d_model, H: heads, dh = d / H.
    kv: a pair (keys, values), each (B, H, M, dh); mask: (B, M) bool, True where a token exists;
    bias: (B, 1, 1, M) additive attention bias, 0 where a token exists and -inf where it does not.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

KeysValues = tuple[Tensor, Tensor]
Modulation = tuple[Tensor, Tensor]  # FiLM's (1 + scale, shift)


def attention_bias(mask: Tensor, dtype: torch.dtype) -> Tensor:
    """mask (B, M) bool -> bias (B, 1, 1, M): computed once per scene, added at every attention."""
    bias = torch.zeros(mask.shape, dtype=dtype, device=mask.device)
    return bias.masked_fill(~mask, float("-inf"))[:, None, None, :]


class Attention(nn.Module):
    """Multi-head attention whose key/value projection is a separate call.

    The denoiser attends to the same scene at every one of the 20 steps, so the planner
    projects the scene once (`keys_values`) and reuses it (`attend`).
    """

    def __init__(self, d_model: int, heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.heads = heads
        self.dropout = dropout
        self.scale = (d_model // heads) ** -0.5  # a float: a trace would record size ops
        self.q = nn.Linear(d_model, d_model)
        self.kv = nn.Linear(d_model, 2 * d_model)
        self.out = nn.Linear(d_model, d_model)

    def keys_values(self, context: Tensor) -> KeysValues:
        """context (B, M, d) -> (keys, values), each (B, H, M, dh)."""
        k, v = self.kv(context).unflatten(-1, (2, self.heads, -1)).permute(2, 0, 3, 1, 4)
        return k, v

    def attend(self, x: Tensor, kv: KeysValues, bias: Tensor | None = None) -> Tensor:
        """Queries from x (B, L, d) over kv; bias (B, 1, 1, M) hides absent tokens. -> (B, L, d).

        Written out rather than F.scaled_dot_product_attention: at these sizes (M = 11) the
        fused CPU kernels and even Tensor.softmax cost several times a plain exp-normalise.
        """
        k, v = kv
        q = self.q(x).unflatten(-1, (self.heads, -1)).transpose(1, 2)
        scores = q @ k.transpose(-1, -2) * self.scale
        if bias is not None:
            scores = scores + bias
        weights = (scores - scores.amax(-1, keepdim=True)).exp()
        weights = weights / weights.sum(-1, keepdim=True)
        if self.training and self.dropout > 0:
            weights = F.dropout(weights, self.dropout)
        return self.out((weights @ v).transpose(1, 2).flatten(-2))

    def forward(self, x: Tensor, context: Tensor, bias: Tensor | None = None) -> Tensor:
        return self.attend(x, self.keys_values(context), bias)


def feed_forward(d_model: int, ratio: int, dropout: float) -> nn.Sequential:
    """Position-wise MLP d -> ratio d -> d."""
    return nn.Sequential(
        nn.Linear(d_model, ratio * d_model),
        nn.SiLU(),
        nn.Dropout(dropout) if dropout > 0 else nn.Identity(),
        nn.Linear(ratio * d_model, d_model),
    )


class TimeEmbedding(nn.Module):
    """Diffusion time t in [0, T] -> (B, d): sinusoids over log-spaced frequencies, then an MLP."""

    def __init__(self, n_features: int, d_model: int, max_period: float = 1000.0) -> None:
        super().__init__()
        half = n_features // 2
        freqs = torch.exp(torch.linspace(0.0, math.log(max_period), half))
        self.register_buffer("freqs", freqs, persistent=False)
        self.mlp = nn.Sequential(
            nn.Linear(n_features, d_model), nn.SiLU(), nn.Linear(d_model, d_model)
        )

    def forward(self, t: Tensor) -> Tensor:
        """t (B,) -> (B, d)."""
        angles = t.to(self.freqs.dtype).unsqueeze(-1) * self.freqs
        return self.mlp(torch.cat([angles.sin(), angles.cos()], dim=-1))


class FiLM(nn.Module):
    """Feature-wise modulation h (1 + scale) + shift by a conditioning vector (the time).

    The modulation is its own call: it depends on the time only, so a chain computes it for
    all its steps at once (``Denoiser.modulations``)."""

    def __init__(self, d_cond: int, d_model: int) -> None:
        super().__init__()
        self.proj = nn.Linear(d_cond, 2 * d_model)

    def modulation(self, cond: Tensor) -> Modulation:
        """cond (B, d_cond) -> (1 + scale, shift), each (B, 1, d)."""
        scale, shift = self.proj(cond).unsqueeze(1).chunk(2, dim=-1)
        return 1.0 + scale, shift

    def forward(self, h: Tensor, modulation: Modulation) -> Tensor:
        """h (B, L, d), modulation (``modulation``) -> (B, L, d)."""
        gain, shift = modulation
        return h * gain + shift
