"""The plan of a sweep: its config, each run's pipeline config, and the stage keys (a hash of
a stage's config, paths and runtime options left out, of the definitions of the scenario
families it names, and of the stages upstream) that decide which stages runs share."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from rl_bridge.config import load_config, param, to_dict
from rl_bridge.dagger import final_checkpoint
from rl_bridge.errors import ConfigError
from rl_bridge.families import load_families
from rl_bridge.pipeline import (
    PipelineConfig,
    PipelineEvalConfig,
    check_stages,
    stage_configs,
    starts_from_imitation,
    training_stages,
)
from rl_bridge.policies import POLICIES
from rl_bridge.sweep.runs import Run, Stage
from rl_bridge.train.finetune import bc_checkpoint

# Keys that only say where a stage reads or writes, or where it runs (the Ray collector backend
# collects the local backend's batches; a GPU learner, or one whose thread count follows the
# machine's load, does the same maths up to rounding; pretraining's val_plan_frames changes a
# logged figure only): they never make two stages different, so a sweep begun here can be
# finished on a cluster or on a busy machine.
PATH_KEYS = ("out", "data", "init", "aggregate")
RUNTIME_KEYS = (
    "device",
    "collector.backend",
    "collector.ray",
    "adapt_threads",
    "val_plan_frames",
    "eval.background",
)
SEEDED_STAGES = ("collect", "pretrain", "dagger", "finetune")
# Options added after sweeps had begun (the ablations' planner variants, the evaluation's anchor
# rank, pretraining's ego-motion swap): at these values, which are what a stage run before the
# option existed did, they are left out of a key, so those stages and evaluations keep their keys
# and a sweep begun then can be finished now.
ADDED_DEFAULTS = {
    "planner.plan_space": "geometric",
    "planner.generator": "bridge",
    "planner.truncate_t": 0.05,
    "planner.stop_anchors": 0,
    "planner.stop_speed": 2.0,
    "anchor_rank": 1,
    "ego_motion_swap": 0.0,
    "reactions": False,
}


@dataclass
class SweepRayConfig:
    address: str | None = param(
        None,
        "null: run the jobs one after the other here; local: as Ray tasks on a Ray started on "
        "this machine; auto, HOST:PORT or ray://HOST:PORT: on a running Ray cluster",
    )


@dataclass
class SweepConfig:
    out: str = param("runs/sweeps/sweep", "sweep directory (runs/ and stages/ inside)")
    pipeline: str | None = param(None, "pipeline YAML every run starts from (null: defaults)")
    overrides: list[str] = param([], "dotted overrides applied to every run (key=value)")
    variants: dict[str, list[str]] = param(
        {}, "variant name -> its dotted overrides (key=value); variants={...} adds to the file's"
    )
    seeds: list[int] = param([0, 1, 2], "seeds; each variant runs once per seed")
    stages: str | None = param(
        None, "where stages live (null: OUT/stages); another sweep's, to share its stages"
    )
    imitation_only: list[str] = param(
        [],
        "variants whose runs end with imitation: no fine-tuning, the imitation planner evaluated",
    )
    only: list[str] = param(
        [],
        "variants to run (or restore) now, the others left as they are ([]: every variant); "
        "a run's stages and keys are the same either way",
    )
    eval: PipelineEvalConfig = field(
        default_factory=lambda: PipelineEvalConfig(episodes=200),
        metadata={
            "help": "evaluation of every run; a variant's own eval.anchor_rank (other than 1) "
            "replaces anchor_rank for its runs"
        },
    )
    ray: SweepRayConfig = field(default_factory=SweepRayConfig)
    ledger: str | None = param(
        None,
        "directory of small per-run result records (rl_bridge/sweep/ledger.py), e.g. in git: a "
        "finished run is recorded there, and a run whose record matches its keys is restored "
        "from it instead of run (null: none; not with ray.address)",
    )
    dry_run: bool = param(
        False,
        "list each run as the sweep would find it (in the ledger, finished here, or the stages "
        "left to run), run nothing and write nothing",
    )


def digest(*parts: Any) -> str:
    """12 hex digits of sha256 over the parts' JSON: stage keys, and the ledger's draw files."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _drop(content: dict, key: str, only_if: Any = None) -> None:
    """Remove a dotted key from a nested dict (with ``only_if``: only when it holds that)."""
    *parents, leaf = key.split(".")
    for part in parents:
        content = content.get(part, {})
    if only_if is None or content.get(leaf, only_if) == only_if:
        content.pop(leaf, None)


def _with_definitions(content: Any) -> Any:
    """Each ``families`` list of names or paths -> the families' definitions, so an edited
    scenario YAML (or a changed built-in one) makes the stages that read it new stages."""
    if not isinstance(content, dict):
        return content
    return {
        k: [asdict(s) for s in load_families(v, k)] if k == "families" else _with_definitions(v)
        for k, v in content.items()
    }


def _content(cfg: Any) -> dict:
    content = to_dict(cfg)
    for key, default in ADDED_DEFAULTS.items():
        _drop(content, key, default)
    return _with_definitions(content)


