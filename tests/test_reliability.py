"""Reliability through the real scripts (issue 8): kills and resumes, a dead collector worker,
non-finite updates, bad input.

Every script runs as its own process, forked from one interpreter that has already imported
torch, torchrl and highway-env (`ScriptServer`), so a run costs its work rather than the 6-8 s
of imports; the script itself runs as ``__main__`` with its real argv, exit code and stderr.
Collector workers are forked as well (torchrl spawns them in real runs, as test_pipeline does),
and one bad-input case also runs in a fresh interpreter, as a user would start it.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import os
import random
import select
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from synthetic import demo_frames
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from rl_bridge.checkpoint import FORMAT_VERSION, Checkpoint, load_checkpoint
from rl_bridge.config import load_config, save_config
from rl_bridge.data import write_dataset
from rl_bridge.policy import BridgePlanner
from rl_bridge.train.common import NonFiniteLossError
from rl_bridge.train.pretrain import PretrainConfig, pretrain

# the module-scoped fixtures are built once per process: its tests share one xdist worker
pytestmark = pytest.mark.xdist_group("reliability")

ROOT = Path(__file__).resolve().parents[1]
TINY_PRETRAIN = "configs/tiny/pretrain.yaml"
TINY_FINETUNE = "configs/tiny/finetune.yaml"

_SERVER = textwrap.dedent(
    """
    import atexit, gc, json, multiprocessing, os, runpy, sys

    # What the scripts import, paid once; children are forked after this, and so are the
    # collector workers they start (torchrl would spawn them: a fresh import each).
    import rl_bridge.collect, rl_bridge.evaluate, rl_bridge.train.finetune
    import rl_bridge.train.pretrain, envs.baselines, envs.metrics, envs.rollout

    multiprocessing.set_start_method("fork", force=True)
    gc.freeze()  # the children's garbage collector then leaves these objects (and pages) alone
    for line in sys.stdin:
        req = json.loads(line)
        if "wait" in req:
            _, status = os.waitpid(req["wait"], 0)
            reply = {"returncode": os.waitstatus_to_exitcode(status)}
        else:
            pid = os.fork()
            if pid == 0:
                break
            reply = {"pid": pid}
        print(json.dumps(reply), flush=True)
    else:
        sys.exit(0)  # stdin closed: the server is done

    # A child: becomes the script and ends as the interpreter would, less the teardown of every
    # module (seconds in a forked copy): exit handlers run, a traceback is printed, code kept.
    os.setsid()  # its own process group, so a test can clean up its workers too
    os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
    for fd, path in ((1, req["stdout"]), (2, req["stderr"])):
        os.dup2(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), fd)
    if req["max_file_bytes"]:  # writes past it fail (EFBIG), as on a full disk
        import resource, signal

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (req["max_file_bytes"],) * 2)
    sys.argv = req["argv"]
    code = 0
    try:
        runpy.run_path(sys.argv[0], run_name="__main__")
    except SystemExit as exc:
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
        code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    except BaseException:
        sys.excepthook(*sys.exc_info())
        code = 1
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
    """
)


def _kill_group(pgid: int) -> None:
    """SIGKILL every process left in a run's process group (its workers too)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pgid, signal.SIGKILL)


@dataclass
class Run:
    """One script process started by `ScriptServer`."""

    pid: int
    stdout: Path
    stderr: Path

    def alive(self) -> bool:
        """Running (not a zombie); it is the server's child, so it cannot be waited on here."""
        try:
            state = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return False
        return state not in ("Z", "X")

    def children(self) -> list[int]:
        """Process ids of its direct children (collector workers, resource tracker)."""
        pids = []
        for task in Path(f"/proc/{self.pid}/task").glob("*"):
            pids += [int(p) for p in (task / "children").read_text().split()]
        return pids


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


