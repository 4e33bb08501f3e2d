"""The user's flow end to end on tiny configs: collect -> pretrain -> aggregate -> fine-tune ->
evaluate."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from cli import run_script as _run

# the module-scoped fixtures are built once per process: its tests share one xdist worker
pytestmark = pytest.mark.xdist_group("pipeline")


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory) -> Path:
    """The quickstart script on the tiny config: every stage in one run directory."""
    run = tmp_path_factory.mktemp("pipeline")
    result = _run("quickstart.py", "--config", "configs/tiny/quickstart.yaml", f"out={run}")
    assert "finetuned" in result.stdout and "| oncoming |" in result.stdout
    return run


def test_rerun_skips_finished_stages(pipeline):
    result = _run("quickstart.py", "--config", "configs/tiny/quickstart.yaml", f"out={pipeline}")
    assert "demos:" not in result.stdout  # nothing collected again
    assert "pretrain:" not in result.stderr  # no training progress bar either


def test_every_stage_leaves_its_artifacts(pipeline):
    meta = json.loads((pipeline / "demos" / "meta.json").read_text())
    assert meta["episodes"] == 6 and meta["frames"] > 0
    assert {p.name for p in (pipeline / "eval").glob("*.json")} == {
        "expert.json",
        "pretrained.json",
        "finetuned.json",
    }
    assert set(json.loads((pipeline / "timings.json").read_text())) == {
        "collect",
        "pretrain",
        "dagger",
        "finetune",
        "evaluate",
        "report",
    }
    rounds = json.loads((pipeline / "dagger" / "rounds.json").read_text())
    assert [r["round"] for r in rounds] == [0]
    aggregated = pipeline / "dagger" / "checkpoints" / "best.pt"
    pretrained = json.loads((pipeline / "eval" / "pretrained.json").read_text())
    assert pretrained["planner"] == str(aggregated)
    assert pretrained["kernels"] == torch.backends.cpu.get_cpu_capability()
    for stage in ("pretrain", "finetune"):
        run = pipeline / stage
        assert (run / "config.yaml").is_file()
        assert (run / "checkpoints" / "last.pt").is_file()
        assert (run / "checkpoints" / "best.pt").is_file()
        assert list((run / "tensorboard").iterdir())


def test_evaluate_a_finetuned_checkpoint(pipeline):
    out = pipeline / "eval.json"
    result = _run(
        "evaluate.py",
        "--checkpoint",
        str(pipeline / "finetune" / "checkpoints" / "best.pt"),
        "--scenarios",
        "oncoming",
        "--episodes",
        "1",
        "--out",
        str(out),
    )
    assert "| oncoming |" in result.stdout
    results = json.loads(out.read_text())["results"]
    assert results["oncoming"]["episodes"] == 1
    assert 0.0 <= results["oncoming"]["success_rate"] <= 100.0
