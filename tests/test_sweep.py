"""The sweep runner on the tiny sweep (2 variants x 2 seeds): shared stages, resuming after an
interruption, and an aggregate that matches the per-run results."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.config import load_config
from rl_bridge.errors import ConfigError, UserError
from rl_bridge.pipeline import run_stage
from rl_bridge.report.curves import read_scalars
from rl_bridge.report.sweep import (
    aggregate_runs,
    bootstrap_interval,
    seed_curves,
    summary_table,
    sweep_cost_s,
    write_sweep_report,
)
from rl_bridge.report.sweep_runs import load_runs
from rl_bridge.sweep import SweepConfig, plan_sweep, run_sweep
from rl_bridge.sweep.ledger import record as ledger_record
from rl_bridge.sweep.ledger import record_path
from rl_bridge.sweep.local import restore_runs, sweep_status
from rl_bridge.sweep.plan import _content

# the module-scoped fixtures are built once per process: its tests share one xdist worker
pytestmark = pytest.mark.xdist_group("sweep")

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "sweeps" / "tiny.yaml"


def _cfg(out: Path, *overrides: str) -> SweepConfig:
    return load_config(SweepConfig, TINY, [f"out={out}", *overrides])


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> tuple[Path, list[tuple[str, str]]]:
    """The tiny sweep, interrupted in its first fine-tuning (after one of its two iterations),
    then run again; returns its directory and the stages the second pass ran."""
    out = tmp_path_factory.mktemp("sweep")
    cfg = _cfg(out)

    def interrupting(name, stage_cfg):
        if name == "finetune":
            half = replace(stage_cfg.collector, total_frames=stage_cfg.collector.frames_per_batch)
            run_stage(name, replace(stage_cfg, collector=half))
            raise KeyboardInterrupt
        run_stage(name, stage_cfg)

    with pytest.raises(KeyboardInterrupt):
        run_sweep(cfg, runner=interrupting, log=lambda line: None)
    ran = []

    def recording(name, stage_cfg):
        ran.append((name, Path(stage_cfg.out).name))
        run_stage(name, stage_cfg)

    run_sweep(cfg, runner=recording, log=lambda line: None)
    return out, ran


def test_stages_with_one_config_run_once(sweep):
    out, _ = sweep
    stages = {p.name: len(list(p.iterdir())) for p in (out / "stages").iterdir()}
    # 2 seeds: 2 demonstration sets and 2 pretrainings serve both variants; 4 fine-tunings;
    # evaluations: 2 pretrained + 4 fine-tuned planners
    assert stages == {"collect": 2, "pretrain": 2, "finetune": 4, "eval": 6}
    runs = {(r.variant, r.seed): r for r in plan_sweep(_cfg(out))}
    for seed in (0, 1):
        a, b = runs[("il1", seed)], runs[("il0", seed)]
        assert [s.key for s in a.stages[:2]] == [s.key for s in b.stages[:2]]
        assert a.stages[2].key != b.stages[2].key
    assert runs[("il1", 0)].stages[0].key != runs[("il1", 1)].stages[0].key


def test_rerun_resumes_the_interrupted_stage_and_skips_finished_ones(sweep):
    out, ran = sweep
    # run 1 (seed 0) stopped in fine-tuning: its demos and pretraining are not redone, seed 1's
    # are run once for both variants
    names = [name for name, _ in ran]
    assert names == ["finetune", "collect", "pretrain", "finetune", "finetune", "finetune"]
    first = plan_sweep(_cfg(out))[0]
    assert ran[0][1] == first.stages[-1].key and ran[1][1] != first.stages[0].key
    first_ft = first.stages[-1]
    ckpt = load_checkpoint(first_ft.out / "checkpoints" / "last.pt")
    assert ckpt.counters == {"iteration": 2, "frames": 64}  # one more iteration, not a restart
    ran.clear()
    run_sweep(_cfg(out), runner=lambda n, c: ran.append(n), log=lambda line: None)
    assert ran == []  # a finished sweep runs nothing


def test_every_run_has_a_manifest_and_the_aggregate_matches_it(sweep):
    out, _ = sweep
    report = write_sweep_report(out)
    agg = json.loads((out / "report" / "results.json").read_text())
    assert agg == aggregate_runs(load_runs(out))
    assert list(agg) == ["il1", "il0"]
    for variant, v in agg.items():
        assert v["seeds"] == [0, 1] and v["finetune_plans"] == 64
        for seed in (0, 1):
            run_dir = out / "runs" / variant / f"seed_{seed}"
            manifest = json.loads((run_dir / "run.json").read_text())
            for planner, path in manifest["eval"].items():
                results = json.loads(Path(path).read_text())["results"]
                for family, summary in results.items():
                    cell = v["planners"][planner][family]
                    for metric in ("success_rate", "rear_end_rate", "head_on_rate"):
                        assert cell[metric]["per_seed"][str(seed)] == summary[metric]
                    assert cell["episodes_per_seed"] == [2, 2]
        cell = v["planners"]["finetuned"]["clear"]["driving_score"]
        assert cell["mean"] == pytest.approx(np.mean(list(cell["per_seed"].values())))
    text = report.read_text()
    assert "| clear | il0 | finetuned |" in text and "h of wall time" in text
    # the summary names the imitation planner both variants share once, each fine-tuned one apart
    summary = [line for line in text.splitlines() if line.startswith("| il")]
    assert [line.split(" | ")[0] for line in summary[:3]] == [
        "| il1 = il0, pretrained",
        "| il1, finetuned",
        "| il0, finetuned",
    ]
    assert (out / "report" / "curves.png").is_file()


def test_a_cells_interval_does_not_depend_on_the_other_cells(sweep):
    out, _ = sweep
    runs = load_runs(out)
    whole = aggregate_runs(runs)
    alone = aggregate_runs([r for r in reversed(runs) if r.variant == "il0"])
    assert alone["il0"]["planners"] == whole["il0"]["planners"]
    assert all(r.curves for r in runs)  # the validation curves, read with the run


def test_fine_tuning_wall_time_is_the_runs_own_clock(sweep):
    out, _ = sweep
    first = next(r for r in load_runs(out) if (r.variant, r.seed) == ("il1", 0))
    steps, elapsed = read_scalars(first.finetune_dir / "tensorboard")["time/elapsed_s"]
    # one iteration in the interrupted session, one after the resume; the run's clock carries on
    # over a resume (tests/test_learner.py), the stage timer of the last session does not
    assert list(steps) == [32, 64] and first.finetune_wall_s == elapsed[-1]


def test_bootstrap_interval_matches_the_binomial_error_of_one_seed():
    rng = np.random.default_rng(1)
    lo, hi = bootstrap_interval([50.0], [200], rng)
    half = 1.96 * 100 * np.sqrt(0.25 / 200)  # normal approximation, 6.9 points
    assert lo == pytest.approx(50 - half, abs=1.0) and hi == pytest.approx(50 + half, abs=1.0)
    lo, hi = bootstrap_interval([90.0, 90.0, 90.0], None, rng)
    assert lo == hi == 90.0  # seeds only: identical seeds leave no spread
    lo, hi = bootstrap_interval([80.0, 90.0, 100.0], None, rng)
    assert 80.0 <= lo < 90.0 < hi <= 100.0


def test_bad_sweeps_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="'variants'"):
        plan_sweep(load_config(SweepConfig, None, [f"out={tmp_path}"]))
    with pytest.raises(ConfigError, match=r"variant 'bad'.*finetune\.loss\.il_cof"):
        plan_sweep(_cfg(tmp_path, "variants={bad: [finetune.loss.il_cof=0]}"))
    with pytest.raises(ConfigError, match="'seeds'"):
        plan_sweep(_cfg(tmp_path, "seeds=[1,1]"))


def test_only_picks_variants_without_changing_their_runs(tmp_path):
    """A sweep run in parts, one variant at a time, plans each run as the whole sweep does, so
    its stages and ledger records are the whole sweep's."""
    cfg = _cfg(tmp_path)
    whole = [r for r in plan_sweep(cfg) if r.variant == "il0"]
    part = plan_sweep(replace(cfg, only=["il0"]))
    assert [r.label for r in part] == [r.label for r in whole] == ["il0 seed 0", "il0 seed 1"]
    for a, b in zip(part, whole, strict=True):
        assert [s.key for s in a.stages] == [s.key for s in b.stages]
        assert a.evals == b.evals
    with pytest.raises(ConfigError, match=r"'only'.*\['il2'\].*allowed: il1, il0"):
        plan_sweep(replace(cfg, only=["il2"]))


