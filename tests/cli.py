"""Running the project's scripts as a user would, from the repository root."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_script(script: str, *args: str, ok: bool = True) -> subprocess.CompletedProcess:
    """``python scripts/<script> args...``; with ``ok`` it must exit 0 (stderr shown if not)."""
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / script), *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    if ok:
        assert result.returncode == 0, result.stderr[-3000:]
    return result
