"""Evaluate a planner in closed loop on scenario families (evaluation seeds, deterministic).

    python scripts/evaluate.py --policy expert --scenarios clear,oncoming --episodes 200 \\
        --out runs/eval/expert.json
    python scripts/evaluate.py --checkpoint runs/pretrain/checkpoints/best.pt --video runs/gifs
    python scripts/evaluate.py --checkpoint runs/pretrain/checkpoints/best.pt --anchors
    python scripts/evaluate.py --checkpoint runs/pretrain/checkpoints/best.pt --speeds

With --out FILE.json a report is written to FILE_report/ next to the JSON: report.md with the
table, success and learning-curve PNGs, and a GIF of the planner (beside the pretrained one it was
fine-tuned from) on one seed of oncoming, or of the first family when oncoming is not evaluated.
--report DIR puts it elsewhere (also without --out), --no-report skips it. scripts/report.py
combines several results into one report.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from collections.abc import Callable
from pathlib import Path

from envs import FAMILIES
from envs.baselines import PLANNERS
from envs.metrics import markdown_table
from envs.rollout import evaluate
from envs.seeds import SEED_RANGES
from rl_bridge.config import run_cli
from rl_bridge.errors import ConfigError
from rl_bridge.evaluate import (
    CheckpointPlanner,
    check_anchor_rank,
    describe_anchors,
    load_actor,
)
from rl_bridge.families import load_families
from rl_bridge.outputs import new_dir, new_file
from rl_bridge.report import EvalResult, evaluation_report, result_payload
from rl_bridge.speeds import expert_scenes, reachable_speeds


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--policy", choices=sorted(PLANNERS), help="a rule-based planner")
    who.add_argument("--checkpoint", help="a pretraining or fine-tuning checkpoint")
    parser.add_argument(
        "--scenarios",
        default=",".join(FAMILIES),
        help=f"comma list of families ({', '.join(FAMILIES)}) or scenario YAML paths",
    )
    parser.add_argument(
        "--anchors",
        action="store_true",
        help="print the checkpoint's anchors (target speed range, each one's speed and offset)",
    )
    parser.add_argument(
        "--speeds",
        action="store_true",
        help="print the target speeds the checkpoint's deterministic plans reach over fixed "
        "expert-driven scenes (stop-and-go, clear, parked), beside the expert's",
    )
    parser.add_argument("--episodes", type=int, default=200, help="episodes per family")
    parser.add_argument("--seed-offset", type=int, default=0, help="offset into the eval seeds")
    parser.add_argument(
        "--anchor-rank",
        type=int,
        default=1,
        help="plan with the classifier's n-th most likely anchor (1: argmax; paper App.: 2, 3, 4)",
    )
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--out", help="write the results JSON here (a new file)")
    parser.add_argument("--video", help="write one GIF per family into this (new) directory")
    report = parser.add_mutually_exclusive_group()
    report.add_argument(
        "--report", help="write the report into this directory (default with --out: FILE_report/)"
    )
    report.add_argument("--no-report", action="store_true", help="write no report")
    return parser


def _check_numbers(args: argparse.Namespace) -> None:
    if args.episodes < 1 or args.workers < 1:
        raise ConfigError("--episodes and --workers must be >= 1")
    n = len(SEED_RANGES["eval"])
    if not 0 <= args.seed_offset <= n - args.episodes:
        raise ConfigError(
            f"--seed-offset: {args.seed_offset} with {args.episodes} episodes leaves the "
            f"{n} evaluation seeds; allowed 0..{n - args.episodes}"
        )


def _outputs(args: argparse.Namespace) -> tuple[Path | None, Path | None]:
    """The results file and report directory, checked before any episode runs."""
    out = new_file(args.out, "--out") if args.out else None
    report = None
    if not args.no_report:
        report = args.report or (out.with_name(f"{out.stem}_report") if out else None)
        report = (
            new_dir(report, "--report" if args.report else "--out's report") if report else None
        )
    if args.video:
        new_dir(args.video, "--video")
    return out, report


def _planner(args: argparse.Namespace) -> tuple[Callable, str]:
    """The planner factory the workers build, and its name in the results."""
    if args.checkpoint:
        # fail here, clearly, rather than inside a worker
        check_anchor_rank(load_actor(args.checkpoint), args.anchor_rank, args.checkpoint)
        name = args.checkpoint
        if args.anchor_rank != 1:
            name += f" (anchor rank {args.anchor_rank})"
        return functools.partial(CheckpointPlanner, args.checkpoint, args.anchor_rank), name
    if args.anchor_rank != 1:
        raise ConfigError("--anchor-rank: a rule-based planner has no anchors")
    return PLANNERS[args.policy], args.policy


def main() -> None:
    args = _parser().parse_args()
    if args.anchors or args.speeds:
        if not args.checkpoint:
            raise ConfigError(f"--{'anchors' if args.anchors else 'speeds'} needs --checkpoint")
        if args.anchors:
            print(describe_anchors(load_actor(args.checkpoint), args.checkpoint))
        else:
            print(reachable_speeds(CheckpointPlanner(args.checkpoint), expert_scenes()).describe())
        return
    families = [f for f in args.scenarios.split(",") if f]
    names = [s.name for s in load_families(families, "--scenarios")]
    _check_numbers(args)
    out, report_dir = _outputs(args)
    factory, name = _planner(args)
    start = time.monotonic()
    results = evaluate(
        factory,
        families,
        args.episodes,
        seed_offset=args.seed_offset,
        workers=args.workers,
        video_dir=args.video,
    )
    wall = time.monotonic() - start
    print(f"planner: {name} ({args.episodes} episodes per family, {wall:.0f} s)")
    print(markdown_table(results))
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        payload = result_payload(
            name, results, wall, seed_offset=args.seed_offset, anchor_rank=args.anchor_rank
        )
        out.write_text(json.dumps(payload, indent=2) + "\n")
    if report_dir is not None:
        gif_family = families[names.index("oncoming")] if "oncoming" in names else families[0]
        result = EvalResult(name, results, wall, out)
        print(f"report: {evaluation_report(result, report_dir, gif_family)}")


if __name__ == "__main__":
    run_cli(main)
