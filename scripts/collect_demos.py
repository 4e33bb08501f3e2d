"""Collect expert demonstrations in the in-distribution families, filtered, as a dataset.

python scripts/collect_demos.py --config configs/collect.yaml out=runs/demos episodes=200
"""

from __future__ import annotations

from rl_bridge.collect import CollectConfig, collect_demos
from rl_bridge.config import load_config, make_parser, run_cli


def main() -> None:
    parser = make_parser(CollectConfig, __doc__.splitlines()[0], "configs/collect.yaml")
    args = parser.parse_intermixed_args()
    cfg = load_config(CollectConfig, args.config, args.overrides)
    print(f"dataset: {collect_demos(cfg)}")


if __name__ == "__main__":
    run_cli(main)
