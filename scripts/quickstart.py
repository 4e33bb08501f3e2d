"""The whole pipeline in one run directory: collect, pretrain, fine-tune, evaluate.

    python scripts/quickstart.py --config configs/quickstart.yaml out=runs/quickstart
Re-running the same command skips finished stages and resumes an interrupted one.
"""

from __future__ import annotations

from rl_bridge.config import load_config, make_parser, run_cli
from rl_bridge.pipeline import PipelineConfig, run_pipeline


def main() -> None:
    parser = make_parser(PipelineConfig, __doc__.splitlines()[0], "configs/quickstart.yaml")
    args = parser.parse_intermixed_args()
    run_pipeline(load_config(PipelineConfig, args.config, args.overrides))


if __name__ == "__main__":
    run_cli(main)
