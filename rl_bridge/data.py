"""Demonstration datasets: the paper's frame filter, writing and reading memory-mapped TensorDicts.

A dataset directory holds ``frames/`` (a memory-mapped TensorDict) and ``meta.json``, which also
lists the byte size of every file under ``frames/``: memory-mapping a truncated file would silently
extend it with zeros, so `DemoDataset.load` checks the sizes first, and refuses NaN/inf values.

Shapes (N: frames, P = 21: plan numbers, M = 10: temporal waypoints, V, F: observation tokens and
features):
    observation (N, V, F) float32     expert_plan (N, P) float32     temporal (N, M, 2) float32
    episode, step, seed, family (N,) int64
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from rl_bridge.errors import DatasetError
from rl_bridge.trajectory import geometric_to_temporal, split_plan

DATASET_FORMAT_VERSION = 1
FRAME_KEYS = ("observation", "expert_plan", "temporal", "episode", "step", "seed", "family")
FLOAT_KEYS = ("observation", "expert_plan", "temporal")


@dataclass(frozen=True)
class FilterStats:
    frames: int
    kept_changed: int
    kept_random: int

    @property
    def kept(self) -> int:
        return self.kept_changed + self.kept_random


def changed_frames(
    plans: np.ndarray, speed_tol: float = 0.1, angle_tol_deg: float = 0.5
) -> np.ndarray:
    """Frames of one episode whose plan changed against the previous frame (paper, App. D.1).

    A frame counts as changed when the target speed moved by more than ``speed_tol`` [m/s] or the
    bearing of any path waypoint by more than ``angle_tol_deg`` [deg]. The first frame always
    counts. plans: (T, 21) as [x1, y1, ..., x10, y10, v]; returns a (T,) bool mask.
    """
    path = plans[:, :-1].reshape(len(plans), -1, 2)
    bearing = np.degrees(np.arctan2(path[..., 1], path[..., 0]))
    changed = np.ones(len(plans), dtype=bool)
    d_speed = np.abs(np.diff(plans[:, -1]))
    d_angle = np.abs(np.diff(bearing, axis=0)).max(axis=1)
    changed[1:] = (d_speed > speed_tol) | (d_angle > angle_tol_deg)
    return changed


def filter_frames(
    plans: np.ndarray,
    rng: np.random.Generator,
    speed_tol: float = 0.1,
    angle_tol_deg: float = 0.5,
    keep_fraction: float = 0.14,
) -> tuple[np.ndarray, FilterStats]:
    """Keep every changed frame and a random ``keep_fraction`` of the rest; (T,) bool mask."""
    changed = changed_frames(plans, speed_tol, angle_tol_deg)
    lucky = ~changed & (rng.random(len(plans)) < keep_fraction)
    stats = FilterStats(len(plans), int(changed.sum()), int(lucky.sum()))
    return changed | lucky, stats


def frames_from(obs: torch.Tensor, expert_plan: torch.Tensor, episode_length: int) -> TensorDict:
    """Frames of the dataset layout from observations (N, V, F) and plans (N, P), cut into
    episodes of ``episode_length`` frames (episode i has seed i, family 0; the temporal plan is
    the plan driven at its target speed): how the benchmarks and tests build demonstrations
    without running the expert."""
    n = obs.shape[0]
    index = torch.arange(n)
    path, speed = split_plan(expert_plan)
    return TensorDict(
        {
            "observation": obs,
            "expert_plan": expert_plan,
            "temporal": geometric_to_temporal(path, speed),
            "episode": index // episode_length,
            "step": index % episode_length,
            "seed": index // episode_length,
            "family": torch.zeros(n, dtype=torch.long),
        },
        batch_size=[n],
    )


def write_dataset(directory: str | Path, frames: TensorDict, meta: dict[str, Any]) -> Path:
    """Memory-map the frames and write meta.json (with counts and the format version)."""
    directory = Path(directory)
    missing = [k for k in FRAME_KEYS if k not in frames]
    if missing:
        raise ValueError(f"frames lack {missing}")
    if (directory / "meta.json").exists():
        raise DatasetError(f"{directory} already holds a dataset; choose another out=DIR")
    directory.mkdir(parents=True, exist_ok=True)
    frames.memmap_(directory / "frames")
    meta = {
        **meta,
        "format_version": DATASET_FORMAT_VERSION,
        "frames": frames.batch_size[0],
        "episodes": int(frames["episode"].unique().numel()),
        "files": _file_sizes(directory),
    }
    # meta.json last: its presence marks a complete dataset.
    (directory / "meta.json").write_text(json.dumps(meta, indent=2))
    return directory


def _file_sizes(directory: Path) -> dict[str, int]:
    """{path relative to the dataset: bytes} of every file under ``frames/``."""
    return {
        str(path.relative_to(directory)): path.stat().st_size
        for path in sorted((directory / "frames").rglob("*"))
        if path.is_file()
    }


def _check_files(directory: Path, expected: dict[str, int]) -> None:
    """Refuse a missing or resized frame file, before memory-mapping would extend it."""
    for name, size in expected.items():
        path = directory / name
        if not path.is_file():
            raise DatasetError(f"dataset {directory} is incomplete: {name} is missing")
        if path.stat().st_size != size:
            raise DatasetError(
                f"dataset {directory} is truncated or was modified: {name} holds "
                f"{path.stat().st_size} bytes, meta.json says {size}"
            )


def _check_finite(directory: Path, frames: TensorDict) -> None:
    for key in FLOAT_KEYS:
        bad = ~torch.isfinite(frames[key].reshape(frames.batch_size[0], -1)).all(-1)
        if bad.any():
            first = int(bad.nonzero()[0])
            raise DatasetError(
                f"dataset {directory} is corrupt: {int(bad.sum())} frames hold non-finite "
                f"(NaN or inf) {key} values, the first is frame {first}"
            )


class DemoDataset:
    """Demonstrations read from disk, split into train and validation by episode."""

    def __init__(self, frames: TensorDict, meta: dict[str, Any]) -> None:
        self.frames = frames
        self.meta = meta

    @classmethod
    def load(cls, directory: str | Path) -> DemoDataset:
        directory = Path(directory)
        meta_path = directory / "meta.json"
        if not directory.is_dir():
            raise DatasetError(f"dataset {directory} does not exist (run collect_demos.py first)")
        if not meta_path.is_file():
            raise DatasetError(
                f"dataset {directory} has no meta.json: it is incomplete or not a dataset"
            )
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as exc:
            raise DatasetError(f"dataset {meta_path} is corrupt: {exc}") from None
        version = meta.get("format_version")
        if version != DATASET_FORMAT_VERSION:
            raise DatasetError(
                f"dataset {directory} has format version {version}; this rl-bridge reads "
                f"version {DATASET_FORMAT_VERSION}"
            )
        _check_files(directory, meta.get("files", {}))
        try:
            frames = TensorDict.load_memmap(directory / "frames")
        except Exception as exc:
            raise DatasetError(f"dataset {directory}/frames cannot be read: {exc}") from None
        missing = [k for k in FRAME_KEYS if k not in frames]
        if missing:
            raise DatasetError(f"dataset {directory} lacks the fields {missing}")
        if frames.batch_size[0] == 0:
            raise DatasetError(f"dataset {directory} is empty")
        if frames.batch_size[0] != meta.get("frames"):
            raise DatasetError(
                f"dataset {directory} holds {frames.batch_size[0]} frames but meta.json "
                f"says {meta.get('frames')}: it is truncated or was modified"
            )
        _check_finite(directory, frames)
        return cls(frames, meta)

    @classmethod
    def concat(cls, datasets: list[DemoDataset]) -> DemoDataset:
        """One dataset of several (demonstrations and aggregated rollouts): episode ids are
        renumbered so that no two sources share one, which keeps the split by episode honest."""
        parts, offset = [], 0
        for ds in datasets:
            frames = ds.frames.clone()
            frames["episode"] = frames["episode"] + offset
            offset = int(frames["episode"].max()) + 1
            parts.append(frames)
        return cls(torch.cat(parts), {"sources": [ds.meta for ds in datasets]})

    def check_layout(self, obs_shape: tuple[int, ...], plan_dim: int) -> None:
        """Fail clearly when the data does not fit the model's observation and plan layout."""
        got_obs = tuple(self.frames["observation"].shape[1:])
        got_plan = self.frames["expert_plan"].shape[-1]
        if got_obs != tuple(obs_shape) or got_plan != plan_dim:
            raise DatasetError(
                f"dataset observation {got_obs} / plan {got_plan} does not match the model's "
                f"{tuple(obs_shape)} / {plan_dim}"
            )

    def split(self, val_fraction: float, seed: int) -> tuple[TensorDict, TensorDict]:
        """(train, validation) frames; whole episodes go to one side, chosen by seed."""
        episodes = self.frames["episode"].unique()
        gen = torch.Generator().manual_seed(seed)
        order = episodes[torch.randperm(len(episodes), generator=gen)]
        n_val = max(1, round(val_fraction * len(episodes))) if len(episodes) > 1 else 0
        is_val = torch.isin(self.frames["episode"], order[:n_val])
        return self.frames[~is_val].clone(), self.frames[is_val].clone()


def minibatches(
    frames: TensorDict, batch_size: int, generator: torch.Generator, drop_last: bool = False
) -> Iterator[TensorDict]:
    """One shuffled pass over the frames in TensorDict minibatches."""
    order = torch.randperm(frames.batch_size[0], generator=generator)
    stop = len(order) - (len(order) % batch_size if drop_last else 0)
    for start in range(0, stop, batch_size):
        yield frames[order[start : start + batch_size]]
