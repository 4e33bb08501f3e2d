"""A sweep's runs as the plan lays them out: each (variant, seed) run and the stages it uses.
The bottom of the sweep package: every other module of it reads these."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rl_bridge.pipeline import PipelineConfig, PipelineEvalConfig


@dataclass(frozen=True)
class Stage:
    name: str
    key: str
    cfg: Any

    @property
    def out(self) -> Path:
        return Path(self.cfg.out)


@dataclass
class Run:
    variant: str
    seed: int
    directory: Path
    config: PipelineConfig
    stages: list[Stage]
    evals: dict[str, tuple[str, Path]]  # planner name -> (checkpoint, results JSON)
    eval_cfg: PipelineEvalConfig

    @property
    def label(self) -> str:
        return f"{self.variant} seed {self.seed}"
