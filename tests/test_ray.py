"""The Ray backends, on a local Ray head of 2 CPUs that the tests join as a cluster is joined:
fine-tuning's collectors as Ray actors (the same batches and the same run as the local backend,
resumable, a dead actor stopping the run with last.pt saved) and a sweep's jobs as Ray tasks.
CI installs the ``ray`` extra; without it (and outside CI) these tests are skipped."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from synthetic import tiny_planner

from rl_bridge.actor import ActorConfig, BridgeActor
from rl_bridge.benchmark import random_planner, write_random_init
from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.config import load_config
from rl_bridge.errors import ConfigError
from rl_bridge.report import read_scalars
from rl_bridge.sweep import SweepConfig, plan_sweep, run_sweep
from rl_bridge.train.collection import CollectorConfig, TrainEnvConfig, open_collector
from rl_bridge.train.finetune import FinetuneConfig, finetune

# The test head runs on the loopback without token authentication (Ray's default is on), and so
# must every driver that joins it: this process and the runs it starts inherit the setting.
os.environ["RAY_AUTH_MODE"] = "disabled"
if not os.environ.get("CI"):  # CI must have the extra: there a missing Ray fails, never skips
    pytest.importorskip("ray")
import ray

ROOT = Path(__file__).resolve().parents[1]
RAY = str(Path(sys.executable).parent / "ray")
# One head serves the module, so its tests share one xdist worker (`make test` runs
# --dist loadgroup): spread over two, each worker started a head and the first to finish ran
# `ray stop --force`, which killed the other's head mid-test.
pytestmark = pytest.mark.xdist_group("ray")


@pytest.fixture(scope="module")
def head() -> str:
    """A Ray head of 2 CPUs on a free port; its address (``ray stop`` at the end stops every
    Ray on the machine: run these tests where no other Ray runs)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = [RAY, "start", "--head", f"--port={port}", "--num-cpus=2", "--num-gpus=0",
           "--include-dashboard=false", "--disable-usage-stats"]  # fmt: skip
    started = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    if started.returncode:  # Ray says why on stderr; CalledProcessError would swallow it
        pytest.fail(f"ray start --head failed ({started.returncode}):\n{started.stderr[-2000:]}")
    yield f"127.0.0.1:{port}"
    subprocess.run([RAY, "stop", "--force"], capture_output=True, timeout=120)


def _batches(backend: str, address: str, actor: BridgeActor) -> list:
    cfg = CollectorConfig(backend=backend, workers=2, frames_per_batch=32, total_frames=64)
    cfg = replace(cfg, ray=replace(cfg.ray, address=address))
    env = TrainEnvConfig(envs_per_worker=2)
    start = {k: v.clone() for k, v in actor.state_dict().items()}
    out = []
    with open_collector(cfg, env, actor, seed=3, start_frames=0, threads=1) as collector:
        for batch in collector:
            out.append(batch.exclude(("collector", "traj_ids")).clone())
            with torch.no_grad():  # a learner's update, which the workers must then see
                for p in actor.parameters():
                    p.mul_(0.9)
            collector.update_policy_weights_()
    actor.load_state_dict(start)
    return out


def test_ray_actors_collect_the_batches_of_the_local_workers(head):
    actor = BridgeActor(random_planner(tiny_planner()).eval(), ActorConfig(finetune_steps=2))
    local, remote = _batches("local", head, actor), _batches("ray", head, actor)
    assert len(local) == len(remote) == 2
    for a, b in zip(local, remote, strict=True):
        assert a.batch_size == b.batch_size == torch.Size([2, 2, 8])
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in a.keys(True, True):
            assert torch.equal(a.get(key), b.get(key)), key
    assert not ray.is_initialized()  # joined for the collector, and left with it


def _finetune_cfg(root: Path, init: Path, backend: str, head: str, frames: int) -> FinetuneConfig:
    return load_config(
        FinetuneConfig,
        ROOT / "configs" / "tiny" / "finetune.yaml",
        [
            f"init={init}",
            f"out={root / backend}",
            f"collector.backend={backend}",
            f"collector.ray.address={head}",
            f"collector.total_frames={frames}",
            "eval.workers=1",
            "eval.families=[clear]",
            "device=auto",
        ],
    )