def test_a_seed_means_a_run(sweep, tmp_path):
    """The same fine-tuning config and seed, run again, ends with identical weights."""
    out, _ = sweep
    stage = next(r for r in plan_sweep(_cfg(out)) if r.label == "il0 seed 1").stages[-1]
    assert stage.cfg.seed == 1
    run_stage("finetune", replace(stage.cfg, out=str(tmp_path / "again")))
    a = load_checkpoint(stage.out / "checkpoints" / "last.pt").model
    b = load_checkpoint(tmp_path / "again" / "checkpoints" / "last.pt").model
    for net in ("planner", "critic"):
        assert a[net].keys() == b[net].keys()
        for key in a[net]:
            assert torch.equal(a[net][key], b[net][key]), (net, key)


def test_where_a_stage_runs_does_not_make_it_another_stage(tmp_path):
    cfg = _cfg(tmp_path)
    moved = ["finetune.device=auto", "finetune.collector.backend=ray",
             "finetune.collector.ray.address=auto"]  # fmt: skip
    keys = [
        [s.key for s in plan_sweep(replace(cfg, overrides=[*cfg.overrides, *extra]))[0].stages]
        for extra in ([], moved, ["finetune.optim.epochs=3"])
    ]
    assert keys[0] == keys[1]  # a run begun here can be finished on a cluster
    assert keys[0][:2] == keys[2][:2] and keys[0][2] != keys[2][2]


