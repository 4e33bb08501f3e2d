"""Several PlanEnvs as one torchrl env of batch size (n,), stepped in series in this process.

It computes what torchrl's ``SerialEnv`` of ``GymWrapper``s (with ``InfoReader``) computes for
the same gym envs, to the last bit: the same specs, keys, dtypes and values, and the same calls
to each env in the same order. It builds one tensordict per batch from stacked arrays, where
those make and copy a tensordict per env and value (docs/speed.md: 8 PlanEnvs stepped for
33 ms a batch through them, 13 ms of it in the envs).

The envs must be PlanEnv-like: ``step(plan)`` with ``plan`` a float32 array (21,), and an info
holding every ``INFO_SPEC_KEYS`` entry and the ``rewards`` terms, at reset and at every step.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from envs.wrappers import INFO_SPEC_KEYS, REWARD_TERMS, InfoReader

_DONE_KEYS = ("done", "terminated", "truncated")


class PlanEnvBatch(EnvBase):
    """``envs[i]`` is row i of every tensordict; a partial reset resets the rows it marks."""

    def __init__(self, envs: Sequence[gym.Env]) -> None:
        super().__init__(device="cpu", batch_size=torch.Size([len(envs)]))
        self.envs = list(envs)
        n = len(self.envs)
        obs, plan = self.envs[0].observation_space, self.envs[0].action_space
        observation = InfoReader().info_spec.clone()
        observation["observation"] = Bounded(
            torch.as_tensor(obs.low), torch.as_tensor(obs.high), obs.shape, dtype=torch.float32
        )
        self.full_observation_spec = observation.expand(n)
        action = Bounded(
            torch.as_tensor(plan.low), torch.as_tensor(plan.high), plan.shape, dtype=torch.float32
        )
        self.full_action_spec = Composite(action=action, shape=()).expand(n)
        self.full_reward_spec = Composite(reward=Unbounded(shape=(1,)), shape=()).expand(n)
        done = {key: Categorical(2, (1,), dtype=torch.bool) for key in _DONE_KEYS}
        self.full_done_spec = Composite(done, shape=()).expand(n)
        # what a row that a partial reset leaves holds (torchrl keeps the input's values there)
        self._blank = (
            np.zeros(obs.shape, dtype=np.float32),
            dict.fromkeys(INFO_SPEC_KEYS, 0) | {"rewards": dict.fromkeys(REWARD_TERMS, 0)},
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        plans = tensordict.get("action").numpy()
        results = [env.step(plan) for env, plan in zip(self.envs, plans, strict=True)]
        observations, rewards, terminated, truncated, infos = zip(*results, strict=True)
        out = self._observed(observations, infos)
        out.set("reward", torch.as_tensor(np.array(rewards), dtype=torch.float32).unsqueeze(-1))
        terminated = torch.as_tensor(np.array(terminated, dtype=bool)).unsqueeze(-1)
        truncated = torch.as_tensor(np.array(truncated, dtype=bool)).unsqueeze(-1)
        out.set("terminated", terminated)
        out.set("truncated", truncated)
        out.set("done", terminated | truncated)
        return out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        """Resets the rows of ``tensordict["_reset"]`` (all without one); the other rows hold
        zeros, which torchrl replaces with the input's values."""
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        rows = range(len(self.envs)) if mask is None else mask.reshape(-1).nonzero()[:, 0].tolist()
        resets = {i: self.envs[i].reset(**kwargs) for i in rows}
        observations, infos = zip(
            *(resets.get(i, self._blank) for i in range(len(self.envs))), strict=True
        )
        return self._observed(observations, infos)

    def _observed(self, observations: Sequence[np.ndarray], infos: Sequence[dict]) -> TensorDict:
        """The observation and ``InfoReader``'s entries of every row, each converted as it
        converts one row's (through the value's own float64 or int, to the spec's dtype)."""
        values = {"observation": torch.as_tensor(np.stack(observations), dtype=torch.float32)}
        for key, dtype in INFO_SPEC_KEYS.items():
            values[key] = torch.as_tensor(np.array([info[key] for info in infos]), dtype=dtype)
        values["rewards"] = {
            term: torch.as_tensor(
                np.array([info["rewards"][term] for info in infos]), dtype=torch.float32
            )
            for term in REWARD_TERMS
        }
        return TensorDict(values, batch_size=self.batch_size)

    def _set_seed(self, seed: int | None) -> None:
        """Env i resets with ``seed + i``, as a GymWrapper's ``set_seed`` resets its env: an
        env without episode seeds then draws its following episodes from that seed."""
        for i, env in enumerate(self.envs):
            env.reset(seed=None if seed is None else seed + i)

    def close(self, *, raise_if_closed: bool = True) -> None:
        for env in self.envs:
            env.close()
        super().close(raise_if_closed=raise_if_closed)
