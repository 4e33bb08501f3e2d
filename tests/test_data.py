"""The paper's frame filter and the demonstration dataset's on-disk contract."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from synthetic import demo_frames

from rl_bridge.data import DemoDataset, changed_frames, filter_frames, minibatches, write_dataset
from rl_bridge.errors import DatasetError


def _straight(speed: float, lateral: float = 0.0) -> np.ndarray:
    xs = np.arange(1, 11) * 5.0
    path = np.stack([xs, np.full(10, lateral)], axis=1)
    return np.concatenate([path.ravel(), [speed]]).astype(np.float32)


def test_changed_frames_uses_speed_and_waypoint_bearing():
    plans = np.stack(
        [
            _straight(10.0),
            _straight(10.05),  # speed +0.05 m/s: unchanged
            _straight(10.2),  # speed +0.15 m/s: changed
            _straight(10.2, lateral=0.02),  # bearing of the 5 m point moves ~0.23 deg: unchanged
            _straight(10.2, lateral=0.1),  # ~0.92 deg at 5 m: changed
        ]
    )
    np.testing.assert_array_equal(changed_frames(plans), [True, False, True, False, True])


def test_filter_keeps_changed_frames_and_about_the_given_share_of_the_rest():
    plans = np.repeat(_straight(10.0)[None], 20_000, axis=0)
    plans[::10, -1] += 1.0  # a 1 m/s blip every 10th frame: it and the frame after it change
    mask, stats = filter_frames(plans, np.random.default_rng(0), keep_fraction=0.14)
    assert mask[::10].all() and mask[1::10].all()
    assert stats.kept_changed == 4_000
    rest = ~changed_frames(plans)
    assert stats.frames == 20_000
    assert stats.kept == mask.sum()
    assert mask[rest].mean() == pytest.approx(0.14, abs=0.01)


def test_round_trip_and_split_by_whole_episodes(tmp_path):
    frames = demo_frames(40)
    write_dataset(tmp_path / "d", frames, {"families": ["clear"]})
    ds = DemoDataset.load(tmp_path / "d")
    assert torch.equal(ds.frames["expert_plan"], frames["expert_plan"])
    train, val = ds.split(0.2, seed=0)
    assert set(train["episode"].tolist()).isdisjoint(val["episode"].tolist())
    assert train.batch_size[0] + val.batch_size[0] == 40
    assert ds.split(0.2, seed=0)[1]["episode"].tolist() == val["episode"].tolist()
    seen = torch.cat([b["step"] for b in minibatches(train, 7, torch.Generator())])
    assert seen.numel() == train.batch_size[0]


def test_missing_empty_corrupt_and_mismatched_datasets(tmp_path):
    with pytest.raises(DatasetError, match="does not exist"):
        DemoDataset.load(tmp_path / "nope")
    (tmp_path / "half").mkdir()
    with pytest.raises(DatasetError, match=r"no meta\.json"):
        DemoDataset.load(tmp_path / "half")
    write_dataset(tmp_path / "d", demo_frames(40), {})
    with pytest.raises(DatasetError, match="already holds a dataset"):
        write_dataset(tmp_path / "d", demo_frames(40), {})
    ds = DemoDataset.load(tmp_path / "d")
    with pytest.raises(DatasetError, match="does not match"):
        ds.check_layout((11, 8), 21)
    meta = json.loads((tmp_path / "d" / "meta.json").read_text())
    (tmp_path / "d" / "meta.json").write_text(json.dumps({**meta, "frames": 41}))
    with pytest.raises(DatasetError, match="truncated or was modified"):
        DemoDataset.load(tmp_path / "d")
    (tmp_path / "d" / "meta.json").write_text("{not json")
    with pytest.raises(DatasetError, match="corrupt"):
        DemoDataset.load(tmp_path / "d")
    write_dataset(tmp_path / "empty", demo_frames(0), {})
    with pytest.raises(DatasetError, match="empty"):
        DemoDataset.load(tmp_path / "empty")