def _stage_key(cfg: Any, upstream: str) -> str:
    content = {k: v for k, v in _content(cfg).items() if k not in PATH_KEYS}
    for key in RUNTIME_KEYS:
        _drop(content, key)
    return digest(content, upstream)


def run_config(cfg: SweepConfig, variant: str, seed: int) -> PipelineConfig:
    """The pipeline config of one run: base <- sweep overrides <- variant <- seed."""
    seeds = [f"{stage}.seed={seed}" for stage in SEEDED_STAGES]
    try:
        return load_config(
            PipelineConfig, cfg.pipeline, [*cfg.overrides, *cfg.variants[variant], *seeds]
        )
    except ConfigError as exc:
        raise ConfigError(f"variant {variant!r}: {exc}") from None


def plan_run(cfg: SweepConfig, variant: str, seed: int) -> Run:
    """Where each stage of a run lives: a directory per distinct stage config."""
    pipe = run_config(cfg, variant, seed)
    root = Path(cfg.out)
    store = Path(cfg.stages) if cfg.stages else root / "stages"
    collect = pipe.collect
    k_collect = _stage_key(collect, "")
    collect = replace(collect, out=str(store / "collect" / k_collect))
    pre = pipe.pretrain
    k_pre = _stage_key(pre, k_collect)
    pre = replace(pre, data=collect.out, out=str(store / "pretrain" / k_pre))
    imitation, k_imitation = Path(pre.out) / "checkpoints" / "best.pt", k_pre
    agg = pipe.dagger
    if agg.rounds:
        k_imitation = _stage_key(agg, k_pre)
        agg = replace(
            agg,
            data=collect.out,
            init=str(imitation),
            out=str(store / "dagger" / k_imitation),
        )
        imitation = final_checkpoint(agg.out)
    ft = pipe.finetune
    if not starts_from_imitation(ft):  # a Gaussian baseline: the demonstrations only
        imitation, k_imitation = None, k_collect
    k_ft = _stage_key(ft, k_imitation)
    init = None if imitation is None else str(imitation)
    ft = replace(ft, init=init, data=collect.out, out=str(store / "finetune" / k_ft))
    keys = {"collect": k_collect, "pretrain": k_pre, "dagger": k_imitation, "finetune": k_ft}
    stages = [
        Stage(name, keys[name], stage_cfg)
        for name, stage_cfg in training_stages(pipe, (collect, pre, agg, ft))
    ]
    rank = pipe.eval.anchor_rank
    eval_cfg = cfg.eval if rank == 1 else replace(cfg.eval, anchor_rank=rank)
    k_eval = digest(_content(eval_cfg))
    finetuned = Path(ft.out) / "checkpoints" / "best.pt"
    evals = {
        "pretrained": (str(imitation), store / "eval" / f"{k_imitation}-{k_eval}.json"),
        "finetuned": (str(finetuned), store / "eval" / f"{k_ft}-{k_eval}.json"),
    }
    if imitation is None:
        del evals["pretrained"]
    if POLICIES[ft.policy].clones_first(ft):  # its cloned start, evaluated as its own planner
        evals["bc"] = (str(bc_checkpoint(ft.out)), store / "eval" / f"{k_ft}-bc-{k_eval}.json")
    if variant in cfg.imitation_only:
        stages = [s for s in stages if s.name != "finetune"]
        del evals["finetuned"]
    directory = root / "runs" / variant / f"seed_{seed}"
    return Run(variant, seed, directory, pipe, stages, evals, eval_cfg)


def plan_sweep(cfg: SweepConfig) -> list[Run]:
    """Every run of the sweep, variants in the config's order, then seeds; checks the config."""
    if not cfg.variants:
        raise ConfigError("config key 'variants': name at least one variant")
    if not cfg.seeds or len(set(cfg.seeds)) != len(cfg.seeds):
        raise ConfigError(f"config key 'seeds': need distinct seeds, got {cfg.seeds}")
    bad = [v for v in cfg.variants if not v or "/" in v or v.startswith(".")]
    if bad:
        raise ConfigError(f"config key 'variants': {bad} cannot name a directory")
    for key in ("imitation_only", "only"):
        unknown = [v for v in getattr(cfg, key) if v not in cfg.variants]
        if unknown:
            raise ConfigError(
                f"config key {key!r}: {unknown} are not variants; allowed: "
                f"{', '.join(cfg.variants)}"
            )
    load_families(cfg.eval.families, "eval.families")
    chosen = [v for v in cfg.variants if not cfg.only or v in cfg.only]
    runs = [plan_run(cfg, v, s) for v in chosen for s in cfg.seeds]
    for run in runs:  # every stage of every run, before the first stage of any
        try:
            check_stages(stage_configs(run.config), finetune=run.variant not in cfg.imitation_only)
        except ConfigError as exc:
            raise ConfigError(f"variant {run.variant!r}: {exc}") from None
    return runs
