"""Fine-tune a pretrained bridge planner with PPO, keeping the imitation loss as a regulariser.

    python scripts/finetune_rl.py --config configs/finetune.yaml \\
        init=runs/pretrain/checkpoints/best.pt out=runs/finetune
    python scripts/finetune_rl.py --config configs/finetune.yaml out=runs/finetune --resume
"""

from __future__ import annotations

from rl_bridge.config import load_run_config, make_parser, run_cli
from rl_bridge.train.finetune import FinetuneConfig, finetune


def main() -> None:
    parser = make_parser(FinetuneConfig, __doc__.splitlines()[0], "configs/finetune.yaml")
    parser.add_argument(
        "--resume", action="store_true", help="continue from OUT/checkpoints/last.pt"
    )
    args = parser.parse_intermixed_args()
    cfg = load_run_config(FinetuneConfig, args.config, args.overrides, args.resume)
    print(f"best checkpoint: {finetune(cfg, resume=args.resume)}")


if __name__ == "__main__":
    run_cli(main)
