"""A sweep's stages and evaluations as Ray tasks, on a local Ray or a cluster.

Each distinct stage (one per stage key, so a demonstration set and a pretraining shared by
several variants still run once) is one task that starts after the stage it reads from, and
each evaluation after the stage that wrote its planner; every task reserves the CPUs its stage
uses (``stage_cpus``). Tasks run in the driver's working directory and write under the sweep's
``out``, so on a cluster that directory must be on storage every node mounts at the same path.
A finished stage is skipped and an interrupted one resumes, as in the local runner, so a sweep
stopped halfway (a node lost, the driver killed) continues where it stopped when re-run.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rl_bridge.config import save_config
from rl_bridge.errors import ConfigError, UserError
from rl_bridge.pipeline import PipelineEvalConfig, evaluate_planner, run_stage, stage_done
from rl_bridge.sweep.local import Timings, write_manifest
from rl_bridge.sweep.plan import SweepConfig, plan_sweep
from rl_bridge.sweep.runs import Run, Stage
from rl_bridge.train.collection import RayConfig, connect_ray, import_ray


def stage_cpus(name: str, cfg: Any) -> int:
    """CPUs a stage keeps busy: its worker processes or its torch threads, whichever is more
    (they take turns); under the Ray collector backend, fine-tuning's collectors reserve their
    own CPUs as Ray actors, so its task reserves only the learner's."""
    if name == "collect":
        return cfg.workers
    if name == "pretrain":
        return cfg.threads
    if name == "dagger":
        return max(cfg.workers, cfg.threads)
    if name == "finetune":
        if cfg.collector.backend == "ray":
            return cfg.threads
        return max(cfg.collector.workers, cfg.threads)
    return cfg.workers  # an evaluation's PipelineEvalConfig


def _stage_job(cwd: str, name: str, cfg: Any, *upstream: Any) -> float | None:
    """Run one stage (after ``upstream``, the tasks it waits for); its wall seconds, or None if
    it was already finished."""
    os.chdir(cwd)
    if stage_done(name, cfg):
        return None
    tick = time.monotonic()
    run_stage(name, cfg)
    seconds = time.monotonic() - tick
    (Path(cfg.out) / "wall_s.json").write_text(json.dumps({"wall_s": seconds}) + "\n")
    return seconds


def _eval_job(cwd: str, spec: str, cfg: PipelineEvalConfig, path: Path, *upstream: Any):
    os.chdir(cwd)
    if path.is_file():
        return None
    tick = time.monotonic()
    evaluate_planner(spec, cfg, path)
    return time.monotonic() - tick


def _first_line(exc: BaseException) -> str:
    cause = getattr(exc, "cause", None) or exc  # a RayTaskError carries the task's exception
    text = str(cause).strip().splitlines()
    return f"{type(cause).__name__}: {text[-1] if text else ''}"


@dataclass(frozen=True)
class Job:
    """One Ray task: a stage (key: its stage key) or an evaluation (key: its results path)."""

    key: str
    label: str  # the first run that needs it
    name: str  # collect, pretrain, dagger, finetune, "evaluate <planner>"
    cpus: int
    args: tuple
    after: tuple[str, ...]  # keys of the jobs it waits for

    @property
    def is_eval(self) -> bool:
        return self.name.startswith("evaluate")


def plan_jobs(cfg: SweepConfig, runs: list[Run]) -> list[Job]:
    """The unfinished stages and evaluations of the runs, each once, after what it reads."""
    jobs: dict[str, Job] = {}

    def waits_for(key: str) -> tuple[str, ...]:
        return (key,) if key in jobs else ()  # a finished upstream is not waited for

    for run in runs:
        for i, stage in enumerate(run.stages):
            if stage.key in jobs or stage_done(stage.name, stage.cfg):
                continue
            after = waits_for(run.stages[i - 1].key) if i else ()
            cpus = stage_cpus(stage.name, stage.cfg)
            jobs[stage.key] = Job(
                stage.key, run.label, stage.name, cpus, (stage.name, stage.cfg), after
            )
        for name, (spec, path) in run.evals.items():
            if str(path) in jobs or path.is_file():
                continue
            after = waits_for(_source(run, name).key)
            cpus = stage_cpus("evaluate", run.eval_cfg)
            work = (spec, run.eval_cfg, path)
            job = Job(str(path), run.label, f"evaluate {name}", cpus, work, after)
            jobs[job.key] = job
    return list(jobs.values())


