"""The two reference planners of the evaluation, built from the expert's rules.

- eager: overtakes as soon as a slower lead is within 200 m, blind to oncoming traffic and never
  aborting. It shows what "always overtake at once", the habit the demonstrations teach, costs
  when oncoming traffic appears.
- keep: never overtakes; it follows the lead with IDM. Every family's leads are slow enough that it
  cannot finish the route in time (checked by ``envs.scenario.validate``).
"""

from __future__ import annotations

from envs.expert import Expert, ExpertConfig


def eager_planner() -> Expert:
    """The eager baseline (picklable, a planner factory for envs.rollout)."""
    return Expert(ExpertConfig(check_oncoming=False))


def keep_planner() -> Expert:
    """The keep baseline (picklable, a planner factory for envs.rollout)."""
    return Expert(ExpertConfig(allow_overtake=False))


def expert_planner() -> Expert:
    """The privileged expert with its default rules (a planner factory for envs.rollout)."""
    return Expert()


PLANNERS = {"expert": expert_planner, "eager": eager_planner, "keep": keep_planner}
