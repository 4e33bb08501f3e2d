"""Which target speeds a planner can produce: its deterministic plans over a fixed set of scenes.

The anchors' speed range (``describe_anchors``) bounds what a bridge starts from, not what it
ends at, so the check that matters is closed on the planner's own output: the expert drives the
first evaluation seeds of each family without perturbation, every state it meets is a scene, and
the planner plans each scene with its deterministic procedure (classifier argmax, eta = 0). The
expert's own target speeds in the same scenes say what the range should be: on ``stop-and-go``
it stands behind the stopped column, on an open road it drives at the speed limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from envs.seeds import seeds as seed_list
from rl_bridge.collect import PerturbConfig, record_expert_episode
from rl_bridge.evaluate import CheckpointPlanner

SCENE_FAMILIES = ("stop-and-go", "clear", "parked")
# Episodes per family: 3,562 scenes with the default families, recorded and planned in about 4 s.
# The first 4 evaluation seeds alone never bring the expert below 2.24 m/s (since the
# stop-and-go redesign it often passes a standing column); over 16 it targets below 1 m/s in 9
# scenes, behind a column at under 1 m/s.
SCENE_EPISODES = 16


@dataclass(frozen=True)
class Scenes:
    """Observations (n, 11, 9) and the expert's target speed [m/s] in each, (n,)."""

    observation: np.ndarray
    expert_speed: np.ndarray
    label: str  # which families and seeds, for the printout


def expert_scenes(
    families: Sequence[str] = SCENE_FAMILIES, episodes: int = SCENE_EPISODES
) -> Scenes:
    """Every plan step of the expert's unperturbed episodes on the first evaluation seeds."""
    obs, speed = [], []
    no_perturbation = PerturbConfig(prob=0.0)
    seeds = seed_list("eval", episodes)
    for family in families:
        for seed in seeds:
            episode = record_expert_episode(family, seed, perturb=no_perturbation)
            obs.append(episode["observation"])
            speed.append(episode["expert_plan"][:, -1])
    label = f"{', '.join(families)}: evaluation seeds {seeds[0]}..{seeds[-1]}"
    return Scenes(np.concatenate(obs), np.concatenate(speed), label)


@dataclass(frozen=True)
class SpeedRange:
    planner: np.ndarray  # the planner's target speed in each scene [m/s]
    expert: np.ndarray
    label: str  # the scenes'

    def describe(self) -> str:
        def span(v: np.ndarray) -> str:
            q5, q50, q95 = np.percentile(v, [5, 50, 95])
            return (
                f"{v.min():.2f} .. {v.max():.2f} m/s (5 / 50 / 95 %: {q5:.1f} / {q50:.1f} / "
                f"{q95:.1f}; below 1 m/s in {100 * (v < 1).mean():.1f} % of scenes)"
            )

        return "\n".join(
            [
                f"target speeds of deterministic plans over {len(self.planner)} scenes "
                f"({self.label})",
                f"  planner: {span(self.planner)}",
                f"  expert:  {span(self.expert)}",
            ]
        )


def reachable_speeds(planner: CheckpointPlanner, scenes: Scenes) -> SpeedRange:
    plans = planner.plan_batch(scenes.observation)
    return SpeedRange(plans[:, -1], scenes.expert_speed, scenes.label)
