"""The package imports and every script explains itself with --help."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "scripts").glob("*.py"))


@pytest.mark.parametrize(
    "module", ["rl_bridge", "rl_bridge.config", "rl_bridge.checkpoint", "envs"]
)
def test_imports(module):
    importlib.import_module(module)


def test_there_are_scripts():
    assert SCRIPTS, "scripts/ holds the user's entry points"


@pytest.mark.parametrize("script", SCRIPTS, ids=[s.name for s in SCRIPTS])
def test_script_help(script):
    result = subprocess.run(
        [sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert "usage:" in result.stdout
