"""Denoiser x_theta(x_t, t, x_T, z): predicts the clean plan x_0 from a noisy plan on the bridge.

Shapes:
    B: batch, D: plan dim (21 geometric, 20 temporal), P: plan tokens, ceil(D / 2) (geometric:
    ten path points and the speed; temporal: ten waypoints),
    N: scene rows, d: d_model, H: heads, dh = d / H.
    x_t, x_T, output x0_hat: (B, D), normalised; t: float, or (B,) or (B, 1) tensor in [0, T].
    SceneCache.kv: per block a pair (B, H, N, dh); SceneCache.bias: (B, 1, 1, N), 0 or -inf.
    modulation: per block a pair (B, 1, d), the FiLM gain 1 + scale and shift of the time.

Token i < 10 carries point i of x_t and of the anchor x_T, token 10 (geometric) their speeds; the
tokens attend to each other, cross-attend to the scene and are FiLM-modulated by the time.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from rl_bridge.nets.config import NetConfig
from rl_bridge.nets.encoder import Scene
from rl_bridge.nets.layers import (
    Attention,
    FiLM,
    KeysValues,
    Modulation,
    TimeEmbedding,
    feed_forward,
)
from rl_bridge.nets.tracing import Traced, traced_call
from rl_bridge.trajectory import PLAN_DIM


class SceneCache(NamedTuple):
    """The scene projected into every cross-attention block: computed once per plan."""

    kv: tuple[KeysValues, ...]  # one (keys, values) per block, each (B, H, N, dh)
    bias: Tensor  # (B, 1, 1, N): absent vehicles masked out

    def repeat_interleave(self, k: int) -> SceneCache:
        """Each scene k times in a row, (B, ...) -> (B k, ...)."""
        kv = tuple(
            (key.repeat_interleave(k, 0), val.repeat_interleave(k, 0)) for key, val in self.kv
        )
        return SceneCache(kv, self.bias.repeat_interleave(k, 0))


def plan_tokens(x: Tensor, dim: int) -> Tensor:
    """(B, D) -> (B, ceil(D / 2), 2): the (x, y) points, then (v, 0) when D is odd (geometric).
    D is given, not read from x, so a trace records no size ops."""
    return F.pad(x, (0, dim % 2)).unflatten(-1, (-1, 2))


class _DenoiserBlock(nn.Module):
    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.norm_self = nn.LayerNorm(d)
        self.self_attn = Attention(d, cfg.heads, cfg.dropout)
        self.norm_cross = nn.LayerNorm(d)
        self.cross_attn = Attention(d, cfg.heads, cfg.dropout)
        self.norm_ff = nn.LayerNorm(d, elementwise_affine=False)  # FiLM supplies scale and shift
        self.film = FiLM(d, d)
        self.ff = feed_forward(d, cfg.mlp_ratio, cfg.dropout)

    def forward(self, h: Tensor, modulation: Modulation, kv: KeysValues, bias: Tensor) -> Tensor:
        x = self.norm_self(h)
        h = h + self.self_attn(x, x)
        h = h + self.cross_attn.attend(self.norm_cross(h), kv, bias)
        return h + self.ff(self.film(self.norm_ff(h), modulation))


class Denoiser(Traced):
    """Lean transformer denoiser (DESIGN.md "Performance budget"): d_model 64, one block."""

    def __init__(self, cfg: NetConfig, plan_dim: int = PLAN_DIM) -> None:
        super().__init__()
        d = cfg.d_model
        self.plan_dim = plan_dim
        self.dropout = cfg.dropout  # a trace would record one draw of it: none is used with it
        self.embed = nn.Linear(4, d)  # (x_t token, x_T token) features
        self.pos = nn.Parameter(torch.zeros(-(-plan_dim // 2), d).normal_(std=0.02))
        self.time = TimeEmbedding(cfg.time_features, d)
        self.blocks = nn.ModuleList(_DenoiserBlock(cfg) for _ in range(cfg.denoiser_layers))
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, 2)

    def cache(self, scene: Scene) -> SceneCache:
        """Projects the scene into each block's cross-attention keys and values."""
        kv = tuple(block.cross_attn.keys_values(scene.tokens) for block in self.blocks)
        return SceneCache(kv, scene.bias)

    def modulations(self, t: Tensor) -> tuple[Modulation, ...]:
        """t (R,) -> each block's FiLM modulation at those times, pairs of (R, 1, d): all of a
        step that depends on its time alone. A chain computes it for all its steps in one call
        (a call of 4 rows or more rounds each row alike, so a step's rows are as before)."""
        temb = self.time(t)
        return tuple(block.film.modulation(temb) for block in self.blocks)

    def step_modulations(
        self, x: Tensor, times: Sequence[float]
    ) -> dict[float, tuple[Modulation, ...]]:
        """``modulations`` of x's B rows at each of a chain's times, all in one call (at batch 1
        the time's layers were a tenth of a plan): {t: per block a pair of (B, 1, d)}."""
        t = x.new_tensor(list(times))[:, None].expand(len(times), x.shape[0]).reshape(-1)
        steps = [
            tuple(m.unflatten(0, (len(times), -1)) for m in block) for block in self.modulations(t)
        ]
        return {
            time: tuple((gain[i], shift[i]) for gain, shift in steps)
            for i, time in enumerate(times)
        }

    def forward(
        self,
        x_t: Tensor,
        t: float | Tensor,
        x_T: Tensor,
        cache: SceneCache,
        modulation: tuple[Modulation, ...] | None = None,
    ) -> Tensor:
        """x_t (B, D), t float or (B,), x_T (B, D), cache of B scenes -> x0_hat (B, D);
        ``modulation``: ``modulations`` at t, where the caller computed them with its chain's.

        Without gradients and dropout (planning, collection, evaluation) it runs a trace of the same
        computation: the same kernels on the same inputs, so bit-identical, at half the cost of
        a call at batch 1 and about 1.1x at 64 rows, where Python's per-op overhead matters less.
        """
        if modulation is None:
            if isinstance(t, Tensor):
                t = t.reshape(-1).expand(x_t.shape[0])
            else:
                t = x_t.new_full((x_t.shape[0],), t)
            name, fn, flat = "predict", self.predict, (x_t, t, x_T, cache.bias, *flat_kv(cache))
        else:  # a chain's step: its time's layers ran with the chain's
            gains_shifts = (tensor for pair in modulation for tensor in pair)
            flat = (x_t, x_T, cache.bias, *gains_shifts, *flat_kv(cache))
            name, fn = "modulated", self.modulated
        dropout = self.training and self.dropout > 0
        if torch.is_grad_enabled() or dropout or torch.jit.is_tracing():  # (a plan's trace
            return fn(*flat)  # records these ops in its own)
        return traced_call(self, name, fn, flat)

    def predict(self, x_t: Tensor, t: Tensor, x_T: Tensor, bias: Tensor, *kv: Tensor) -> Tensor:
        """``forward`` on tensors only (t (B,), kv the blocks' keys and values in turn): the
        signature a trace records."""
        gains_shifts = (tensor for pair in self.modulations(t) for tensor in pair)
        return self.modulated(x_t, x_T, bias, *gains_shifts, *kv)

    def modulated(self, x_t: Tensor, x_T: Tensor, bias: Tensor, *tensors: Tensor) -> Tensor:
        """``forward`` with its time's modulation given, on tensors only: each block's gain and
        shift in turn, then each block's keys and values in turn."""
        n = 2 * len(self.blocks)
        modulation, kv = tensors[:n], tensors[n:]
        tokens = [plan_tokens(x, self.plan_dim) for x in (x_t, x_T)]
        h = self.embed(torch.cat(tokens, dim=-1)) + self.pos
        for i, block in enumerate(self.blocks):
            pair, keys_values = modulation[2 * i : 2 * i + 2], kv[2 * i : 2 * i + 2]
            h = block(h, pair, keys_values, bias)
        return self.head(self.norm(h)).flatten(-2)[:, : self.plan_dim]


def flat_kv(cache: SceneCache) -> tuple[Tensor, ...]:
    """The blocks' keys and values in turn."""
    return tuple(tensor for kv in cache.kv for tensor in kv)