def run_sweep_ray(
    cfg: SweepConfig,
    address: str,
    log: Callable[[str], None] = lambda line: print(line, flush=True),
) -> list[Run]:
    """Run (or continue) every run of the sweep as Ray tasks; returns the runs.

    ``address``: ``local`` starts a Ray on this machine; ``auto``, ``HOST:PORT`` or
    ``ray://HOST:PORT`` joins a running cluster.
    """
    if cfg.ledger:
        raise ConfigError(
            "config key 'ledger': not with ray.address; run the sweep without Ray to restore "
            "runs from a ledger or to record them in it"
        )
    ray = import_ray("ray.address")
    runs = plan_sweep(cfg)
    root = Path(cfg.out)
    timings = Timings(root / "timings.json")
    save_config(cfg, root)
    jobs = plan_jobs(cfg, runs)
    owns = connect_ray(RayConfig(address=None if address == "local" else address), "ray.address")
    try:
        capacity = int(ray.cluster_resources().get("CPU", 0))
        for job in jobs:
            if job.cpus > capacity:
                raise ConfigError(
                    f"config key 'ray.address': {job.label}'s {job.name} needs {job.cpus} CPUs "
                    f"and the cluster has {capacity}; lower its workers or threads"
                )
        tasks = {False: ray.remote(_stage_job), True: ray.remote(_eval_job)}
        cwd = os.getcwd()
        refs: dict[str, Any] = {}  # job key -> its task
        for job in jobs:
            options = tasks[job.is_eval].options(num_cpus=job.cpus, name=f"{job.name} {job.label}")
            refs[job.key] = options.remote(cwd, *job.args, *(refs[k] for k in job.after))
        _wait(ray, {refs[j.key]: j for j in jobs}, timings, log)
    finally:
        if owns:
            ray.shutdown()
    for run in runs:
        write_manifest(run)
    return runs


def _source(run: Run, planner: str) -> Stage:
    """The stage that writes a run's planner: fine-tuning (its result, or its behaviour-cloned
    start), or the last before it (imitation)."""
    tuning = planner != "pretrained"
    return [s for s in run.stages if (s.name == "finetune") == tuning][-1]


def _wait(ray, jobs: dict[Any, Job], timings: Timings, log: Callable[[str], None]) -> None:
    """Log each task as it ends; the first failure cancels the rest and stops the sweep."""
    pending = list(jobs)
    total = len(pending)
    cpus = ray.cluster_resources().get("CPU", 0)
    log(f"sweep: {total} task(s) on a Ray cluster of {cpus:g} CPUs")
    while pending:
        [done], pending = ray.wait(pending, num_returns=1)
        job = jobs[done]
        try:
            seconds = ray.get(done)
        except Exception as exc:  # the task's own error, or a lost node
            for ref in pending:
                ray.cancel(ref)
            raise UserError(
                f"{job.label}: {job.name} failed ({_first_line(exc)}); finished stages are "
                "kept, re-run the sweep to continue"
            ) from None
        stage = job.name.split()[0]
        if seconds is not None:
            timings.add(stage, seconds)
        took = f" in {seconds / 60:.1f} min" if seconds else ""
        work = timings.eta([jobs[ref].name.split()[0] for ref in pending])
        log(
            f"[{total - len(pending)}/{total}] {job.label}: {job.name} done{took}; "
            f"work left {work} of one-at-a-time time"
        )
