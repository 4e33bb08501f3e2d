"""The house rules that keep the code readable, checked on every source file: functions of at
most 60 lines, modules of at most 400, and ``rl_bridge/bridge`` as pure maths (torch and the
standard library only). The layers, ``envs`` never importing ``rl_bridge`` and the absence of
import circles are import-linter's contracts (pyproject.toml, ``make lint``)."""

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
    """Every module a module imports, by its full name (relative imports: none in this house)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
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


def test_the_bridge_is_pure_maths():
    def allowed(name: str) -> bool:
        top = name.split(".")[0]
        return (
            top in ("torch", "__future__")
            or top in sys.stdlib_module_names
            or (name == "rl_bridge.bridge" or name.startswith("rl_bridge.bridge."))
        )

    for path in (ROOT / "rl_bridge" / "bridge").rglob("*.py"):
        imported = _imported(_tree(path))
        assert all(map(allowed, imported)), (
            f"{path.name}: {sorted(n for n in imported if not allowed(n))}"
        )
