"""The package imports and every script explains itself with --help."""

from __future__ import annotations

import importlib
import runpy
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
def test_script_help(script, monkeypatch, capsys):
    """``python scripts/X.py --help``, run as ``__main__`` in this process: a process of its own
    paid 7-13 s of imports a script (the scripts themselves run as processes elsewhere:
    test_pipeline, test_resume_cli, test_reliability)."""
    monkeypatch.setattr(sys, "argv", [str(script), "--help"])
    with pytest.raises(SystemExit) as exited:
        runpy.run_path(str(script), run_name="__main__")
    assert exited.value.code == 0
    assert "usage:" in capsys.readouterr().out
