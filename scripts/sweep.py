"""Run a sweep (variants x seeds, shared stages, resumable), then write its aggregate report.

    python scripts/sweep.py --config configs/sweeps/baselines.yaml
    python scripts/sweep.py --config configs/sweeps/tiny.yaml out=runs/sweeps/tiny

Re-running the same command skips finished runs and resumes an interrupted one. The report
(results.md, results.json, PNGs) goes to OUT/report; `scripts/report.py --sweep OUT` rewrites it
from whatever runs have finished.
"""

from __future__ import annotations

from rl_bridge.config import load_config, make_parser, run_cli
from rl_bridge.report.sweep import write_sweep_report
from rl_bridge.sweep import SweepConfig, run_sweep


def main() -> None:
    parser = make_parser(SweepConfig, __doc__.splitlines()[0])
    args = parser.parse_args()
    cfg = load_config(SweepConfig, args.config, args.overrides)
    run_sweep(cfg)
    print(f"report: {write_sweep_report(cfg.out)}")


if __name__ == "__main__":
    run_cli(main)
