"""Pretrain the bridge planner by imitation of the expert's demonstrations (paper Alg. 1).

python scripts/pretrain_il.py --config configs/pretrain.yaml data=runs/demos out=runs/pretrain
python scripts/pretrain_il.py --config configs/pretrain.yaml out=runs/pretrain --resume
"""

from __future__ import annotations

from rl_bridge.config import load_run_config, make_parser, run_cli
from rl_bridge.train.pretrain import PretrainConfig, pretrain


def main() -> None:
    parser = make_parser(PretrainConfig, __doc__.splitlines()[0], "configs/pretrain.yaml")
    parser.add_argument(
        "--resume", action="store_true", help="continue from out/checkpoints/last.pt"
    )
    args = parser.parse_intermixed_args()
    cfg = load_run_config(PretrainConfig, args.config, args.overrides, args.resume)
    best = pretrain(cfg, resume=args.resume)
    print(f"best checkpoint: {best}")


if __name__ == "__main__":
    run_cli(main)