def test_an_option_at_its_value_from_before_it_existed_keeps_the_stage_key(tmp_path):
    """A pretraining run before `ego_motion_swap` existed swapped nothing, so its stage is the
    one at 0.0 (its stored key was computed without the field); 0.3 is another stage."""
    cfg = _cfg(tmp_path)
    old, new = (
        plan_sweep(replace(cfg, overrides=[*cfg.overrides, f"pretrain.ego_motion_swap={v}"]))[0]
        for v in (0.0, 0.3)
    )
    assert "ego_motion_swap" not in _content(old.config.pretrain)
    assert "ego_motion_swap" in _content(new.config.pretrain)
    assert old.stages[0].key == new.stages[0].key  # the same demonstrations
    assert old.stages[1].key != new.stages[1].key  # another pretraining


def test_an_edited_scenario_file_makes_the_stages_that_read_it_new(tmp_path):
    """Keys hash a family's definition, not its path: a user's family copied to another
    directory is the same stage, the copy edited is another one for every stage reading it
    (fine-tuning, the evaluation) and the same for the ones that do not (collection)."""
    text = (ROOT / "configs" / "scenarios" / "oncoming.yaml").read_text()
    text = text.replace("name: oncoming", "name: mine")
    assert "lead_speed: [6.0, 10.0]" in text
    edits = {"a": text, "b": text, "edited": text.replace("[6.0, 10.0]", "[8.0, 9.0]")}
    for where, body in edits.items():
        (tmp_path / where).mkdir()
        (tmp_path / where / "mine.yaml").write_text(body)
    cfg = _cfg(tmp_path / "out")

    def planned(where: str):
        family = str(tmp_path / where / "mine.yaml")
        over = [f"finetune.env.families=[{family}, clear]", "finetune.env.weights=[0.5, 0.5]"]
        run_cfg = replace(cfg, overrides=[*cfg.overrides, *over])
        run = plan_sweep(replace(run_cfg, eval=replace(cfg.eval, families=[family, "clear"])))[0]
        return [s.key for s in run.stages], run.evals["finetuned"][1].name.split("-")[1]

    base, moved, edited = (planned(where) for where in edits)
    assert moved == base
    assert edited[0][:2] == base[0][:2]  # collection and pretraining read demo families only
    assert edited[0][2] != base[0][2]  # fine-tuning trains on it
    assert edited[1] != base[1]  # and the evaluation drives it


