"""Benchmarks, written as JSON sections into one file (merged with the sections already there).

python scripts/bench.py env --out bench.json        # env step: project vs stock observation
python scripts/bench.py planner --out bench.json    # plan latency and throughput
python scripts/bench.py evaluate --out bench.json   # closed-loop evaluation plans/s, every family
python scripts/bench.py pretrain --out bench.json   # update per planner variant, default epoch
python scripts/bench.py contention --out bench.json # pretraining, fine-tuning beside a busy core
python scripts/bench.py finetune --out bench.json   # collection vs learner seconds per iteration
python scripts/bench.py finetune --finetune-config my.yaml --out bench.json  # another recipe
python scripts/bench.py collect --backend ray --out bench.json  # Ray vs local collection
python scripts/bench.py --out bench.json            # every section
"""

from __future__ import annotations

import argparse
import functools
import json
from collections.abc import Callable
from pathlib import Path

from envs.benchmark import bench_env
from rl_bridge.benchmark import bench_collect, bench_finetune, bench_planner, bench_pretrain
from rl_bridge.benchmark_stages import bench_contention, bench_epoch, bench_evaluate


def bench_pretraining() -> dict[str, float]:
    """The imitation update per planner variant, then a whole epoch of the default config."""
    return {**bench_pretrain(), **bench_epoch()}


SECTIONS: dict[str, Callable[[], dict[str, float]]] = {
    "env": bench_env,
    "planner": bench_planner,
    "evaluate": bench_evaluate,
    "pretrain": bench_pretraining,
    "collect": bench_collect,
    "finetune": bench_finetune,
    "contention": bench_contention,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "sections", nargs="*", help=f"sections to run, of {', '.join(SECTIONS)} (default: all)"
    )
    parser.add_argument("--out", default="bench.json", help="JSON file to write or update")
    parser.add_argument(
        "--finetune-config",
        default="configs/finetune.yaml",
        help="fine-tuning config whose PPO iteration the finetune section times",
    )
    parser.add_argument(
        "--checkpoint",
        help="evaluate section: time this trained planner (default: random weights, whose "
        "early crashes make episodes shorter)",
    )
    parser.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="collect section: ray also times the Ray backend beside the local one (a ratio)",
    )
    args = parser.parse_args()
    unknown = sorted(set(args.sections) - set(SECTIONS))
    if unknown:
        parser.error(f"unknown section(s) {unknown}; choose from {', '.join(SECTIONS)}")
    SECTIONS["finetune"] = functools.partial(bench_finetune, args.finetune_config)
    SECTIONS["contention"] = functools.partial(bench_contention, args.finetune_config)
    SECTIONS["evaluate"] = functools.partial(bench_evaluate, checkpoint=args.checkpoint)
    SECTIONS["collect"] = functools.partial(bench_collect, backend=args.backend)
    out = Path(args.out)
    results = json.loads(out.read_text()) if out.is_file() else {}
    for name in args.sections or list(SECTIONS):
        print(f"bench {name} ...", flush=True)
        results[name] = SECTIONS[name]()
        print(json.dumps({name: results[name]}, indent=2), flush=True)
    out.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
