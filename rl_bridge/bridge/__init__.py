"""Diffusion-bridge maths on plain tensors: VP schedules, bridge and diffusion marginals, DBIM
steps, log-probs.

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
from rl_bridge.bridge.schedule import (
    MarginalSchedule,
    VPBridgeSchedule,
    VPDiffusionSchedule,
    VPSchedule,
)

__all__ = [
    "BridgeChain",
    "MarginalSchedule",
    "VPBridgeSchedule",
    "VPDiffusionSchedule",
    "VPSchedule",
    "bridge_chain",
    "bridge_sample",
    "bridge_step",
    "transition_log_prob",
]
