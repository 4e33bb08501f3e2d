"""Result tables in the docs that are the sweep report's, checked against the ledger in git.

A table is marked in a Markdown file by two comments, which Markdown does not show:

    <!-- sweep-table configs/sweeps/baselines.yaml docs/ledger/baselines success_rate -->
    | planner | seeds | ... |
    <!-- /sweep-table -->

Its body must be the sweep report's summary table of that metric, with each seed's value
(``summary_table`` of rl_bridge/report/sweep.py), over the ledger's records. A mark ending in
``vs=VARIANT:PLANNER`` (``... success_rate vs=bridge:finetuned -->``) holds that planner's
paired differences from every other instead (rl_bridge/report/differences.py). The records are
restored into a scratch directory as ``sweep.py ledger=...`` restores them, so nothing runs;
a record whose keys no longer match the sweep's plan (a default changed since) counts as
missing, and so does a run with none. Paths are relative to where the command runs: the
repository's root.
"""

from __future__ import annotations

import difflib
import re
import tempfile
from pathlib import Path

from rl_bridge.config import load_config, save_config
from rl_bridge.errors import UserError
from rl_bridge.report.differences import difference_table
from rl_bridge.report.sweep import aggregate_runs, summary_table
from rl_bridge.report.sweep_runs import load_runs
from rl_bridge.sweep.local import restore_runs
from rl_bridge.sweep.plan import SweepConfig, plan_sweep

MARKED = re.compile(
    r"^<!-- sweep-table (?P<config>\S+) (?P<ledger>\S+) (?P<metric>\S+)(?: vs=(?P<vs>\S+))? -->\n"
    r"(?P<body>.*?)^<!-- /sweep-table -->$",
    re.MULTILINE | re.DOTALL,
)


def ledger_table(config: str, ledger: str, metric: str, vs: str | None = None) -> str:
    """The summary table of ``metric`` over the records of ``ledger`` that match ``config``;
    with ``vs`` ("VARIANT:PLANNER"), the table of that planner's paired differences instead."""
    with tempfile.TemporaryDirectory() as scratch:
        sweep = load_config(SweepConfig, Path(config), [f"out={scratch}", f"stages={scratch}/s"])
        save_config(sweep, Path(scratch))  # the report orders variants as the config does
        if not restore_runs(plan_sweep(sweep), Path(ledger)):
            raise UserError(f"{ledger}: no record matches a run of {config}")
        agg = aggregate_runs(load_runs(scratch))
        if vs is not None:
            return difference_table(agg, vs, metric)
        return summary_table(agg, metric, per_seed=True)


def _rendered(text: str) -> str:
    def table(match: re.Match) -> str:
        body = ledger_table(match["config"], match["ledger"], match["metric"], match["vs"])
        head = match.group(0).splitlines()[0]
        return f"{head}\n{body}\n<!-- /sweep-table -->"

    return MARKED.sub(table, text)


def check_tables(doc: Path) -> str:
    """A diff of every marked table of ``doc`` against the ledger's, "" when they all match."""
    text = doc.read_text()
    if not MARKED.search(text):
        raise UserError(f"{doc}: no marked table (<!-- sweep-table CONFIG LEDGER METRIC -->)")
    lines = difflib.unified_diff(
        text.splitlines(), _rendered(text).splitlines(), str(doc), "the ledger's", lineterm=""
    )
    return "\n".join(lines)


def write_tables(doc: Path) -> None:
    """Rewrite every marked table of ``doc`` from the ledger."""
    doc.write_text(_rendered(doc.read_text()))
