"""The house rules that keep the code readable, checked on every source file: functions of at
most 60 lines, modules of at most 400, and the two layering rules of DESIGN.md (``envs`` never
imports ``rl_bridge``; ``rl_bridge/bridge`` is pure maths, torch and the standard library only)."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(p for d in ("rl_bridge", "envs", "scripts") for p in (ROOT / d).rglob("*.py"))
MAX_FUNCTION_LINES = 60
MAX_MODULE_LINES = 400


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def _imported(tree: ast.Module) -> set[str]:
    """Top-level package names a module imports (relative imports: none in this house)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_the_sources_are_found():
    assert len(SOURCES) > 50


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_functions_and_modules_stay_short(path: Path):
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_MODULE_LINES, f"{lines} lines: split the module by job"
    long = [
        f"{node.name} ({node.end_lineno - node.lineno + 1} lines, line {node.lineno})"
        for node in ast.walk(_tree(path))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {', '.join(long)}"


def test_envs_never_import_rl_bridge():
    offenders = [
        str(p.relative_to(ROOT))
        for p in SOURCES
        if p.is_relative_to(ROOT / "envs") and "rl_bridge" in _imported(_tree(p))
    ]
    assert not offenders


def test_the_bridge_is_pure_maths():
    allowed = {"torch", "rl_bridge", "__future__", *sys.stdlib_module_names}
    for path in (ROOT / "rl_bridge" / "bridge").rglob("*.py"):
        tree = _tree(path)
        assert _imported(tree) <= allowed, f"{path.name}: {_imported(tree) - allowed}"
        inner = {
            node.module
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("rl_")
        }
        assert all(m.startswith("rl_bridge.bridge") for m in inner), f"{path.name}: {inner}"
