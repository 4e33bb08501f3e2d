"""Diffusion-bridge maths on plain tensors: VP schedule, bridge marginal, DBIM steps, log-probs.

No networks, environments or torchrl here: the planner and the RL actor bind a denoiser to these
functions, and the tests bind an oracle.
"""

from rl_bridge.bridge.sampling import (
    BridgeChain,
    bridge_chain,
    bridge_sample,
    bridge_step,
    transition_log_prob,
)
from rl_bridge.bridge.schedule import VPBridgeSchedule

__all__ = [
    "BridgeChain",
    "VPBridgeSchedule",
    "bridge_chain",
    "bridge_sample",
    "bridge_step",
    "transition_log_prob",
]
