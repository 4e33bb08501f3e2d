"""The docs' result tables are the sweep report's over the ledgers in git (rl_bridge/sweep/
tables.py): a record added, removed or gone stale without the table rewritten fails here, as
``python scripts/report.py --tables FILE`` does."""

from __future__ import annotations

from pathlib import Path

import pytest

from rl_bridge.sweep.tables import MARKED, check_tables

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MARKED_DOCS = [doc for doc in DOCS if MARKED.search(doc.read_text())]


def test_the_results_page_holds_ledger_tables():
    assert ROOT / "docs" / "results.md" in MARKED_DOCS


@pytest.mark.parametrize("doc", MARKED_DOCS, ids=lambda p: p.name)
def test_every_marked_table_is_its_ledgers(doc, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert check_tables(doc) == ""
