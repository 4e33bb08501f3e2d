"""Scene encoder: a small transformer over the observation's vehicle tokens (paper: perception).

Shapes:
    B: batch, N: observation rows (n_tokens, 11: the ego then the nearest vehicles),
    F: features per row (n_features, 9; feature 0 is presence), d: d_model.
    obs: (B, N, F) float32; Scene.tokens: (B, N, d); Scene.mask: (B, N) bool, True where present;
    Scene.bias: (B, 1, 1, N), the mask as an additive attention bias (0 or -inf).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

from rl_bridge.nets.config import NetConfig
from rl_bridge.nets.layers import Attention, attention_bias, feed_forward


class Scene(NamedTuple):
    """Encoded observation: one token per row, and which rows hold a vehicle."""

    tokens: Tensor  # (B, N, d)
    mask: Tensor  # (B, N) bool
    bias: Tensor  # (B, 1, 1, N)

    def repeat_interleave(self, k: int) -> Scene:
        """Each scene k times in a row, (B, ...) -> (B k, ...): one copy per candidate anchor."""
        return Scene(*(v.repeat_interleave(k, 0) for v in self))


class _EncoderBlock(nn.Module):
    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.norm_attn = nn.LayerNorm(cfg.d_model)
        self.attn = Attention(cfg.d_model, cfg.heads, cfg.dropout)
        self.norm_ff = nn.LayerNorm(cfg.d_model)
        self.ff = feed_forward(cfg.d_model, cfg.mlp_ratio, cfg.dropout)

    def forward(self, h: Tensor, bias: Tensor) -> Tensor:
        x = self.norm_attn(h)
        h = h + self.attn(x, x, bias)
        return h + self.ff(self.norm_ff(h))


class SceneEncoder(nn.Module):
    """Pre-norm transformer over vehicle tokens; absent vehicles are masked out of attention.

    Row 0 (the ego) gets its own learned type embedding: the ego row is the query that the
    critic reads and the reference frame of all other rows.
    """

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.n_tokens, self.n_features = cfg.n_tokens, cfg.n_features
        self.embed = nn.Linear(cfg.n_features, cfg.d_model)
        self.type_embed = nn.Parameter(torch.zeros(2, cfg.d_model).normal_(std=0.02))
        token_type = torch.ones(cfg.n_tokens, dtype=torch.long)
        token_type[0] = 0
        self.register_buffer("token_type", token_type, persistent=False)
        self.blocks = nn.ModuleList(_EncoderBlock(cfg) for _ in range(cfg.encoder_layers))
        self.norm = nn.LayerNorm(cfg.d_model)

    def forward(self, obs: Tensor) -> Scene:
        """obs (B, N, F) -> Scene(tokens (B, N, d), mask (B, N), bias (B, 1, 1, N))."""
        if obs.ndim != 3 or obs.shape[1:] != (self.n_tokens, self.n_features):
            expected = (self.n_tokens, self.n_features)
            raise ValueError(f"observation must be (B, *{expected}), got {tuple(obs.shape)}")
        mask = obs[..., 0] > 0.5
        mask[:, 0] = True  # the ego is always present
        bias = attention_bias(mask, obs.dtype)
        h = self.embed(obs) + self.type_embed[self.token_type]
        for block in self.blocks:
            h = block(h, bias)
        return Scene(self.norm(h), mask, bias)
