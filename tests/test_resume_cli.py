"""--resume never rewrites a run: its saved config is the config, an override that differs from
it is refused (naming the keys), and flags and overrides come in any order."""

from __future__ import annotations

import hashlib
from pathlib import Path

from cli import run_script
from synthetic import demo_frames

from rl_bridge.data import write_dataset


def _hashes(run: Path) -> dict[str, str]:
    return {
        str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(run.rglob("*"))
        if p.is_file()
    }


def test_resume_refuses_changed_overrides_and_keeps_every_file(tmp_path):
    demos = write_dataset(tmp_path / "demos", demo_frames(), {})
    run = tmp_path / "run"
    args = ["--config", "configs/tiny/pretrain.yaml", f"data={demos}", f"out={run}"]
    run_script("pretrain_il.py", *args, "optim.epochs=1")
    before = _hashes(run)

    changed = run_script("pretrain_il.py", *args, "--resume", "optim.lr=1.0", "seed=3", ok=False)
    assert changed.returncode == 2, changed.stderr[-2000:]
    lines = changed.stderr.strip().splitlines()
    assert len(lines) == 1 and "optim.lr (saved" in lines[0] and "seed (saved 0" in lines[0]
    assert _hashes(run) == before

    # the saved values again, the flag first: accepted, and the finished run is left as it was
    same = run_script("pretrain_il.py", "--resume", *args, "optim.epochs=1")
    assert "best checkpoint" in same.stdout
    assert _hashes(run)["config.yaml"] == before["config.yaml"]
