"""Run a sweep (variants x seeds, shared stages, resumable), then write its aggregate report.

    python scripts/sweep.py --config configs/sweeps/baselines.yaml
    python scripts/sweep.py --config configs/sweeps/tiny.yaml out=runs/sweeps/tiny
    python scripts/sweep.py --config configs/sweeps/baselines.yaml --ray auto   # on a Ray cluster

Re-running the same command skips finished runs and resumes an interrupted one. The report
(results.md, results.json, PNGs) goes to OUT/report; `scripts/report.py --sweep OUT` rewrites it
from whatever runs have finished. `dry_run=true` lists what each run needs and runs nothing:
with `ledger=docs/ledger/NAME`, whether the ledger in git holds the whole sweep.
"""

from __future__ import annotations

from rl_bridge.config import load_config, make_parser, run_cli
from rl_bridge.report.sweep import write_sweep_report
from rl_bridge.sweep import SweepConfig, run_sweep
from rl_bridge.sweep.local import sweep_status


def main() -> None:
    parser = make_parser(SweepConfig, __doc__.splitlines()[0])
    parser.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="run the jobs as Ray tasks (the same as ray.address=ADDRESS): local starts a Ray "
        "here; auto, HOST:PORT or ray://HOST:PORT joins a running cluster",
    )
    args = parser.parse_intermixed_args()
    overrides = [*args.overrides, *([f"ray.address={args.ray}"] if args.ray else [])]
    cfg = load_config(SweepConfig, args.config, overrides)
    if cfg.dry_run:
        print("\n".join(sweep_status(cfg)))
        return
    if cfg.ray.address is None:
        run_sweep(cfg)
    else:
        from rl_bridge.sweep.ray_jobs import run_sweep_ray

        run_sweep_ray(cfg, cfg.ray.address)
    print(f"report: {write_sweep_report(cfg.out)}")


if __name__ == "__main__":
    run_cli(main)