def test_a_ray_run_equals_a_local_run_and_resumes(head, tmp_path):
    """The same seeded run on both backends, each stopped after one iteration and resumed:
    the same weights, counters and TensorBoard keys."""
    init = write_random_init(tmp_path, tiny_planner())
    for backend in ("local", "ray"):
        finetune(_finetune_cfg(tmp_path, init, backend, head, 32))
        finetune(_finetune_cfg(tmp_path, init, backend, head, 64), resume=True)
    local, remote = (
        load_checkpoint(tmp_path / b / "checkpoints" / "last.pt") for b in ("local", "ray")
    )
    assert local.counters == remote.counters == {"iteration": 2, "frames": 64}
    assert remote.config["device"] == "auto"
    for net in ("planner", "critic"):
        for key, value in local.model[net].items():
            assert torch.equal(value, remote.model[net][key]), (net, key)
    tags = [set(read_scalars(tmp_path / b / "tensorboard")) for b in ("local", "ray")]
    assert tags[0] == tags[1] and "eval/success_rate_clear" in tags[0]


def test_a_dead_ray_actor_stops_the_run_with_last_pt_saved(head, tmp_path):
    init = write_random_init(tmp_path, tiny_planner())
    out = tmp_path / "ft"
    args = [sys.executable, str(ROOT / "scripts" / "finetune_rl.py"), "--config",
            str(ROOT / "configs" / "tiny" / "finetune.yaml"), f"init={init}", f"out={out}",
            "collector.backend=ray", f"collector.ray.address={head}",
            "collector.total_frames=3200", "eval.every=1000", "eval.families=[clear]"]  # fmt: skip
    run = subprocess.Popen(args, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    last = out / "checkpoints" / "last.pt"
    deadline = time.monotonic() + 300
    while not last.exists():
        assert run.poll() is None and time.monotonic() < deadline, run.stderr.read()[-3000:]
        time.sleep(0.5)
    # every remote collector process: this run's, and any an earlier test's Ray has not yet
    # reaped (killing only one of those could leave this run going)
    actors = subprocess.run(["pgrep", "-f", "ray::_RemoteCollector"], capture_output=True)
    pids = [int(p) for p in actors.stdout.split()]
    assert pids, "no remote collector process"
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    _, stderr = run.communicate(timeout=300)
    lines = stderr.strip().splitlines()
    assert run.returncode == 2, stderr[-3000:]
    assert "Traceback" not in stderr, stderr[-3000:]
    assert lines[-1].startswith("error: a collector worker failed"), lines[-1]
    assert "--resume" in lines[-1] and str(last) in lines[-1]
    assert load_checkpoint(last).counters["iteration"] >= 1


def test_the_tiny_sweep_runs_as_ray_tasks(head, tmp_path, monkeypatch):
    from rl_bridge.sweep.ray_jobs import plan_jobs, run_sweep_ray

    monkeypatch.chdir(ROOT)
    sweep = ROOT / "configs" / "sweeps" / "tiny.yaml"
    cfg = load_config(SweepConfig, sweep, [f"out={tmp_path}", "seeds=[0]"])
    jobs = plan_jobs(cfg, plan_sweep(cfg))
    # one seed: its demos and pretraining once for both variants, 2 fine-tunings, 1 + 2
    # evaluations; each after its source
    assert [j.name for j in jobs].count("finetune") == 2 and len(jobs) == 7
    keys = [j.key for j in jobs]
    assert all(keys.index(k) < keys.index(j.key) for j in jobs for k in j.after)
    assert {j.cpus for j in jobs if j.name == "finetune"} == {2}  # 2 collector workers
    lines = []
    run_sweep_ray(cfg, head, log=lines.append)
    assert lines[-1].startswith("[7/7]")
    ran = []
    run_sweep(cfg, runner=lambda name, c: ran.append(name), log=lambda line: None)
    assert ran == []  # the Ray sweep left every stage and evaluation finished
    assert all((r.directory / "run.json").is_file() for r in plan_sweep(cfg))
    greedy = replace(cfg, overrides=[*cfg.overrides, "finetune.collector.workers=3"])
    with pytest.raises(ConfigError, match="needs 3 CPUs and the cluster has 2"):
        run_sweep_ray(greedy, head, log=lambda line: None)


@pytest.mark.parametrize(
    "address", ["127.0.0.1:1", "no-such-host.invalid:6379", "ray://127.0.0.1:1"]
)
def test_an_address_that_does_not_answer_is_refused_within_seconds(address):
    """Ray retries an unreachable cluster for minutes; the run is refused at once, naming it."""
    from rl_bridge.train.collection import RayConfig, connect_ray

    start = time.monotonic()
    with pytest.raises(ConfigError, match=rf"no Ray cluster answers at '{address}'"):
        connect_ray(RayConfig(address=address))
    assert time.monotonic() - start < 30 and not ray.is_initialized()
