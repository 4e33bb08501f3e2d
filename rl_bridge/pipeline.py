"""The whole user flow in one run directory: collect -> pretrain -> aggregate -> fine-tune ->
evaluate.

``out=RUN`` holds ``demos/``, ``pretrain/``, ``dagger/`` (when ``dagger.rounds`` > 0),
``finetune/``, ``eval/`` and ``report/``; the "pretrained" planner that fine-tuning starts from and
the report compares against is the aggregated one when there are rounds. Every
stage's paths are derived from ``out``; a stage whose output is complete is skipped and an
interrupted training stage resumes, so re-running the same command continues where it stopped.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

from envs import FAMILIES
from envs.baselines import expert_planner
from envs.metrics import markdown_table
from envs.rollout import evaluate
from rl_bridge.checkpoint import file_digest, finished
from rl_bridge.collect import CollectConfig, collect_demos, episode_seeds
from rl_bridge.config import param, save_config
from rl_bridge.dagger import DaggerConfig, check_families, dagger, final_checkpoint
from rl_bridge.errors import ConfigError
from rl_bridge.evaluate import CheckpointPlanner, check_anchor_rank, load_actor
from rl_bridge.families import load_families
from rl_bridge.policies import POLICIES
from rl_bridge.report import build_report, load_result, result_payload
from rl_bridge.train.finetune import FinetuneConfig, check_config, finetune
from rl_bridge.train.pretrain import PretrainConfig, pretrain


@dataclass
class PipelineEvalConfig:
    episodes: int = param(50, "evaluation episodes per family", ge=1)
    families: list[str] = param(list(FAMILIES), "families to evaluate (names or YAML paths)")
    workers: int = param(2, "evaluation worker processes", ge=1)
    anchor_rank: int = param(
        1,
        "plan with the classifier's n-th most likely anchor (1: argmax, the planner's own; the "
        "paper's sub-optimal-anchor study: 2, 3, 4)",
        ge=1,
    )


@dataclass
class PipelineConfig:
    out: str = param("runs/quickstart", "run directory of the whole pipeline")
    collect: CollectConfig = field(default_factory=CollectConfig)
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    # Off unless asked for: aggregation teaches the expert's aborts, which the paper's imitation
    # planner lacks (the paper's case study), so the default compares RL with offline imitation.
    dagger: DaggerConfig = field(default_factory=lambda: DaggerConfig(rounds=0))
    finetune: FinetuneConfig = field(default_factory=FinetuneConfig)
    eval: PipelineEvalConfig = field(default_factory=PipelineEvalConfig)
    gif_family: str = param(
        "abort", "family of the report's episode GIF (a name or a scenario YAML path)"
    )


def stage_configs(
    cfg: PipelineConfig,
) -> tuple[CollectConfig, PretrainConfig, DaggerConfig, FinetuneConfig]:
    """Each stage's config with its paths under ``cfg.out`` (the stages' own paths are ignored)."""
    run = Path(cfg.out)
    collect = replace(cfg.collect, out=str(run / "demos"))
    pre = replace(cfg.pretrain, data=collect.out, out=str(run / "pretrain"))
    agg = replace(
        cfg.dagger,
        data=collect.out,
        init=str(Path(pre.out) / "checkpoints" / "best.pt"),
        out=str(run / "dagger"),
    )
    imitation = final_checkpoint(agg.out) if agg.rounds else Path(agg.init)
    init = str(imitation) if starts_from_imitation(cfg.finetune) else None
    ft = replace(cfg.finetune, init=init, data=collect.out, out=str(run / "finetune"))
    return collect, pre, agg, ft


def starts_from_imitation(ft: FinetuneConfig) -> bool:
    """Whether fine-tuning starts from the imitation planner: a Gaussian baseline does not, so
    its pipeline collects demonstrations and fine-tunes, without pretraining or aggregation."""
    return POLICIES[ft.policy].starts_from_imitation


@contextmanager
def _under(stage: str) -> Iterator[None]:
    """A stage's ConfigError names its key from the top of the pipeline's config."""
    try:
        yield
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("config key '", f"config key '{stage}.", 1)) from None


def check_stages(
    stages: tuple[CollectConfig, PretrainConfig, DaggerConfig, FinetuneConfig],
    finetune: bool = True,
) -> None:
    """Every stage's config checked before the first stage runs: a fine-tuning family that is
    not allowed must not wait for hours of collection and pretraining to be refused."""
    collect, pre, agg, ft = stages
    with _under("collect"):
        load_families(collect.families, "families", roles=("demo",))
        episode_seeds(collect)
    with _under("pretrain"):
        pre.planner.check()
    if agg.rounds:
        with _under("dagger"):
            check_families(agg, collect.families)
    if finetune:
        with _under("finetune"):
            check_config(ft)


def evaluate_planner(spec: str, cfg: PipelineEvalConfig, path: Path) -> dict:
    """Evaluate one planner (``spec``: "expert" or a checkpoint) into ``path`` (a results JSON);
    an existing file is the finished evaluation, read back instead of run again."""
    if path.is_file():
        return json.loads(path.read_text())["results"]
    extra = {}
    if spec == "expert":
        factory = expert_planner
    else:
        extra["checkpoint_sha256"] = file_digest(spec)
        if cfg.anchor_rank != 1:  # refused here, clearly, rather than in every worker
            check_anchor_rank(load_actor(spec), cfg.anchor_rank, spec)
        factory = functools.partial(CheckpointPlanner, spec, cfg.anchor_rank)
    start = time.monotonic()
    results = evaluate(factory, cfg.families, cfg.episodes, workers=cfg.workers)
    write_json(path, result_payload(spec, results, time.monotonic() - start, **extra))
    return results


def write_json(path: Path, payload: object) -> None:
    """Write a JSON file atomically: an existing file is a finished one, never a half-written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=2) + "\n")
    tmp.replace(path)


