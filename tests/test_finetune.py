"""Choosing best.pt (only the training families count, never the held-out one, and a validation
beside training chooses as one in the training process) and the planner's optimiser groups."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch
from synthetic import demo_frames

from envs.errors import WorkerError
from rl_bridge.checkpoint import load_checkpoint, save_checkpoint
from rl_bridge.config import load_config
from rl_bridge.data import write_dataset
from rl_bridge.errors import ConfigError
from rl_bridge.nets import NetConfig
from rl_bridge.policies.bridge import actor_optimizer
from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.report import read_scalars
from rl_bridge.train.finetune import FinetuneConfig, check_config, finetune
from rl_bridge.train.pretrain import PretrainConfig, pretrain
from rl_bridge.train.validation import BackgroundValidator, EvalConfig, selection_score
from rl_bridge.trajectory import Normalizer

TINY_PRETRAIN = "configs/tiny/pretrain.yaml"
TINY_FINETUNE = "configs/tiny/finetune.yaml"


def flatten(tree: dict, prefix: str = "") -> dict[str, torch.Tensor]:
    """Every tensor of a nested state dict, by its dotted path."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out |= flatten(value, f"{prefix}{key}.")
        elif isinstance(value, torch.Tensor):
            out[f"{prefix}{key}"] = value
    return out


def test_held_out_family_never_chooses_the_checkpoint():
    results = {
        "clear": {"success_rate": 100.0},
        "oncoming": {"success_rate": 90.0},
        "oncoming-hard": {"success_rate": 0.0},
    }
    assert selection_score(results, ["oncoming", "clear", "parked"]) == 95.0
    results["oncoming-hard"]["success_rate"] = 100.0
    assert selection_score(results, ["oncoming", "clear", "parked"]) == 95.0


def test_classifier_has_its_own_learning_rate():
    planner = BridgePlanner(PlannerConfig(), torch.randn(60, 21), Normalizer.identity())
    opt = actor_optimizer(planner, 3e-5, 1e-4)
    rest, classifier = opt.param_groups
    assert (rest["lr"], classifier["lr"]) == (3e-5, 1e-4)
    assert {id(p) for p in classifier["params"]} == {id(p) for p in planner.classifier.parameters()}
    n_params = len(list(planner.parameters()))
    assert len(rest["params"]) + len(classifier["params"]) == n_params
    same = actor_optimizer(planner, 3e-5, None)
    assert [g["lr"] for g in same.param_groups] == [3e-5, 3e-5]


def test_only_the_gaussian_starts_without_a_pretrained_checkpoint():
    with pytest.raises(ConfigError, match="config key 'init': policy 'bridge'"):
        check_config(FinetuneConfig(init=None))
    check_config(FinetuneConfig(init=None, policy="gaussian"))


@pytest.fixture(scope="module")
def tiny_pretrained(tmp_path_factory) -> Path:
    """A 1-epoch planner of the tiny config's anchors and steps, with the default network: at
    the tiny network's shapes a plan's rounding depends on the rows planned beside it, at the
    default's it does not (tests/test_env_rollout.py), and evaluation relies on that."""
    root = tmp_path_factory.mktemp("pretrained")
    data = write_dataset(root / "demos", demo_frames(), {})
    net = [f"planner.net.{k}={v}" for k, v in dataclasses.asdict(NetConfig()).items()]
    overrides = [f"data={data}", f"out={root}", "optim.epochs=1", *net]
    return pretrain(load_config(PretrainConfig, TINY_PRETRAIN, overrides))


def _finetune(init: Path, out: Path, *extra: str, resume: bool = False) -> Path:
    overrides = [f"init={init}", f"out={out}", "collector.total_frames=128", "eval.every=1"]
    return finetune(load_config(FinetuneConfig, TINY_FINETUNE, [*overrides, *extra]), resume)


def test_background_validation_reads_and_chooses_as_the_training_process(
    tiny_pretrained, tmp_path, monkeypatch
):
    """4 iterations validated at each: beside training (3 in the background pool, the last
    waited for) and in the training process give the same readings at the same steps, the same
    best.pt (its generator state too) and the same training."""
    submitted = []
    submit = BackgroundValidator.submit
    monkeypatch.setattr(BackgroundValidator, "submit", lambda self: submitted.append(submit(self)))
    runs = {mode: tmp_path / mode for mode in ("true", "false")}
    for mode, out in runs.items():
        _finetune(tiny_pretrained, out, f"eval.background={mode}")
    assert len(submitted) == 4, "the background run validated in the training process"
    scalars = {mode: read_scalars(out / "tensorboard") for mode, out in runs.items()}
    evals = sorted(tag for tag in scalars["true"] if tag.startswith("eval/"))
    assert evals and evals == sorted(t for t in scalars["false"] if t.startswith("eval/"))
    for tag in evals:
        (steps, values), (steps_0, values_0) = scalars["true"][tag], scalars["false"][tag]
        assert list(steps) == list(steps_0) == [32, 64, 96, 128], tag
        assert list(values) == list(values_0), tag
    for name in ("best.pt", "last.pt"):
        ckpt, ckpt_0 = (load_checkpoint(out / "checkpoints" / name) for out in runs.values())
        assert ckpt.counters == ckpt_0.counters, name
        assert ckpt.extra["eval"] == ckpt_0.extra["eval"], name
        assert ckpt.extra["best_success"] == ckpt_0.extra["best_success"], name
        for part in ("model", "optimizer"):
            a, b = (flatten(getattr(c, part)) for c in (ckpt, ckpt_0))
            assert a.keys() == b.keys(), name
            assert all(torch.equal(a[k], b[k]) for k in a), (name, part)
        assert torch.equal(ckpt.rng["torch"], ckpt_0.rng["torch"]), name  # a resume draws alike
    assert not (runs["true"] / "checkpoints" / "validating.pt").exists()


def test_a_snapshot_left_unvalidated_is_validated_on_resume(tiny_pretrained, tmp_path):
    """An interrupted run's pending validation (its snapshot on disk) is validated when the run
    resumes: logged at its own step, and best.pt if it is the best."""
    out = tmp_path / "run"
    short = ("collector.total_frames=64", "eval.every=1000")
    _finetune(tiny_pretrained, out, *short)
    ckpts = out / "checkpoints"
    first = load_checkpoint(ckpts / "last.pt")
    left = dataclasses.replace(first, counters={"iteration": 1, "frames": 32})
    left.extra = {**left.extra, "best_success": -1.0}
    save_checkpoint(ckpts / "validating.pt", left)
    (ckpts / "best.pt").unlink()
    ckpt = load_checkpoint(ckpts / "last.pt")
    ckpt.extra = {**ckpt.extra, "best_success": -1.0}
    save_checkpoint(ckpts / "last.pt", ckpt)
    _finetune(tiny_pretrained, out, *short, resume=True)
    assert not (ckpts / "validating.pt").exists()
    steps, _ = read_scalars(out / "tensorboard")["eval/mean_success"]
    assert 32 in list(steps)
    assert load_checkpoint(ckpts / "best.pt").counters["frames"] in (32, 96)  # one more batch


def test_a_failed_background_validation_stops_in_one_line(tmp_path):
    """A validation worker's error (here: no snapshot to load) reaches the training process as
    one WorkerError that names it, instead of a hang or a traceback from another process."""
    validator = BackgroundValidator(EvalConfig(episodes=1), 5, tmp_path / "validating.pt")
    try:
        validator.submit()
        with pytest.raises(WorkerError, match=r"a validation worker failed \(CheckpointError: "):
            validator.result()
    finally:
        validator.close()
