"""The report's episode GIF: planners recorded on one evaluation seed, stacked and in sync."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from envs.metrics import EpisodeMetrics
from envs.overtaking import CONTROL_FREQUENCY
from envs.rollout import (
    GIF_EVERY,
    Planner,
    record_episode,
    run_episode,
    torch_threads,
    write_gif,
)
from envs.scenario import family_name
from envs.seeds import seeds as seed_list
from envs.wrappers import make_plan_env
from rl_bridge.report.results import make_planner

LABEL_HEIGHT = 22  # [px] text strip above each GIF panel
END_HOLD_MS = 1500  # [ms] the final picture stays this long before the GIF loops


@dataclass(frozen=True)
class RecordedEpisode:
    """A planner's rendered episode: label, control-step frames (H, W, 3), metrics."""

    label: str
    frames: list[np.ndarray]
    metrics: EpisodeMetrics


def outcome(m: EpisodeMetrics) -> str:
    """How an episode ended, in words."""
    if m.success:
        return f"success in {m.duration:.1f} s"
    if m.collided:
        return f"collision at {m.duration:.1f} s"
    if m.offroad:
        return f"off road at {m.duration:.1f} s"
    return f"timeout at {m.duration:.1f} s (route {m.route_completion:.0f}%)"


def compose_frames(episodes: Sequence[RecordedEpisode], times: Sequence[int]) -> list[np.ndarray]:
    """One picture per control-step index in ``times``: the episodes' frames stacked top to
    bottom, each under a strip with its label and clock; a finished episode holds its last frame
    and shows its outcome. -> frames (n * (LABEL_HEIGHT + H), W, 3) uint8."""
    font = ImageFont.load_default(size=14)
    height, width = episodes[0].frames[0].shape[:2]
    dt = 1.0 / CONTROL_FREQUENCY  # [s] one control step
    out = []
    for t in times:
        canvas = Image.new("RGB", (width, len(episodes) * (LABEL_HEIGHT + height)), (25, 25, 25))
        draw = ImageDraw.Draw(canvas)
        for k, e in enumerate(episodes):
            i = min(t, len(e.frames) - 1)
            top = k * (LABEL_HEIGHT + height)
            text = f"{e.label}    t = {i * dt:4.1f} s"
            if i == len(e.frames) - 1:
                text += f"    {outcome(e.metrics)}"
            draw.text((6, top + 3), text, fill=(240, 240, 240), font=font)
            canvas.paste(Image.fromarray(e.frames[i]), (0, top + LABEL_HEIGHT))
        out.append(np.asarray(canvas))
    return out


def gif_times(lengths: Sequence[int]) -> list[int]:
    """Control-step indices the GIF shows: every GIF_EVERY-th, and the longest episode's last
    frame always, so every outcome appears."""
    last = max(lengths) - 1
    times = list(range(0, last + 1, GIF_EVERY))
    return times if times[-1] == last else [*times, last]


def choose_seed(
    planners: Sequence[Planner],
    family: str,
    candidates: Sequence[int],
    control_steps: int,
    improved: tuple[int, int] | None = None,
) -> tuple[int, str]:
    """(seed, why) of the episode the report shows, by the first rule that any candidate meets:

    1. with ``improved = (i, j)`` (planner i pretrained, planner j fine-tuned from it): the first
       candidate on which planner i fails and planner j succeeds, the change the table reports;
    2. the first candidate on which the planners' outcomes (success or not) differ;
    3. the first candidate.
    """
    if len(planners) < 2 or len(candidates) < 2:
        return candidates[0], f"the first evaluation seed of {family}"
    first = f"the first of the first {len(candidates)} evaluation seeds of {family}"
    differ = None
    env = make_plan_env(family, control_steps)
    try:
        for seed in candidates:
            success = [run_episode(env, p, seed, family).success for p in planners]
            if improved is not None and not success[improved[0]] and success[improved[1]]:
                return (
                    seed,
                    f"{first} on which the pretrained planner fails and the fine-tuned succeeds",
                )
            if differ is None and len(set(success)) > 1:
                if improved is None:
                    return seed, f"{first} on which the planners' outcomes differ"
                differ = seed
    finally:
        env.close()
    if differ is not None:
        return differ, (
            f"{first} on which the planners' outcomes differ (on none of them does the "
            "pretrained planner fail where the fine-tuned one succeeds)"
        )
    return candidates[0], (
        f"the first evaluation seed of {family}; the planners' outcomes agree on the first "
        f"{len(candidates)}"
    )


@dataclass(frozen=True)
class EpisodeGif:
    """What ``episode_gif`` wrote: the GIF, a still, the seed and why, each planner's outcome."""

    gif: Path
    still: Path
    family: str
    seed: int
    why: str
    outcomes: list[tuple[str, str]]


def episode_gif(
    planners: Sequence[tuple[str, str]],
    out_dir: str | Path,
    family: str = "oncoming",  # a name or a scenario YAML path
    seed: int | None = None,
    search: int = 10,
    control_steps: int = 5,
    improved: tuple[int, int] | None = None,
) -> EpisodeGif:
    """Record every (label, planner spec) on one evaluation seed and write the stacked GIF.

    seed: an explicit seed; else ``choose_seed`` over the first ``search`` evaluation seeds
    (envs.seeds "eval"), the episodes scripts/evaluate.py runs first; improved: indices of a
    pretrained planner and the one fine-tuned from it, for choose_seed's first rule.
    """
    out_dir = Path(out_dir)
    with torch_threads(1):
        instances = [make_planner(spec) for _, spec in planners]
        if seed is None:
            seed, why = choose_seed(
                instances, family, seed_list("eval", max(search, 1)), control_steps, improved
            )
        else:
            why = "chosen by the caller"
        episodes = []
        for (label, _), planner in zip(planners, instances, strict=True):
            frames, metrics = record_episode(planner, family, seed, control_steps)
            episodes.append(RecordedEpisode(label, frames, metrics))
    lengths = [len(e.frames) for e in episodes]
    name = family_name(family)
    gif = out_dir / f"episode_{name}_{seed}.gif"
    write_gif(gif, compose_frames(episodes, gif_times(lengths)), every=1, last_ms=END_HOLD_MS)
    still = gif.with_suffix(".png")
    Image.fromarray(compose_frames(episodes, [min(lengths) - 1])[0]).save(still)
    return EpisodeGif(
        gif, still, name, seed, why, [(e.label, outcome(e.metrics)) for e in episodes]
    )
