"""Checkpoints: round trip, RNG restore, atomic writes under SIGKILL, refusal of pickled code."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from rl_bridge.checkpoint import (
    FORMAT_VERSION,
    Checkpoint,
    capture_rng,
    load_checkpoint,
    restore_rng,
    save_checkpoint,
)
from rl_bridge.errors import CheckpointError


def _ckpt(step: int = 3) -> Checkpoint:
    model = torch.nn.Linear(4, 2)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    model(torch.randn(5, 4)).sum().backward()
    opt.step()
    return Checkpoint(
        kind="pretrain",
        model=model.state_dict(),
        optimizer=opt.state_dict(),
        counters={"step": step, "epoch": 1},
        rng=capture_rng(),
        config={"optim": {"lr": 1e-3}, "out": "runs/x"},
        extra={"note": "test"},
    )


def test_round_trip_keeps_everything(tmp_path):
    ckpt = _ckpt()
    save_checkpoint(tmp_path / "last.pt", ckpt)
    back = load_checkpoint(tmp_path / "last.pt", kind="pretrain")
    assert back.counters == ckpt.counters
    assert back.config == ckpt.config
    assert back.extra == ckpt.extra
    for k, v in ckpt.model.items():
        assert torch.equal(back.model[k], v)
    opt_state = back.optimizer["state"][0]
    assert torch.equal(opt_state["exp_avg"], ckpt.optimizer["state"][0]["exp_avg"])


def test_rng_states_restore_the_same_draws(tmp_path):
    save_checkpoint(tmp_path / "c.pt", _ckpt())
    draws = (torch.rand(3), np.random.rand(3), random.random())
    restore_rng(load_checkpoint(tmp_path / "c.pt").rng)
    again = (torch.rand(3), np.random.rand(3), random.random())
    torch.testing.assert_close(draws[0], again[0], rtol=0, atol=0)
    np.testing.assert_array_equal(draws[1], again[1])
    assert draws[2] == again[2]


def test_missing_truncated_and_foreign_files_are_named(tmp_path):
    with pytest.raises(CheckpointError, match=r"nope\.pt does not exist"):
        load_checkpoint(tmp_path / "nope.pt")
    good = save_checkpoint(tmp_path / "good.pt", _ckpt())
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(CheckpointError, match=r"cut\.pt is truncated or corrupt"):
        load_checkpoint(cut)
    for name, content in [
        ("garbage.pt", b"not a checkpoint at all"),
        ("random.pt", np.random.default_rng(0).bytes(4096)),  # once: IndexError from unpickling
        ("text.pt", b'{"model": {}, "kind": "pretrain"}'),  # once: "carries pickled code"
        ("empty.pt", b""),
    ]:
        (tmp_path / name).write_bytes(content)
        with pytest.raises(
            CheckpointError, match=rf"{name[:-3]}\.pt is not an rl-bridge checkpoint"
        ):
            load_checkpoint(tmp_path / name)
    damaged = bytearray(good.read_bytes())
    damaged[200:4000] = np.random.default_rng(1).bytes(3800)  # a zip archive with a broken inside
    (tmp_path / "damaged.pt").write_bytes(bytes(damaged))
    with pytest.raises(CheckpointError, match=r"damaged\.pt is truncated or corrupt"):
        load_checkpoint(tmp_path / "damaged.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    with pytest.raises(CheckpointError, match="not an rl-bridge checkpoint"):
        load_checkpoint(foreign)
    with pytest.raises(CheckpointError, match="expected 'finetune'"):
        load_checkpoint(good, kind="finetune")


def test_other_format_version_is_refused(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", _ckpt())
    payload = torch.load(path, weights_only=True)
    payload["format_version"] = FORMAT_VERSION + 1
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=f"format version {FORMAT_VERSION + 1}"):
        load_checkpoint(path)


class _Payload:
    """Unpickling this runs a shell command: what a malicious checkpoint would carry."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_crafted_pickle_is_refused_and_never_executed(tmp_path):
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.pt"
    torch.save(
        {
            "format_version": FORMAT_VERSION,
            "kind": "pretrain",
            "model": {"w": _Payload(marker)},
            "counters": {},
            "config": {},
        },
        evil,
    )
    with pytest.raises(CheckpointError, match="refused"):
        load_checkpoint(evil)
    assert not marker.exists()


_WRITER = textwrap.dedent(
    """
    import io, sys, time
    from pathlib import Path
    import torch
    from rl_bridge.checkpoint import Checkpoint, save_checkpoint

    target, mode = Path(sys.argv[1]), sys.argv[2]
    weights = {"w": torch.randn(2_000_000)}
    step = 0
    if mode == "stall":
        save_checkpoint(target, Checkpoint("pretrain", weights, {}, {"step": 1}))
        real_save = torch.save
        def half_save(obj, fh):
            buf = io.BytesIO()
            real_save(obj, buf)
            fh.write(buf.getvalue()[: len(buf.getvalue()) // 2])
            fh.flush()
            (target.parent / "writing").touch()
            time.sleep(60)
        torch.save = half_save
        save_checkpoint(target, Checkpoint("pretrain", weights, {}, {"step": 2}))
    else:
        while True:
            step += 1
            save_checkpoint(target, Checkpoint("pretrain", weights, {}, {"step": step}))
    """
)


def _spawn(target: Path, mode: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _WRITER, str(target), mode])


def test_kill_during_write_leaves_previous_checkpoint(tmp_path):
    target = tmp_path / "last.pt"
    proc = _spawn(target, "stall")
    deadline = time.monotonic() + 60
    while not (tmp_path / "writing").exists():
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert list(tmp_path.glob(".last.pt.*.tmp")), "the interrupted write left its temp file"
    assert load_checkpoint(target).counters["step"] == 1
    save_checkpoint(target, Checkpoint("pretrain", {}, {}, {"step": 3}))
    assert not list(tmp_path.glob(".last.pt.*.tmp")), "stale temp files are cleaned"


def test_random_kills_always_leave_a_loadable_file(tmp_path):
    target = tmp_path / "last.pt"
    rng = random.Random(0)
    for _ in range(3):
        proc = _spawn(target, "loop")
        deadline = time.monotonic() + 60
        while not target.exists():
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        time.sleep(rng.uniform(0.05, 0.6))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert load_checkpoint(target).counters["step"] >= 1


def test_a_checkpoint_of_another_observation_layout_is_refused(tmp_path):
    """A planner trained before the observation gained the vehicles' accelerations (11 x 8)."""
    from dataclasses import replace

    from synthetic import tiny_planner

    from rl_bridge.benchmark import write_random_init
    from rl_bridge.evaluate import CheckpointPlanner

    cfg = tiny_planner()
    old = write_random_init(tmp_path, replace(cfg, net=replace(cfg.net, n_features=8)))
    with pytest.raises(CheckpointError, match=r"reads observations of shape \(11, 8\)"):
        CheckpointPlanner(old)