def test_a_run_that_clones_first_evaluates_its_cloned_start(tmp_path):
    """A Gaussian run warm-started by behaviour cloning is evaluated twice, its bc.pt beside its
    fine-tuned planner; one from scratch, and the bridge, once. Neither Gaussian waits for a
    pretraining it does not use: its fine-tuning hangs on the demonstrations alone."""
    variants = {
        "bc": ["finetune.policy=gaussian", "finetune.gaussian.bc_epochs=2"],
        "scratch": ["finetune.policy=gaussian"],
    }
    runs = plan_sweep(replace(_cfg(tmp_path), variants=variants | {"il1": []}, seeds=[0]))
    evals = {r.variant: r.evals for r in runs}
    assert set(evals["bc"]) == {"bc", "finetuned"}
    assert evals["bc"]["bc"][0].endswith("checkpoints/bc.pt")
    assert set(evals["scratch"]) == {"finetuned"}
    assert set(evals["il1"]) == {"pretrained", "finetuned"}
    stages = {r.variant: {s.name: s for s in r.stages} for r in runs}
    assert list(stages["scratch"]) == ["collect", "finetune"]
    assert list(stages["il1"]) == ["collect", "pretrain", "finetune"]
    scratch, bridge = stages["scratch"]["finetune"], stages["il1"]["finetune"]
    assert scratch.cfg.init is None and bridge.cfg.init.endswith("best.pt")
    assert stages["bc"]["collect"].key == stages["il1"]["collect"].key
    cfg = _cfg(tmp_path)
    edited = replace(cfg, overrides=[*cfg.overrides, "pretrain.optim.lr=1e-4"])
    edited = {
        r.variant: r
        for r in plan_sweep(replace(edited, variants=variants | {"il1": []}, seeds=[0]))
    }
    for variant in variants:  # a pretraining change leaves the Gaussians' runs as they are
        assert edited[variant].stages[-1].key == stages[variant]["finetune"].key
    assert edited["il1"].stages[-1].key != bridge.key


class StageRanError(Exception):
    """A stage was run where none should have been."""


def _refuse(name, stage_cfg):
    raise StageRanError(name)


def test_a_ledger_restores_finished_runs_without_their_stages(sweep, tmp_path):
    out, _ = sweep
    ledger = tmp_path / "ledger"
    for run in plan_sweep(_cfg(out)):
        ledger_record(run, ledger)
    assert sorted(p.relative_to(ledger).as_posix() for p in ledger.rglob("*.json")) == [
        f"{v}/seed_{s}.json" for v in ("il0", "il1") for s in (0, 1)
    ]
    # a fresh directory without any stage: every run comes back from the ledger, nothing runs
    fresh = tmp_path / "fresh"
    run_sweep(_cfg(fresh, f"ledger={ledger}"), runner=_refuse, log=lambda line: None)
    assert not (fresh / "stages" / "pretrain").exists()
    # each restored evaluation names the kernels its plans ran on, as the original did
    kernels = {p.name: json.loads(p.read_text())["kernels"] for p in out.glob("stages/eval/*.json")}
    restored = {
        p.name: json.loads(p.read_text())["kernels"] for p in fresh.glob("stages/eval/*.json")
    }
    assert kernels and None not in kernels.values() and restored == kernels
    # the cost comes with the runs: every stage's own timer, each stage once
    timed = sum(json.loads(p.read_text())["wall_s"] for p in out.glob("stages/*/*/wall_s.json"))
    timed += sum(json.loads(p.read_text())["wall_s"] for p in out.glob("stages/eval/*.json"))
    old, new = load_runs(out), load_runs(fresh)
    assert sweep_cost_s(new) == pytest.approx(timed) and sweep_cost_s(old) == pytest.approx(timed)
    assert aggregate_runs(new) == aggregate_runs(old)
    tag = "eval/success_rate_clear"
    for variant, (steps, values) in seed_curves(old, tag).items():
        got_steps, got_values = seed_curves(new, tag)[variant]
        assert np.array_equal(got_steps, steps) and np.array_equal(got_values, values)
    # a record whose keys no longer match (here fine-tuning changed) is stale: the run is redone
    with pytest.raises(StageRanError, match="collect"):
        stale = _cfg(tmp_path / "stale", f"ledger={ledger}")
        stale = replace(stale, overrides=[*stale.overrides, "finetune.optim.epochs=3"])
        run_sweep(stale, runner=_refuse, log=lambda line: None)
    broken = ledger / "il1" / "seed_0.json"
    broken.write_text("{")
    with pytest.raises(UserError, match="not a readable ledger record"):
        run_sweep(_cfg(tmp_path / "again", f"ledger={ledger}"), runner=_refuse)


