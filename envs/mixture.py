"""A PlanEnv over a mixture of scenario families, the family drawn per episode from its seed.

RL training mixes the out-of-distribution family with the in-distribution ones in every worker;
drawing the family from the episode seed keeps "same seed, same episode" true for the mixture.
Families are names or scenario YAML paths; ``info["family_id"]`` is the family's index in the
mixture's own list (so a family given by path is told apart too), and ``reward`` overrides some
reward weights of every family (a run's ``env.reward``).
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from envs.scenario import load_scenario, with_reward
from envs.wrappers import PlanEnv, make_plan_env


def family_of_seed(seed: int, weights: np.ndarray) -> int:
    """Index of the family an episode seed belongs to (weights sum to 1)."""
    return int(np.random.default_rng([seed, 0x5EED]).choice(len(weights), p=weights))


class FamilyMixEnv(gym.Env):
    """Delegates each episode to the PlanEnv of the family its seed draws."""

    metadata = PlanEnv.metadata

    def __init__(
        self,
        families: Sequence[str],
        weights: Sequence[float],
        control_steps: int = 5,
        episode_seeds: Sequence[int] | None = None,
        reward: dict[str, float] | None = None,
    ) -> None:
        if len(families) != len(weights) or not families:
            raise ValueError("families and weights must be non-empty and of equal length")
        w = np.asarray(weights, dtype=np.float64)
        if (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"family weights must be >= 0 with a positive sum, got {weights}")
        self.weights = w / w.sum()
        self.envs = [
            make_plan_env(with_reward(load_scenario(f), reward or {}), control_steps)
            for f in families
        ]
        self.observation_space = self.envs[0].observation_space
        self.action_space = self.envs[0].action_space
        self.episode_seeds = list(episode_seeds) if episode_seeds is not None else None
        self._next_seed = 0
        self.active_id = 0

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is None and self.episode_seeds:
            seed = self.episode_seeds[self._next_seed % len(self.episode_seeds)]
            self._next_seed += 1
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        self.active_id = family_of_seed(seed, self.weights)
        obs, info = self.envs[self.active_id].reset(seed=seed, options=options)
        info["family_id"] = self.active_id
        return obs, info

    def step(self, plan: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.envs[self.active_id].step(plan)
        info["family_id"] = self.active_id  # PlanEnv builds a new info dict every step
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        for env in self.envs:
            env.close()
