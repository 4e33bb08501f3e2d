"""Sizes of the planner's networks (one config group, validated by rl_bridge.config)."""

from __future__ import annotations

from dataclasses import dataclass

from rl_bridge.config import param
from rl_bridge.errors import ConfigError


@dataclass
class NetConfig:
    """Widths and depths of encoder, denoiser, classifier and critic.

    The defaults are DESIGN.md's lean planner (d_model 64, one block each), sized so a 20-step
    plan costs a few milliseconds on one CPU thread.
    """

    n_tokens: int = param(11, "observation rows: the ego first, then the nearest vehicles", ge=1)
    n_features: int = param(9, "features per observation row; feature 0 is presence (1/0)", ge=1)
    d_model: int = param(64, "token width of every network", ge=8)
    heads: int = param(4, "attention heads; must divide d_model", ge=1)
    mlp_ratio: int = param(2, "hidden width of the feed-forward blocks, in units of d_model", ge=1)
    encoder_layers: int = param(1, "self-attention blocks of the scene encoder", ge=1)
    denoiser_layers: int = param(1, "self+cross-attention blocks of the denoiser", ge=1)
    classifier_layers: int = param(1, "cross-attention blocks of the anchor classifier", ge=1)
    time_features: int = param(32, "sinusoidal features of the diffusion time t", ge=2)
    critic_hidden: int = param(64, "hidden width of the critic's MLP", ge=1)
    dropout: float = param(0.0, "dropout in attention and feed-forward blocks", ge=0.0, lt=1.0)

    def __post_init__(self) -> None:
        if self.d_model % self.heads:
            raise ConfigError(f"heads ({self.heads}) must divide d_model ({self.d_model})")
        if self.time_features % 2:
            raise ConfigError(
                f"time_features must be even (sin, cos pairs), got {self.time_features}"
            )