def _recorded(out: Path, ledger: Path) -> None:
    for run in plan_sweep(_cfg(out)):
        ledger_record(run, ledger)


def test_two_draws_of_one_stage_key_are_two_planners(sweep, tmp_path):
    """Pretraining's thread tuner or another CPU draws another planner from one stage key: the
    records of each draw come back as their own, and the summary joins no two draws in a row."""
    out, _ = sweep
    ledger = tmp_path / "ledger"
    _recorded(out, ledger)
    drawn = {}
    for seed in (0, 1):  # il0's records hold another draw of each seed's shared pretraining
        path = ledger / "il0" / f"seed_{seed}.json"
        entry = json.loads(path.read_text())
        clear = entry["evals"]["pretrained"]["results"]["clear"]
        clear["success_rate"] = drawn[seed] = 25.0 if clear["success_rate"] != 25.0 else 75.0
        path.write_text(json.dumps(entry))
    fresh = tmp_path / "fresh"
    run_sweep(_cfg(fresh, f"ledger={ledger}"), runner=_refuse, log=lambda line: None)
    agg = aggregate_runs(load_runs(fresh))
    ours = agg["il0"]["planners"]["pretrained"]["clear"]["success_rate"]["per_seed"]
    theirs = aggregate_runs(load_runs(out))["il1"]["planners"]["pretrained"]["clear"]
    assert ours == {str(s): v for s, v in drawn.items()}
    assert agg["il1"]["planners"]["pretrained"]["clear"] == theirs
    rows = [line.split(" | ")[0] for line in summary_table(agg).splitlines()[2:]]
    assert rows == [
        "| il1, pretrained",
        "| il1, finetuned",
        "| il0, pretrained",
        "| il0, finetuned",
    ]


def test_a_record_of_another_checkpoint_leaves_the_planned_file_free(sweep, tmp_path):
    """A record's evaluation of a checkpoint that is not on disk as it evaluated it (another
    file there, or a stage still to run) is restored beside the planned file, which stays free
    for the planner the sweep evaluates; the record's own checkpoint takes the planned file."""
    out, _ = sweep
    ledger = tmp_path / "ledger"
    _recorded(out, ledger)

    def restored_where(directory: Path) -> dict[str, bool]:
        runs = plan_sweep(_cfg(directory))
        restored = restore_runs(runs, ledger)
        where = {}
        for run in restored:
            manifest = json.loads((run.directory / "run.json").read_text())
            at = Path(manifest["eval"]["pretrained"])
            where[run.label] = at == run.evals["pretrained"][1]
            results = json.loads(at.read_text())["results"]
            assert (
                results
                == json.loads(record_path(run, ledger).read_text())["evals"]["pretrained"][
                    "results"
                ]
            )
        return where

    same = tmp_path / "same"  # the recorded stages on disk
    shutil.copytree(out / "stages", same / "stages", ignore=shutil.ignore_patterns("eval"))
    assert set(restored_where(same).values()) == {True}
    other = tmp_path / "other"  # seed 0's pretraining on disk is another file
    shutil.copytree(out / "stages", other / "stages", ignore=shutil.ignore_patterns("eval"))
    seed0 = plan_sweep(_cfg(other))[0]
    with open(seed0.evals["pretrained"][0], "ab") as checkpoint:
        checkpoint.write(b"another draw")
    where = restored_where(other)
    assert where == {
        "il1 seed 0": False,
        "il1 seed 1": True,
        "il0 seed 0": False,
        "il0 seed 1": True,
    }
    assert not seed0.evals["pretrained"][1].exists()
    (ledger / "il0" / "seed_1.json").unlink()  # il0 seed 1 runs here, its pretraining with it
    where = restored_where(tmp_path / "empty")
    assert where == {"il1 seed 0": True, "il1 seed 1": False, "il0 seed 0": True}


