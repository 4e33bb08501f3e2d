"""highway-env overtaking scenarios, the privileged expert, plan tracking and metrics.

Public API (this package never imports ``rl_bridge``):
- ``OvertakingEnv`` (envs.overtaking): the scenario env, 10 Hz control; ``load_scenario``.
- ``PlanEnv`` / ``make_plan_env`` / ``make_torchrl_env`` (envs.wrappers): one plan per step.
- ``FamilyMixEnv`` (envs.mixture) and ``PlanEnvBatch`` (envs.batch): a family mixture, and
  several envs as one torchrl env, as the fine-tuning collectors step them.
- ``Expert`` and the eager / keep baselines (envs.expert, envs.baselines).
- ``evaluate`` (envs.rollout): multi-process closed-loop evaluation -> per-family metrics.
- ``seeds`` / ``SEED_RANGES`` (envs.seeds): disjoint demo / RL-train / evaluation seeds.
- ``N_TOKENS``, ``N_FEATURES`` (envs.observation), ``PLAN_DIM`` (envs.plan).

Gymnasium ids, all registered here for every discovered family (``FAMILIES``: the YAMLs at the
top level of configs/scenarios/): ``rl_bridge/Overtake<Family>-v0`` (OvertakingEnv, low-level
action) and ``rl_bridge/PlanOvertake<Family>-v0`` (PlanEnv), e.g. Clear, Parked, Oncoming,
OncomingHard (``ENV_IDS`` / ``PLAN_ENV_IDS`` map family names to ids).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from envs.observation import N_FEATURES, N_TOKENS
from envs.overtaking import OvertakingEnv
from envs.plan import PLAN_DIM
from envs.scenario import FAMILIES, ScenarioConfig, load_scenario
from envs.seeds import SEED_RANGES, seeds
from envs.wrappers import PlanEnv, make_plan_env, make_torchrl_env


def _camel(family: str) -> str:
    return "".join(part.capitalize() for part in family.split("-"))


ENV_IDS = {f: f"rl_bridge/Overtake{_camel(f)}-v0" for f in FAMILIES}
PLAN_ENV_IDS = {f: f"rl_bridge/PlanOvertake{_camel(f)}-v0" for f in FAMILIES}

for _family in FAMILIES:
    if ENV_IDS[_family] not in registry:
        register(ENV_IDS[_family], "envs.overtaking:OvertakingEnv", kwargs={"scenario": _family})
    if PLAN_ENV_IDS[_family] not in registry:
        register(PLAN_ENV_IDS[_family], "envs.wrappers:make_plan_env", kwargs={"family": _family})

__all__ = [
    "ENV_IDS",
    "FAMILIES",
    "N_FEATURES",
    "N_TOKENS",
    "PLAN_DIM",
    "PLAN_ENV_IDS",
    "SEED_RANGES",
    "OvertakingEnv",
    "PlanEnv",
    "ScenarioConfig",
    "load_scenario",
    "make_plan_env",
    "make_torchrl_env",
    "seeds",
]