class ScriptServer:
    """Starts ``scripts/<name>`` processes forked from a pre-imported interpreter."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.count = 0
        self.unwaited: set[int] = set()
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _SERVER],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )

    def _ask(self, request: dict, timeout: float) -> dict:
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not ready:
            raise TimeoutError(f"no reply to {request} within {timeout} s")
        line = self.proc.stdout.readline()
        assert line, "the script server died (its traceback is on stderr)"
        return json.loads(line)

    def start(self, script: str, *args: str | Path, max_file_bytes: int | None = None) -> Run:
        """max_file_bytes: no file may grow past it (a disk that is full)."""
        self.count += 1
        out, err = self.logs / f"{self.count}.out", self.logs / f"{self.count}.err"
        argv = [str(ROOT / "scripts" / script), *map(str, args)]
        request = {"argv": argv, "stdout": str(out), "stderr": str(err)}
        reply = self._ask({**request, "max_file_bytes": max_file_bytes}, timeout=120)
        self.unwaited.add(reply["pid"])
        return Run(reply["pid"], out, err)

    def wait(self, run: Run, timeout: float = 120) -> Result:
        """Its exit code (negative: killed by that signal); past `timeout` its group is killed."""
        deadline = time.monotonic() + timeout
        while run.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        timed_out = run.alive()
        if timed_out:
            _kill_group(run.pid)
        code = self._ask({"wait": run.pid}, timeout=30)["returncode"]
        self.unwaited.discard(run.pid)
        assert not timed_out, f"{run.stdout.stem}: still running after {timeout} s"
        return Result(code, run.stdout.read_text(), run.stderr.read_text())

    def run(
        self,
        script: str,
        *args: str | Path,
        timeout: float = 120,
        max_file_bytes: int | None = None,
    ) -> Result:
        return self.wait(self.start(script, *args, max_file_bytes=max_file_bytes), timeout)

    def close(self) -> None:
        """Ends the server, and any run a failed test left behind."""
        for pid in list(self.unwaited):
            _kill_group(pid)
            self._ask({"wait": pid}, timeout=30)
        self.proc.stdin.close()
        self.proc.wait(timeout=30)
        self.proc.stdout.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory) -> Iterator[ScriptServer]:
    srv = ScriptServer(tmp_path_factory.mktemp("logs"))
    yield srv
    srv.close()


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("demos") / "d", demo_frames(), {})


def _pretrain_cfg(demos: Path, out: Path, *extra: str) -> PretrainConfig:
    return load_config(PretrainConfig, TINY_PRETRAIN, [f"data={demos}", f"out={out}", *extra])


@pytest.fixture(scope="module")
def pretrained(demos, tmp_path_factory) -> Path:
    """A tiny pretraining checkpoint to fine-tune and evaluate."""
    out = tmp_path_factory.mktemp("pretrained")
    return pretrain(_pretrain_cfg(demos, out, "optim.epochs=1"))


# --- kill and resume ------------------------------------------------------------------------------


def _wait_for(condition, run: Run, what: str, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert run.alive(), f"the run ended before {what}:\n{run.stderr.read_text()[-3000:]}"
        assert time.monotonic() < deadline, f"no {what} within {timeout} s"
        time.sleep(0.01)


def _kill_while_writing(run: Run, directory: Path, skip: int, timeout: float = 60) -> set[str]:
    """SIGKILL `run` in the middle of a checkpoint write, after letting `skip` writes finish.

    A new temp file means a write is in flight: the run is frozen (SIGSTOP) and, if the file is
    still there, killed; otherwise it goes on. Returns the temp files the kill left behind.
    """
    deadline = time.monotonic() + timeout
    ignored = {p.name for p in directory.glob(".*.tmp")}  # left by an earlier kill
    writes = 0
    while time.monotonic() < deadline and run.alive():
        fresh = {p.name for p in directory.glob(".*.tmp")} - ignored
        if fresh:
            os.kill(run.pid, signal.SIGSTOP)
            in_flight = fresh & {p.name for p in directory.glob(".*.tmp")}
            if in_flight and writes >= skip:
                os.kill(run.pid, signal.SIGKILL)
                return in_flight
            writes += len(fresh)
            ignored |= fresh
            os.kill(run.pid, signal.SIGCONT)
        time.sleep(0.0005)
    raise AssertionError(f"no checkpoint write to interrupt:\n{run.stderr.read_text()[-3000:]}")


def _kill_mid_epoch(run: Run, last: Path, rng: random.Random, timeout: float = 60) -> None:
    """SIGKILL `run` at a random moment of the epoch after its 2nd to 4th checkpoint."""
    deadline = time.monotonic() + timeout
    writes = rng.randint(2, 4)
    inodes, times = [0], [0.0]  # every write replaces last.pt: a new inode
    while len(inodes) <= writes:
        assert run.alive() and time.monotonic() < deadline, run.stderr.read_text()[-3000:]
        inode = last.stat().st_ino if last.exists() else 0
        if inode != inodes[-1]:
            inodes.append(inode)
            times.append(time.monotonic())
        time.sleep(0.001)
    time.sleep(rng.uniform(0.0, times[-1] - times[-2]))
    os.kill(run.pid, signal.SIGKILL)


def _load_all(directory: Path) -> dict[str, Checkpoint]:
    """Every checkpoint on disk, loaded (a kill must never leave one that does not load)."""
    found = {p.name: load_checkpoint(p) for p in directory.glob("*.pt")}
    assert "last.pt" in found
    return found


def _group_gone(pgid: int, timeout: float = 30) -> bool:
    """Whether every process of the group (a killed run's workers) has exited."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        members = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
                members.append(stat.parent.name)
        if not members:
            return True
        time.sleep(0.1)
    return False


def test_pretrain_killed_anywhere_resumes_to_the_same_weights(server, demos, tmp_path):
    """SIGKILL at a random moment, then in the middle of a checkpoint write; each --resume goes
    on from the last checkpoint, and the run ends exactly where an uninterrupted one does."""
    rng = random.Random()
    epochs = "optim.epochs=10"
    pretrain(_pretrain_cfg(demos, tmp_path / "straight", epochs))
    reference = load_checkpoint(tmp_path / "straight" / "checkpoints" / "last.pt")
    steps_per_epoch = reference.counters["step"] // reference.counters["epoch"]
    ckpts = tmp_path / "cut" / "checkpoints"
    args = ("--config", TINY_PRETRAIN, f"data={demos}", f"out={tmp_path / 'cut'}", epochs)

    run = server.start("pretrain_il.py", *args)
    _kill_mid_epoch(run, ckpts / "last.pt", rng)
    assert server.wait(run).returncode == -signal.SIGKILL
    seen = [_load_all(ckpts)["last.pt"].counters]

    run = server.start("pretrain_il.py", *args, "--resume")
    left = _kill_while_writing(run, ckpts, skip=rng.randrange(3))
    assert server.wait(run).returncode == -signal.SIGKILL
    assert left <= {p.name for p in ckpts.glob(".*.tmp")}, "the kill cut a write short"
    seen.append(_load_all(ckpts)["last.pt"].counters)

    result = server.run("pretrain_il.py", *args, "--resume")
    assert result.returncode == 0, result.stderr[-3000:]
    final = _load_all(ckpts)
    seen.append(final["last.pt"].counters)
    assert not list(ckpts.glob(".*.tmp")), "the resumed run cleans up the cut write"
    assert [c["epoch"] for c in seen] == sorted(c["epoch"] for c in seen)
    assert all(c["step"] == c["epoch"] * steps_per_epoch for c in seen), seen
    last = final["last.pt"]
    assert last.counters == reference.counters
    for key, value in reference.model.items():
        assert torch.equal(value, last.model[key]), key
    for i, state in reference.optimizer["state"].items():
        assert torch.equal(state["exp_avg_sq"], last.optimizer["state"][i]["exp_avg_sq"])
    assert last.extra["scheduler"] == reference.extra["scheduler"]
    assert last.extra["best_val_loss"] == reference.extra["best_val_loss"]


def test_full_disk_stops_in_one_line_and_keeps_the_last_checkpoint(server, demos, tmp_path):
    """Resumed with files capped below a checkpoint's size, as on a full disk: the first save
    fails, the run stops with one line and exit code 2, and last.pt is untouched."""
    pretrain(_pretrain_cfg(demos, tmp_path, "optim.epochs=2"))
    # as if a 3-epoch run had stopped after epoch 2 (--resume keeps the saved config)
    save_config(_pretrain_cfg(demos, tmp_path, "optim.epochs=3"), tmp_path)
    last = tmp_path / "checkpoints" / "last.pt"
    before = last.read_bytes()
    result = server.run(
        "pretrain_il.py",
        *("--config", TINY_PRETRAIN, f"data={demos}", f"out={tmp_path}", "optim.epochs=3"),
        "--resume",
        max_file_bytes=len(before) // 2,
    )
    lines = result.stderr.strip().splitlines()
    assert "Traceback" not in result.stderr and result.returncode == 2, result.stderr[-3000:]
    assert lines[-1].startswith(f"error: cannot write checkpoint {last}"), lines[-1]
    assert last.read_bytes() == before
    assert load_checkpoint(last).counters["epoch"] == 2
    assert not list(last.parent.glob(".*.tmp")), "the failed write left its temp file"


def _worker(run: Run) -> int:
    """A collector worker of a fine-tuning run (not multiprocessing's resource tracker)."""
    workers = [
        pid
        for pid in run.children()
        if b"resource_tracker" not in Path(f"/proc/{pid}/cmdline").read_bytes()
    ]
    assert workers, "the run has no collector worker"
    return workers[0]


def test_finetune_survives_kills_and_a_dead_worker(server, pretrained, tmp_path):
    """SIGKILL while a checkpoint is written, then a collector worker killed in the resumed run
    (one clear line, exit code 2, last.pt saved), then a resume that finishes; the counters go
    on from each checkpoint and every checkpoint on disk loads."""
    rng = random.Random()
    ckpts = tmp_path / "ft" / "checkpoints"
    batch, iterations = 32, 10
    args = (
        "--config",
        TINY_FINETUNE,
        f"init={pretrained}",
        f"out={tmp_path / 'ft'}",
        f"collector.frames_per_batch={batch}",
        f"collector.total_frames={batch * iterations}",
        "eval.every=1000",
        "eval.families=[clear]",
        "eval.workers=1",
    )

    run = server.start("finetune_rl.py", *args)
    left = _kill_while_writing(run, ckpts, skip=rng.randrange(1, 4))  # last.pt exists by then
    assert server.wait(run).returncode == -signal.SIGKILL
    _kill_group(run.pid)  # forked workers hold their parent's pipe ends: they see no EOF
    assert left <= {p.name for p in ckpts.glob(".*.tmp")}, "the kill cut a write short"
    seen = [_load_all(ckpts)["last.pt"].counters]

    before = (ckpts / "last.pt").stat().st_mtime_ns
    run = server.start("finetune_rl.py", *args, "--resume")
    _wait_for(lambda: (ckpts / "last.pt").stat().st_mtime_ns != before, run, "a new checkpoint")
    os.kill(_worker(run), signal.SIGKILL)
    result = server.wait(run, timeout=60)
    lines = result.stderr.strip().splitlines()
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    assert result.returncode == 2, result.stderr[-3000:]
    assert lines[-1].startswith("error: a collector worker failed"), lines[-1]
    assert "--resume" in lines[-1] and str(ckpts / "last.pt") in lines[-1]
    assert _group_gone(run.pid), "collector workers outlived the stopped run"
    seen.append(_load_all(ckpts)["last.pt"].counters)

    result = server.run("finetune_rl.py", *args, "--resume")
    assert result.returncode == 0, result.stderr[-3000:]
    final = _load_all(ckpts)
    seen.append(final["last.pt"].counters)
    assert "best.pt" in final
    assert not list(ckpts.glob(".*.tmp")), "the resumed run cleans up the cut write"
    assert seen[0]["iteration"] < seen[1]["iteration"] < seen[2]["iteration"] == iterations
    assert all(c["frames"] == c["iteration"] * batch for c in seen), seen


# --- non-finite updates -----------------------------------------------------------------------


def _scalars(run_dir: Path, tag: str) -> list[float]:
    """Values of one TensorBoard scalar of a run, in step order."""
    events = []
    for path in (run_dir / "tensorboard").rglob("events.out.tfevents.*"):
        acc = EventAccumulator(str(path))
        acc.Reload()
        if tag in acc.Tags()["scalars"]:
            events += acc.Scalars(tag)
    return [e.value for e in sorted(events, key=lambda e: e.step)]


def _nan_losses(monkeypatch, bad: Callable[[int], bool]) -> None:
    """Make the n-th training loss (and so its gradients) NaN wherever bad(n); validation is
    left alone."""
    real = BridgePlanner.il_loss
    calls = itertools.count(1)

    def il_loss(self: BridgePlanner, *args, **kwargs) -> dict[str, torch.Tensor]:
        losses = real(self, *args, **kwargs)
        if self.training and bad(next(calls)):
            losses = {**losses, "loss": losses["loss"] * float("nan")}
        return losses

    monkeypatch.setattr(BridgePlanner, "il_loss", il_loss)


def test_nonfinite_update_is_skipped_warned_and_counted(demos, tmp_path, monkeypatch):
    _nan_losses(monkeypatch, lambda n: n in (3, 7))
    with pytest.warns(RuntimeWarning, match="update skipped"):
        pretrain(_pretrain_cfg(demos, tmp_path, "optim.epochs=3", "log_every=100"))
    assert load_checkpoint(tmp_path / "checkpoints" / "last.pt").counters["epoch"] == 3
    assert _scalars(tmp_path, "train/skipped_updates") == [1, 2]


def test_nonfinite_streak_stops_and_keeps_the_last_good_checkpoint(demos, tmp_path, monkeypatch):
    """5 updates per epoch; from the 12th on every loss is NaN; patience 4 stops the run in
    epoch 3, and last.pt is epoch 2's, equal to a clean 2-epoch run's."""
    clean = pretrain(_pretrain_cfg(demos, tmp_path / "clean", "optim.epochs=2")).parent
    _nan_losses(monkeypatch, lambda n: n >= 12)
    cfg = _pretrain_cfg(demos, tmp_path / "run", "optim.epochs=5", "optim.nonfinite_patience=4")
    with (
        pytest.warns(RuntimeWarning, match="update skipped"),
        pytest.raises(NonFiniteLossError, match=r"4 non-finite .* checkpoint is .*last\.pt"),
    ):
        pretrain(cfg)
    kept = load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")
    reference = load_checkpoint(clean / "last.pt")
    assert kept.counters == reference.counters == {"epoch": 2, "step": 10}
    for key, value in reference.model.items():
        assert torch.equal(value, kept.model[key]), key


def test_diverging_pretraining_stops_in_one_line_and_writes_no_bad_checkpoint(
    server, demos, tmp_path
):
    """lr 1e4: the first update blows the weights up, every later loss is NaN."""
    result = server.run(
        "pretrain_il.py",
        "--config",
        TINY_PRETRAIN,
        f"data={demos}",
        f"out={tmp_path}",
        "optim.lr=1e4",
        "optim.nonfinite_patience=8",
        "log_every=100",
    )
    lines = result.stderr.strip().splitlines()
    assert "Traceback" not in result.stderr and result.returncode == 2, result.stderr[-3000:]
    assert lines[-1].startswith("error: 8 non-finite updates in a row"), lines[-1]
    assert "no checkpoint was written yet" in lines[-1]
    assert "update skipped" in result.stderr
    skipped = _scalars(tmp_path, "train/skipped_updates")
    assert skipped == list(range(1, 8)), skipped  # each skip logged; the 8th stops the run
    assert not list((tmp_path / "checkpoints").glob("*.pt")), "a diverged model was saved"


def test_finetune_counts_nonfinite_updates_and_stops_with_last_checkpoint(
    server, pretrained, tmp_path
):
    """A critic lr of 1e30: the first update blows the critic up, the later ones are NaN."""
    result = server.run(
        "finetune_rl.py",
        "--config",
        TINY_FINETUNE,
        f"init={pretrained}",
        f"out={tmp_path}",
        "optim.lr_critic=1e30",
        "optim.nonfinite_patience=5",
        "eval.families=[clear]",
        "eval.workers=1",
    )
    lines = result.stderr.strip().splitlines()
    assert "Traceback" not in result.stderr and result.returncode == 2, result.stderr[-3000:]
    assert lines[-1].startswith("error: 5 non-finite updates in a row"), lines[-1]
    assert _scalars(tmp_path, "train/skipped_updates")[0] >= 1
    assert load_checkpoint(tmp_path / "checkpoints" / "last.pt").counters["iteration"] >= 1


# --- bad input: one line on stderr, exit code 2, no traceback ------------------------------------

_PRE = ("pretrain_il.py", "--config", TINY_PRETRAIN)
_FT = ("finetune_rl.py", "--config", TINY_FINETUNE, "out={out}")
_COLLECT = ("collect_demos.py", "--config", "configs/tiny/collect.yaml", "out={out}")
_EVAL = ("evaluate.py", "--episodes", "1", "--workers", "1")
# id -> (argv, a substring the message must hold); {name} are paths made by `bad_inputs`.
BAD_INPUTS: dict[str, tuple[tuple[str, ...], str]] = {
    "unknown key": ((*_PRE, "data={demos}", "out={out}", "optim.lrr=1"), "'optim.lrr'"),
    "unknown group": ((*_FT, "init={ckpt}", "colector.workers=1"), "'collector'"),
    "ill-typed key": ((*_PRE, "data={demos}", "out={out}", "optim.epochs=many"), "optim.epochs"),
    "out of range": ((*_PRE, "data={demos}", "out={out}", "optim.lr=-1"), "optim.lr"),
    "unknown key in YAML": (("pretrain_il.py", "--config", "{typo_yaml}"), "optim.epoch"),
    "invalid YAML": (("pretrain_il.py", "--config", "{broken_yaml}"), "not valid YAML"),
    "a list as config": (("pretrain_il.py", "--config", "{list_yaml}"), "must be a mapping"),
    "missing dataset": ((*_PRE, "data={tmp}/nowhere", "out={out}"), "does not exist"),
    "empty directory as dataset": ((*_PRE, "data={empty_dir}", "out={out}"), "no meta.json"),
    "dataset of no frames": ((*_PRE, "data={no_frames}", "out={out}"), "is empty"),
    "corrupt meta.json": ((*_PRE, "data={bad_meta}", "out={out}"), "corrupt"),
    "truncated frames": ((*_PRE, "data={truncated}", "out={out}"), "truncated"),
    "missing frames": ((*_PRE, "data={no_frames_dir}", "out={out}"), "incomplete"),
    "NaN in a dataset": ((*_PRE, "data={nan_demos}", "out={out}"), "non-finite"),
    "dataset layout": (
        (*_PRE, "data={demos}", "out={out}", "planner.net.n_features=8"),
        "does not match",
    ),
    "resume without a run": ((*_PRE, "data={demos}", "out={out}", "--resume"), "--resume"),
    "run directory in use": ((*_PRE, "data={demos}", "out={run}"), "already holds a run"),
    "init of another format version": ((*_FT, "init={v2}"), "format version 2"),
    "init with mismatched anchors": ((*_FT, "init={anchors}"), "does not match"),
    "init with another plan layout": ((*_FT, "init={layout}"), "does not match"),
    "init of the wrong kind": ((*_FT, "init={finetune_kind}"), "expected 'pretrain'"),
    "init carrying code": ((*_FT, "init={evil}"), "refused"),
    "checkpoint of another format version": ((*_EVAL, "--checkpoint", "{v2}"), "format version"),
    "checkpoint with mismatched anchors": ((*_EVAL, "--checkpoint", "{anchors}"), "anchors"),
    "checkpoint with another plan layout": ((*_EVAL, "--checkpoint", "{layout}"), "plan layout"),
    "truncated checkpoint": ((*_EVAL, "--checkpoint", "{cut}"), "truncated or corrupt"),
    "checkpoint carrying code": ((*_EVAL, "--checkpoint", "{evil}"), "refused"),
    "unknown scenario (evaluate)": ((*_EVAL, "--policy", "expert", "--scenarios", "nope"), "nope"),
    "unknown scenario (finetune)": ((*_FT, "init={ckpt}", "env.families=[nope]"), "nope"),
    "held-out scenario in training": (
        (*_FT, "init={ckpt}", "env.families=[oncoming-hard]", "env.weights=[1.0]"),
        "role held_out",
    ),
    "no training family evaluated": (
        (*_FT, "init={ckpt}", "eval.families=[oncoming-hard]"),
        "eval.families",
    ),
    "unknown scenario (collect)": ((*_COLLECT, "families=[nope]"), "nope"),
    "demo seeds overlap the eval seeds": ((*_COLLECT, "seed_start=1000000"), "eval"),
    "demo seeds run into the RL seeds": ((*_COLLECT, "seed_start=99999"), "rl_train"),
    # issue 39: refused before any work, naming the cause
    "NaN learning rate": ((*_PRE, "data={demos}", "out={out}", "optim.lr=nan"), "optim.lr"),
    "inf value without bounds": ((*_FT, "init={ckpt}", "env.reward.progress=.inf"), "not a finite"),
    "negative family weight": ((*_FT, "init={ckpt}", "env.weights=[-1,1,1,1,1]"), "env.weights"),
    "NaN family weight": ((*_FT, "init={ckpt}", "env.weights=[nan,1,1,1,1]"), "env.weights"),
    "empty scenario file": (
        (*_FT, "init={ckpt}", "env.families=[{empty_yaml}]", "env.weights=[1]"),
        "empty file",
    ),
    "reversed scenario range": (
        (*_EVAL, "--policy", "expert", "--scenarios", "{reversed_yaml}"),
        "field 'lead_gap'",
    ),
    "resume with another setting": (
        (*_PRE, "data={demos}", "out={pre_run}", "--resume", "optim.lr=0.5"),
        "optim.lr (saved",
    ),
    "random bytes as checkpoint": ((*_EVAL, "--checkpoint", "{random_ckpt}"), "not an rl-bridge"),
    "JSON as checkpoint": ((*_EVAL, "--checkpoint", "{json_ckpt}"), "not an rl-bridge"),
    "results into a directory": (
        (*_EVAL, "--policy", "expert", "--scenarios", "clear", "--out", "{empty_dir}"),
        "is a directory",
    ),
    "results over earlier results": (
        (*_EVAL, "--policy", "expert", "--scenarios", "clear", "--out", "{results}"),
        "already exists",
    ),
    "report into a full directory": (
        (*_EVAL, "--policy", "expert", "--scenarios", "clear", "--report", "{run}"),
        "already holds files",
    ),
    "GIFs into a file": (
        (*_EVAL, "--policy", "expert", "--scenarios", "clear", "--video", "{typo_yaml}"),
        "is a file",
    ),
    "seed offset past the eval seeds": (
        (*_EVAL, "--policy", "expert", "--scenarios", "clear", "--seed-offset", "999999999"),
        "--seed-offset",
    ),
    "report over a full directory": (
        ("report.py", "--results", "{results}", "--out", "{run}"),
        "already holds files",
    ),
    "sweep variant that trains on a held-out family": (
        ("sweep.py", "--config", "{bad_sweep}"),
        "variant 'heldout': config key 'finetune.env.families'",
    ),
    "negative GIF seed": (
        ("report.py", "--results", "{results}", "--out", "{out}", "--gif-seed", "-1"),
        "--gif-seed",
    ),
}


class _Exploit:
    """Unpickling this runs a shell command: what a malicious checkpoint would carry."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple:
        return (os.system, (f"touch {self.marker}",))


def _edit_checkpoint(src: Path, dst: Path, edit: Callable[[dict], None]) -> Path:
    payload = torch.load(src, weights_only=True)
    edit(payload)
    torch.save(payload, dst)
    return dst


def _copy_dataset(src: Path, dst: Path) -> Path:
    subprocess.run(["cp", "-r", str(src), str(dst)], check=True)
    return dst


@pytest.fixture(scope="module")
def bad_inputs(demos, pretrained, tmp_path_factory) -> dict[str, Path]:
    """Every bad file of `BAD_INPUTS`, by name."""
    tmp = tmp_path_factory.mktemp("bad")
    paths = {"tmp": tmp, "demos": demos, "ckpt": pretrained, "empty_dir": tmp / "empty"}
    paths["empty_dir"].mkdir()
    paths["typo_yaml"] = tmp / "typo.yaml"
    paths["typo_yaml"].write_text(f"data: {demos}\nout: {tmp}/typo\noptim:\n  epoch: 3\n")
    paths["broken_yaml"] = tmp / "broken.yaml"
    paths["broken_yaml"].write_text("optim: [epochs: 3\n")
    paths["list_yaml"] = tmp / "list.yaml"
    paths["list_yaml"].write_text("- optim\n- data\n")
    paths["no_frames"] = write_dataset(tmp / "no_frames", demo_frames()[:0], {})
    paths["bad_meta"] = _copy_dataset(demos, tmp / "bad_meta")
    (paths["bad_meta"] / "meta.json").write_text('{"format_version": 1, "fra')
    paths["truncated"] = _copy_dataset(demos, tmp / "truncated")
    memmap = paths["truncated"] / "frames" / "observation.memmap"
    memmap.write_bytes(memmap.read_bytes()[:1000])
    paths["no_frames_dir"] = _copy_dataset(demos, tmp / "no_frames_dir")
    subprocess.run(["rm", "-r", str(paths["no_frames_dir"] / "frames")], check=True)
    nan_frames = demo_frames()
    nan_frames["expert_plan"][7, 3] = float("nan")
    paths["nan_demos"] = write_dataset(tmp / "nan_demos", nan_frames, {})
    paths["run"] = tmp / "run"
    (paths["run"] / "checkpoints").mkdir(parents=True)
    (paths["run"] / "checkpoints" / "last.pt").write_bytes(pretrained.read_bytes())

    def version(p: dict) -> None:
        p["format_version"] = FORMAT_VERSION + 1

    def anchors(p: dict) -> None:
        p["model"]["anchors"] = p["model"]["anchors"][:-1]

    def layout(p: dict) -> None:
        for key in ("anchors", "norm_mean", "norm_std"):
            p["model"][key] = p["model"][key][..., :-1]

    def kind(p: dict) -> None:
        p["kind"] = "finetune"

    def exploit(p: dict) -> None:
        p["model"]["anchors"] = _Exploit(tmp / "pwned")

    for name, edit in (
        ("v2", version),
        ("anchors", anchors),
        ("layout", layout),
        ("finetune_kind", kind),
        ("evil", exploit),
    ):
        paths[name] = _edit_checkpoint(pretrained, tmp / f"{name}.pt", edit)
    paths["cut"] = tmp / "cut.pt"
    paths["cut"].write_bytes(pretrained.read_bytes()[:2000])
    paths["random_ckpt"] = tmp / "random.pt"
    paths["random_ckpt"].write_bytes(np.random.default_rng(0).bytes(5000))
    paths["json_ckpt"] = tmp / "text.pt"
    paths["json_ckpt"].write_text('{"kind": "pretrain", "model": {}}')
    paths["empty_yaml"] = tmp / "blank.yaml"
    paths["empty_yaml"].write_text("")
    paths["reversed_yaml"] = tmp / "reversed.yaml"
    paths["reversed_yaml"].write_text("lead_gap: [100.0, 60.0]\n")
    paths["results"] = tmp / "results.json"
    paths["results"].write_text(json.dumps({"planner": "expert", "results": {}}))
    paths["bad_sweep"] = tmp / "sweep.yaml"
    paths["bad_sweep"].write_text(
        f"out: {tmp}/sweep_out\npipeline: configs/tiny/quickstart.yaml\nvariants:\n  ok: []\n"
        "  heldout: ['finetune.env.families=[oncoming-hard]', 'finetune.env.weights=[1.0]']\n"
        "seeds: [0]\n"
    )
    paths["pre_run"] = tmp / "pre_run"
    cfg = load_config(PretrainConfig, TINY_PRETRAIN, [f"data={demos}", f"out={paths['pre_run']}"])
    save_config(cfg, paths["pre_run"])
    (paths["pre_run"] / "checkpoints").mkdir()
    (paths["pre_run"] / "checkpoints" / "last.pt").write_bytes(pretrained.read_bytes())
    return paths


def _tree_hashes(*roots: Path) -> dict[str, str]:
    """Every file under the roots, by content: what no bad input may change."""
    return {
        str(p): hashlib.sha256(p.read_bytes()).hexdigest()
        for root in roots
        for p in sorted(root.rglob("*") if root.is_dir() else [root])
        if p.is_file()
    }


def _assert_one_line(result: Result, expected: str) -> None:
    lines = result.stderr.strip().splitlines()
    assert "Traceback" not in result.stderr, result.stderr
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert expected in lines[0]


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_fails_in_one_line(server, bad_inputs, case, tmp_path):
    argv, expected = BAD_INPUTS[case]
    kept = (bad_inputs["tmp"], bad_inputs["demos"], bad_inputs["ckpt"])
    before = _tree_hashes(*kept)
    result = server.run(*(a.format(**bad_inputs, out=tmp_path / "out") for a in argv), timeout=60)
    _assert_one_line(result, expected)
    assert not (bad_inputs["tmp"] / "pwned").exists(), "a checkpoint ran code on load"
    assert _tree_hashes(*kept) == before, "a bad input changed an existing file"
    assert not (tmp_path / "out").exists(), "a refused run left an output behind"


def test_bad_input_fails_in_one_line_in_a_fresh_interpreter(bad_inputs, tmp_path):
    """Nothing printed while the heaviest script imports joins the error line."""
    argv, expected = BAD_INPUTS["init of another format version"]
    script, *args = (a.format(**bad_inputs, out=tmp_path / "out") for a in argv)
    command = [sys.executable, str(ROOT / "scripts" / script), *args]
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=120)
    _assert_one_line(Result(done.returncode, done.stdout, done.stderr), expected)