def stage_done(
    name: str, cfg: CollectConfig | PretrainConfig | DaggerConfig | FinetuneConfig
) -> bool:
    """Whether a stage's output is complete (an interrupted one is resumed, not redone)."""
    if name == "collect":
        return (Path(cfg.out) / "meta.json").exists()
    if name == "pretrain":
        return finished(Path(cfg.out) / "checkpoints" / "last.pt", "epoch", cfg.optim.epochs)
    if name == "dagger":
        rounds = Path(cfg.out) / "rounds.json"
        return (
            final_checkpoint(cfg.out).exists()
            and rounds.exists()
            and len(json.loads(rounds.read_text())) == cfg.rounds
        )
    return finished(Path(cfg.out) / "checkpoints" / "last.pt", "frames", cfg.collector.total_frames)


def run_stage(
    name: str, cfg: CollectConfig | PretrainConfig | DaggerConfig | FinetuneConfig
) -> None:
    """Run a stage to completion, resuming its run directory if it was interrupted."""
    if stage_done(name, cfg):
        return
    last = Path(cfg.out) / "checkpoints" / "last.pt"
    if name == "collect":
        collect_demos(cfg)
    elif name == "pretrain":
        pretrain(cfg, resume=last.exists())
    elif name == "dagger":
        dagger(cfg, resume=True)  # finished rounds are skipped
    else:
        finetune(cfg, resume=last.exists())


def training_stages(
    cfg: PipelineConfig, stages: tuple
) -> list[tuple[str, CollectConfig | PretrainConfig | DaggerConfig | FinetuneConfig]]:
    """(name, config) of the stages to run, in order; aggregation only with rounds, and
    neither pretraining nor aggregation for a policy that does not start from imitation."""
    collect, pre, agg, ft = stages
    out = [("collect", collect)]
    if starts_from_imitation(ft):
        out.append(("pretrain", pre))
        if agg.rounds:
            out.append(("dagger", agg))
    return [*out, ("finetune", ft)]


def run_pipeline(cfg: PipelineConfig) -> dict[str, dict]:
    """Run or continue every stage; returns {planner: {family: metrics}} of the evaluation."""
    load_families(cfg.eval.families, "eval.families")
    load_families([cfg.gif_family], "gif_family")
    run = Path(cfg.out)
    stages = stage_configs(cfg)
    check_stages(stages)
    save_config(cfg, run)
    pre_cfg, ft_cfg = stages[1], stages[3]
    timings: dict[str, float] = {}

    def stage(name: str) -> float:
        timings[name] = time.monotonic()
        print(f"\n== {name} ==", flush=True)
        return timings[name]

    for name, stage_cfg in training_stages(cfg, stages):
        stage(name)
        run_stage(name, stage_cfg)
        timings[name] = time.monotonic() - timings[name]

    stage("evaluate")
    eval_dir = run / "eval"
    finetuned = str(Path(ft_cfg.out) / "checkpoints" / "best.pt")
    planners = {"expert": "expert", "pretrained": ft_cfg.init, "finetuned": finetuned}
    runs = [pre_cfg.out, ft_cfg.out]
    if not starts_from_imitation(ft_cfg):  # a Gaussian baseline: no imitation planner
        del planners["pretrained"]
        runs = [ft_cfg.out]
    results = {
        name: evaluate_planner(spec, cfg.eval, eval_dir / f"{name}.json")
        for name, spec in planners.items()
    }
    timings["evaluate"] = time.monotonic() - timings["evaluate"]

    stage("report")
    report = build_report(
        run / "report",
        [load_result(eval_dir / f"{name}.json") for name in planners],
        runs=runs,
        gif_family=cfg.gif_family,
    )
    timings["report"] = time.monotonic() - timings["report"]
    (run / "timings.json").write_text(json.dumps(timings, indent=2) + "\n")
    for name, res in results.items():
        print(f"\n{name} ({cfg.eval.episodes} episodes per family)\n{markdown_table(res)}")
    print("\nwall time [s]: " + ", ".join(f"{k} {v:.0f}" for k, v in timings.items()))
    print(f"report: {report}")
    return results
