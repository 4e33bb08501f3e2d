"""Anchor classifier h_phi(z, anchors) and critic V(z), both reading the encoded scene.

Shapes:
    B: batch, K: anchors (60), D: plan dim (21), N: scene rows, d: d_model.
    anchors: (K, D) normalised; logits: (B, K); values: (B,).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from rl_bridge.nets.config import NetConfig
from rl_bridge.nets.encoder import Scene
from rl_bridge.nets.layers import Attention, feed_forward
from rl_bridge.trajectory import PLAN_DIM


class _QueryBlock(nn.Module):
    """Queries cross-attend to the scene, then a feed-forward; pre-norm residual."""

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.norm_cross = nn.LayerNorm(cfg.d_model)
        self.cross_attn = Attention(cfg.d_model, cfg.heads, cfg.dropout)
        self.norm_ff = nn.LayerNorm(cfg.d_model)
        self.ff = feed_forward(cfg.d_model, cfg.mlp_ratio, cfg.dropout)

    def forward(self, h: Tensor, scene: Scene) -> Tensor:
        h = h + self.cross_attn(self.norm_cross(h), scene.tokens, scene.bias)
        return h + self.ff(self.norm_ff(h))


class AnchorClassifier(nn.Module):
    """Scores every anchor for a scene: each anchor is a query over the scene tokens (paper 3.4).

    Anchors are an input, not a parameter, so the same weights serve any anchor set of size K.
    """

    def __init__(self, cfg: NetConfig, plan_dim: int = PLAN_DIM) -> None:
        super().__init__()
        d = cfg.d_model
        self.embed = nn.Sequential(nn.Linear(plan_dim, d), nn.SiLU(), nn.Linear(d, d))
        self.blocks = nn.ModuleList(_QueryBlock(cfg) for _ in range(cfg.classifier_layers))
        self.norm = nn.LayerNorm(d)
        self.score = nn.Linear(d, 1)

    def forward(self, scene: Scene, anchors: Tensor) -> Tensor:
        """scene of B, anchors (K, D) -> logits (B, K)."""
        # (1, K, d): the queries are the same for every scene, so the first block projects them
        # once and broadcasts over the batch at its first residual sum.
        h = self.embed(anchors).unsqueeze(0)
        for block in self.blocks:
            h = block(h, scene)
        return self.score(self.norm(h)).squeeze(-1)


def pooled_scene(scene: Scene) -> Tensor:
    """(B, 2 d): the ego token beside the mean of the present vehicles' tokens."""
    others = scene.mask[:, 1:].unsqueeze(-1).to(scene.tokens.dtype)
    pooled = (scene.tokens[:, 1:] * others).sum(1) / others.sum(1).clamp_min(1.0)
    return torch.cat([scene.tokens[:, 0], pooled], dim=-1)


class Critic(nn.Module):
    """State value V(z) from the ego token and the mean of the present vehicles' tokens."""

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(2 * cfg.d_model, cfg.critic_hidden),
            nn.Tanh(),
            nn.Linear(cfg.critic_hidden, cfg.critic_hidden),
            nn.Tanh(),
            nn.Linear(cfg.critic_hidden, 1),
        )

    def forward(self, scene: Scene) -> Tensor:
        """scene of B -> values (B,)."""
        return self.mlp(pooled_scene(scene)).squeeze(-1)