def test_a_dry_run_says_what_each_run_needs_and_writes_nothing(sweep, tmp_path):
    out, _ = sweep
    ledger = tmp_path / "ledger"
    for run in plan_sweep(_cfg(out)):
        ledger_record(run, ledger)
    assert sweep_status(_cfg(out))[-1] == "0 of 4 runs left to run"
    assert sweep_status(_cfg(out))[0].endswith("il1 seed 0: finished here")
    fresh = tmp_path / "fresh"
    lines = sweep_status(_cfg(fresh, f"ledger={ledger}"))
    assert lines[-1] == "0 of 4 runs left to run"
    assert all("in the ledger" in line for line in lines[:-1])
    (ledger / "il0" / "seed_1.json").unlink()
    lines = sweep_status(_cfg(fresh, f"ledger={ledger}"))
    assert lines[-1] == "1 of 4 runs left to run"
    assert lines[3].endswith(
        "to run: collect, pretrain, finetune, evaluate pretrained, evaluate finetuned"
    )
    assert not fresh.exists()


def test_marked_tables_are_checked_and_written_from_the_ledger(sweep, tmp_path, monkeypatch):
    """A docs table marked with its sweep, ledger and metric is the sweep report's table over
    the ledger's records: a wrong cell shows in the diff, --write mends it, and a run whose
    record is missing leaves its seed out."""
    from rl_bridge.report.sweep import summary_table
    from rl_bridge.sweep.tables import check_tables, write_tables

    monkeypatch.chdir(ROOT)
    out, _ = sweep
    ledger = tmp_path / "ledger"
    for run in plan_sweep(_cfg(out)):
        ledger_record(run, ledger)
    expected = summary_table(aggregate_runs(load_runs(out)), "success_rate", per_seed=True)
    mark = f"<!-- sweep-table {TINY} {ledger} success_rate -->"
    wrong = expected.replace(" [", " [1", 1)
    doc = tmp_path / "results.md"
    doc.write_text(f"# Results\n\n{mark}\n{wrong}\n<!-- /sweep-table -->\n\nText.\n")
    diff = check_tables(doc)
    assert f"-{wrong.splitlines()[2]}" in diff and f"+{expected.splitlines()[2]}" in diff
    write_tables(doc)
    assert check_tables(doc) == ""
    assert doc.read_text() == f"# Results\n\n{mark}\n{expected}\n<!-- /sweep-table -->\n\nText.\n"
    (ledger / "il0" / "seed_1.json").unlink()
    assert "| il0, finetuned | 1 |" in check_tables(doc)


def test_a_marked_difference_table_is_the_ledgers(sweep, tmp_path, monkeypatch):
    """``vs=VARIANT:PLANNER`` marks the table of that planner's paired differences."""
    from rl_bridge.report.differences import difference_table
    from rl_bridge.sweep.tables import check_tables, write_tables

    monkeypatch.chdir(ROOT)
    out, _ = sweep
    ledger = tmp_path / "ledger"
    for run in plan_sweep(_cfg(out)):
        ledger_record(run, ledger)
    expected = difference_table(aggregate_runs(load_runs(out)), "il1:finetuned")
    assert expected.splitlines()[0].startswith("| il1, finetuned minus | paired seeds | clear |")
    doc = tmp_path / "results.md"
    mark = f"<!-- sweep-table {TINY} {ledger} success_rate vs=il1:finetuned -->"
    doc.write_text(f"{mark}\n<!-- /sweep-table -->\n")
    assert check_tables(doc) != ""
    write_tables(doc)
    assert doc.read_text() == f"{mark}\n{expected}\n<!-- /sweep-table -->\n"


@pytest.mark.parametrize(
    "path", sorted((ROOT / "configs" / "sweeps").glob("*.yaml")), ids=lambda p: p.stem
)
def test_every_sweep_config_plans(path, tmp_path):
    """Each shipped sweep plans and passes every stage's checks (families, roles, overrides)."""
    runs = plan_sweep(load_config(SweepConfig, path, [f"out={tmp_path}"]))
    assert runs and all(run.stages for run in runs)
