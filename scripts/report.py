"""Write an evaluation report (report.md + PNGs + an episode GIF) from results and run directories.

    python scripts/report.py --results runs/x/eval/*.json \\
        --runs runs/x/pretrain runs/x/finetune --out runs/x/report

Tables come from the results JSONs (scripts/evaluate.py --out), learning curves from each run's
tensorboard/ directory, and the GIF replays the evaluated planners (or --gif's) on one evaluation
seed of --gif-family with their plans drawn: by default the first of --gif-search seeds on which
their outcomes differ. ``--sweep DIR`` instead aggregates a sweep's finished runs (means over
seeds with 95 % intervals, per-seed values, cost, curves with bands; rl_bridge/report/sweep.py).
``--tables FILE`` checks the sweep tables marked in a Markdown file against the ledgers they
name (rl_bridge/sweep/tables.py), run from the repository's root; ``--write`` rewrites them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from envs import FAMILIES
from envs.seeds import SEED_RANGES
from rl_bridge.config import run_cli
from rl_bridge.errors import ConfigError, UserError
from rl_bridge.families import load_families
from rl_bridge.outputs import new_dir
from rl_bridge.report import build_report, load_result
from rl_bridge.report.sweep import write_sweep_report
from rl_bridge.sweep.tables import check_tables, write_tables


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--results", nargs="+", help="results JSONs of scripts/evaluate.py --out")
    source.add_argument("--sweep", help="a sweep directory: aggregate its finished runs")
    source.add_argument(
        "--tables", nargs="+", type=Path, help="Markdown files whose marked tables to check"
    )
    parser.add_argument("--write", action="store_true", help="with --tables: rewrite them")
    parser.add_argument("--runs", nargs="*", default=[], help="run directories to draw curves of")
    parser.add_argument(
        "--out", help="report directory (created; default with --sweep: SWEEP/report)"
    )
    gif = parser.add_mutually_exclusive_group()
    gif.add_argument(
        "--gif",
        nargs="+",
        metavar="PLANNER",
        help="checkpoints or rule planners for the GIF (default: the evaluated planners)",
    )
    gif.add_argument("--no-gif", action="store_true", help="write no episode GIF")
    parser.add_argument(
        "--gif-family",
        default="oncoming",
        help=f"family of the GIF: {', '.join(FAMILIES)} or a scenario YAML path",
    )
    parser.add_argument("--gif-seed", type=int, help="evaluation seed of the GIF (default: search)")
    parser.add_argument(
        "--gif-search", type=int, default=10, help="evaluation seeds searched for the GIF's seed"
    )
    return parser


def main() -> None:
    args = _parser().parse_args()
    if args.tables:
        _tables(args.tables, args.write)
        return
    if args.out:
        new_dir(args.out, "--out")
    if args.sweep:
        print(f"report: {write_sweep_report(args.sweep, args.out)}")
        return
    if not args.out:
        raise ConfigError("--out: name the report directory")
    if args.gif_search < 1:
        raise ConfigError("--gif-search must be >= 1")
    seeds = SEED_RANGES["eval"]
    if args.gif_seed is not None and args.gif_seed not in seeds:
        raise ConfigError(
            f"--gif-seed: {args.gif_seed} is not an evaluation seed "
            f"({seeds.start}..{seeds.stop - 1})"
        )
    load_families([args.gif_family], "--gif-family")
    report = build_report(
        args.out,
        [load_result(p) for p in args.results],
        args.runs,
        [] if args.no_gif else args.gif,
        args.gif_family,
        args.gif_seed,
        args.gif_search,
    )
    print(f"report: {report}")


def _tables(docs: list[Path], write: bool) -> None:
    for doc in docs:
        if write:
            write_tables(doc)
            print(f"tables: {doc} rewritten from its ledgers")
            continue
        diff = check_tables(doc)
        if diff:
            print(diff)
            raise UserError(f"{doc}: its tables differ from the ledgers' (above); --write mends")
        print(f"tables: {doc} matches its ledgers")


if __name__ == "__main__":
    run_cli(main)
