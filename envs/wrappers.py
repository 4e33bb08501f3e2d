"""PlanEnv (one plan per step) and the torchrl env factory.

``PlanEnv`` takes one plan (envs.plan: 21 floats, ego frame, metres and m/s), holds it for
``control_steps`` control steps (default 5: plans at 2 Hz over 10 Hz control), tracks it with
``envs.control.PlanTracker`` and returns the sum of the control steps' rewards (and of each named
term in ``info["rewards"]``). A plan with NaN/inf is replaced by ``fallback_plan`` (straight ahead
at the current speed); finite values outside ``PLAN_LOW``/``PLAN_HIGH`` are clipped. Both are
counted per episode in ``info["plans_nonfinite"]`` / ``info["plans_clipped"]``; the episode goes on.

With ``record_frames`` it keeps one rgb_array frame per control step in ``frames``; with
``draw_plan`` (the default) each frame shows the plan being tracked: the polyline from the ego's
pose at planning time through the 10 path points, as the tracker holds it in the world frame, so a
viewer sees what the planner intended and how the car followed it.

``make_torchrl_env`` wraps a PlanEnv in torchrl's ``GymWrapper`` with an info reader whose specs
cover ``INFO_SPEC_KEYS`` (the metrics' inputs) and ``("rewards", term)``, so a collector's
tensordict carries "observation" (11, 9), "action" (21,), "reward" (1,), "done", "terminated",
"truncated" and those info entries. It is a plain module-level function, so
``functools.partial(make_torchrl_env, family, seed=...)`` pickles into collector workers.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from PIL import Image, ImageDraw
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import GymWrapper
from torchrl.envs.gym_like import BaseInfoDictReader

from envs.control import ControllerConfig, PlanTracker
from envs.overtaking import OvertakingEnv
from envs.plan import N_PATH_POINTS, PATH_ARC, PLAN_DIM, ego_to_world, join_plan, split_plan
from envs.scenario import ScenarioConfig

PLAN_LOW = np.array([-10.0, -25.0] * N_PATH_POINTS + [0.0], dtype=np.float32)  # [m], [m/s]
PLAN_HIGH = np.array([75.0, 25.0] * N_PATH_POINTS + [40.0], dtype=np.float32)
PLAN_COLOR = (230, 40, 200)  # magenta: apart from the road's grey and the vehicles' colours
REWARD_TERMS = ("progress", "collision", "offroad", "oncoming_lane", "jerk", "completion")
# info key -> torch dtype; every one is in the last info of an episode (metrics.EpisodeMetrics).
INFO_SPEC_KEYS: dict[str, torch.dtype] = {
    "success": torch.bool,
    "collided": torch.bool,
    "collision_kind": torch.int64,
    "offroad": torch.bool,
    "timeout": torch.bool,
    "in_oncoming_lane": torch.bool,
    "route_completion": torch.float32,
    "driving_score": torch.float32,
    "efficiency": torch.float32,
    "comfort": torch.float32,
    "oncoming_time": torch.float32,
    "min_ttc": torch.float32,
    "elapsed": torch.float32,
    "family_id": torch.int64,
    "plans_nonfinite": torch.int64,
    "plans_clipped": torch.int64,
}


def fallback_plan(speed: float) -> np.ndarray:
    """Straight ahead at ``speed`` [m/s]: what a non-finite plan is replaced by."""
    path = np.stack([PATH_ARC, np.zeros(N_PATH_POINTS)], axis=-1)
    return join_plan(path, speed)


def sanitize_plan(plan: np.ndarray, speed: float) -> tuple[np.ndarray, bool, bool]:
    """-> (a safe float32 plan (21,), was it non-finite, was it clipped).

    ``plan`` may be anything array-like; a wrong size counts as non-finite.
    """
    p = np.asarray(plan, dtype=np.float64).reshape(-1)
    if p.shape != (PLAN_DIM,) or not np.isfinite(p).all():
        return fallback_plan(float(np.clip(speed, PLAN_LOW[-1], PLAN_HIGH[-1]))), True, False
    clipped = np.clip(p, PLAN_LOW, PLAN_HIGH)
    return clipped.astype(np.float32), False, bool((clipped != p).any())


def draw_path(frame: np.ndarray, pixels: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    """frame: (H, W, 3) uint8; pixels: (M, 2) [px] (column, row) -> a copy with the polyline
    and a dot on every point after the first (the plan's path points) drawn on it."""
    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    points = [(float(c), float(r)) for c, r in pixels]
    draw.line(points, fill=color, width=2)
    for c, r in points[1:]:
        draw.ellipse((c - 2, r - 2, c + 2, r + 2), fill=color)
    return np.asarray(image)


class PlanEnv(gym.Wrapper):
    """One step = one plan held for ``control_steps`` control steps of an OvertakingEnv."""

    def __init__(
        self,
        env: OvertakingEnv,
        control_steps: int = 5,
        controller: ControllerConfig | None = None,
        episode_seeds: Sequence[int] | None = None,
        record_frames: bool = False,
        draw_plan: bool = True,
    ) -> None:
        """episode_seeds: seeds taken in turn by ``reset()`` calls without a seed (cycled).
        record_frames: keep ``render()`` frames of every control step in ``self.frames`` (the
        base env must render "rgb_array"). draw_plan: draw the tracked plan on those frames."""
        super().__init__(env)
        if control_steps < 1:
            raise ValueError("control_steps must be >= 1")
        self.control_steps = control_steps
        self.tracker = PlanTracker(controller)
        self.action_space = gym.spaces.Box(PLAN_LOW, PLAN_HIGH, dtype=np.float32)
        self.observation_space = env.observation_space
        self.episode_seeds = list(episode_seeds) if episode_seeds is not None else None
        self._next_seed = 0
        self.record_frames = record_frames
        self.draw_plan = draw_plan
        self.frames: list[np.ndarray] = []
        self._plan_world: np.ndarray | None = None  # (P + 1, 2) world [m]: ego pose, path points
        self._nonfinite = self._clipped = 0

    @property
    def base(self) -> OvertakingEnv:
        return self.env.unwrapped

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        if seed is None and self.episode_seeds:
            seed = self.episode_seeds[self._next_seed % len(self.episode_seeds)]
            self._next_seed += 1
        obs, info = self.env.reset(seed=seed, options=options)
        self.tracker.reset()
        self._nonfinite = self._clipped = 0
        self._plan_world = None
        self.frames = [self._frame()] if self.record_frames else []
        return obs, self._plan_info(info, dict.fromkeys(REWARD_TERMS, 0.0))

    def step(self, plan: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        base = self.base
        ego = base.vehicle
        plan, nonfinite, clipped = sanitize_plan(plan, ego.speed)
        self._nonfinite += nonfinite
        self._clipped += clipped
        self.tracker.set_plan(plan, ego.position, ego.heading)
        if self.record_frames:
            path, _ = split_plan(plan)
            self._plan_world = ego_to_world(
                np.concatenate([np.zeros((1, 2)), path]), ego.position, ego.heading
            )
        total, terms = 0.0, dict.fromkeys(REWARD_TERMS, 0.0)
        for _ in range(self.control_steps):
            action = self.tracker.action(ego.position, ego.heading, ego.speed, base.dt)
            reward, terminated, truncated = base.advance(action)
            if self.record_frames:
                self.frames.append(self._frame())
            total += reward
            for k, v in base.reward_terms().items():
                terms[k] += v
            if terminated or truncated:
                break
        info = self._plan_info(base.info(action), terms)
        info["plan_sanitized"] = nonfinite or clipped
        return base.observe(), total, terminated, truncated, info

    def _frame(self) -> np.ndarray:
        """The rendered frame (H, W, 3), with the tracked plan drawn when there is one."""
        frame = self.env.render()
        if not self.draw_plan or self._plan_world is None:
            return frame
        surface = self.base.viewer.sim_surface  # its origin is the one this render used
        pixels = np.array([surface.pos2pix(x, y) for x, y in self._plan_world])
        return draw_path(frame, pixels, PLAN_COLOR)

    def _plan_info(self, info: dict, terms: dict[str, float]) -> dict:
        info = dict(info)
        info["rewards"] = terms
        info["plans_nonfinite"] = self._nonfinite
        info["plans_clipped"] = self._clipped
        return info


def make_plan_env(
    family: str | ScenarioConfig = "clear",
    control_steps: int = 5,
    render_mode: str | None = None,
    episode_seeds: Sequence[int] | None = None,
    record_frames: bool = False,
    draw_plan: bool = True,
) -> PlanEnv:
    """A PlanEnv over ``OvertakingEnv(family)`` (also the gymnasium entry point).

    record_frames renders offscreen unless SDL_VIDEODRIVER says otherwise: pygame's "dummy"
    driver gives black frames in highway-env 1.12, and a recording needs no window.
    """
    if record_frames:
        os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    base = OvertakingEnv(family, render_mode="rgb_array" if record_frames else render_mode)
    return PlanEnv(
        base,
        control_steps,
        episode_seeds=episode_seeds,
        record_frames=record_frames,
        draw_plan=draw_plan,
    )


class InfoReader(BaseInfoDictReader):
    """Reads ``INFO_SPEC_KEYS`` and the reward terms from PlanEnv's info with fixed specs.

    torchrl's default reader needs numpy values (``.dtype``); highway-env's info holds Python
    bools and floats, so this reader converts each value to its spec's dtype.
    """

    def __init__(self) -> None:
        specs: dict[str, Any] = {}
        for key, dtype in INFO_SPEC_KEYS.items():
            if dtype is torch.bool:
                specs[key] = Bounded(0, 1, shape=(), dtype=torch.bool)
            else:
                specs[key] = Unbounded(shape=(), dtype=dtype)
        specs["rewards"] = Composite(
            {k: Unbounded(shape=(), dtype=torch.float32) for k in REWARD_TERMS}, shape=()
        )
        self._spec = Composite(specs, shape=())

    def __call__(self, info_dict: dict[str, Any], tensordict: TensorDictBase) -> TensorDictBase:
        for key, dtype in INFO_SPEC_KEYS.items():
            tensordict.set(key, torch.tensor(info_dict[key], dtype=dtype))
        terms = info_dict["rewards"]
        for k in REWARD_TERMS:
            tensordict.set(("rewards", k), torch.tensor(terms[k], dtype=torch.float32))
        return tensordict

    @property
    def info_spec(self) -> Composite:
        return self._spec


def make_torchrl_env(
    family: str | ScenarioConfig = "clear",
    seed: int | None = None,
    control_steps: int = 5,
    episode_seeds: Sequence[int] | None = None,
    device: str | torch.device = "cpu",
) -> GymWrapper:
    """torchrl env of one family: PlanEnv in a GymWrapper with the info specs set.

    seed: passed to ``set_seed`` (first episode's seed). episode_seeds: seeds of the following
    episodes in turn (e.g. ``envs.seeds.seeds("rl_train", n, offset)``); without them highway-env's
    RNG simply continues from ``seed``.
    """
    env = GymWrapper(
        make_plan_env(family, control_steps, episode_seeds=episode_seeds), device=device
    )
    env.set_info_dict_reader(InfoReader())
    if seed is not None:
        env.set_seed(seed)
    return env
