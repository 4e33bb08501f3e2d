"""The planner's networks: scene encoder, bridge denoiser, anchor classifier, critic.

They read observations shaped by `NetConfig` (n_tokens x n_features, feature 0 = presence) and
never import the environments.
"""

from rl_bridge.nets.config import NetConfig
from rl_bridge.nets.denoiser import Denoiser, SceneCache
from rl_bridge.nets.encoder import Scene, SceneEncoder
from rl_bridge.nets.heads import AnchorClassifier, Critic

__all__ = [
    "AnchorClassifier",
    "Critic",
    "Denoiser",
    "NetConfig",
    "Scene",
    "SceneCache",
    "SceneEncoder",
]
