"""Improve the imitation planner by data aggregation: the expert relabels the planner's own states.

python scripts/dagger_il.py --config configs/dagger.yaml init=runs/pretrain/checkpoints/best.pt
python scripts/dagger_il.py --config configs/dagger.yaml --resume
"""

from __future__ import annotations

from rl_bridge.config import load_run_config, make_parser, run_cli
from rl_bridge.dagger import DaggerConfig, dagger


def main() -> None:
    parser = make_parser(DaggerConfig, __doc__.splitlines()[0], "configs/dagger.yaml")
    parser.add_argument("--resume", action="store_true", help="continue the run in out")
    args = parser.parse_intermixed_args()
    cfg = load_run_config(DaggerConfig, args.config, args.overrides, args.resume)
    best = dagger(cfg, resume=args.resume)
    print(f"aggregated planner: {best}")


if __name__ == "__main__":
    run_cli(main)
