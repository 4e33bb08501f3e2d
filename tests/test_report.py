"""Reports: the plan drawn on frames, the stacked episode GIF, report.md from results and event
files, a fine-tuned checkpoint's lineage, the hooks in scripts/evaluate.py and scripts/report.py."""

from __future__ import annotations

import json
import runpy
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
import torch
from PIL import Image
from torch.utils.tensorboard import SummaryWriter

from envs.baselines import eager_planner, expert_planner
from envs.metrics import EpisodeMetrics
from envs.rollout import write_gif
from envs.seeds import seeds
from envs.wrappers import PLAN_COLOR, draw_path, make_plan_env
from rl_bridge.checkpoint import Checkpoint, save_checkpoint
from rl_bridge.errors import UserError
from rl_bridge.report import (
    LABEL_HEIGHT,
    RecordedEpisode,
    build_report,
    choose_seed,
    compose_frames,
    episode_gif,
    gif_times,
    lineage,
    load_result,
    planner_labels,
    read_scalars,
    run_dir,
)

ROOT = Path(__file__).resolve().parents[1]
SEED = seeds("eval", 1)[0]


def _summary(success: float) -> dict[str, float]:
    return {
        "success_rate": success,
        "driving_score": 80.0,
        "route_completion": 90.0,
        "collision_rate": 100.0 - success,
        "rear_end_rate": 0.0,
        "head_on_rate": 100.0 - success,
        "other_collision_rate": 0.0,
        "offroad_rate": 0.0,
        "timeout_rate": 0.0,
        "efficiency": 70.0,
        "comfort": 95.0,
        "oncoming_time": 2.0,
        "min_ttc": 3.0,
        "episodes": 4,
    }


def _metrics(success: bool, duration: float) -> EpisodeMetrics:
    return EpisodeMetrics(
        "oncoming",
        SEED,
        success,
        not success,
        False,
        False,
        100.0,
        100.0,
        80.0,
        99.0,
        0.0,
        9.0,
        duration,
        0,
    )


def _has_color(frame: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    return (frame == np.array(color, dtype=np.uint8)).all(axis=-1)


def test_draw_path_draws_the_polyline_and_its_points():
    frame = np.zeros((20, 40, 3), dtype=np.uint8)
    drawn = draw_path(frame, np.array([[2, 10], [20, 10], [36, 10]]), PLAN_COLOR)
    assert _has_color(drawn, PLAN_COLOR)[10, 2:37].all()
    assert not frame.any(), "the input frame is left alone"


def test_recorded_frames_show_the_tracked_plan():
    recordings = {}
    for draw in (False, True):
        env = make_plan_env("oncoming", record_frames=True, draw_plan=draw)
        planner = eager_planner()
        obs, _ = env.reset(seed=SEED)
        env.step(planner(obs, env))
        recordings[draw] = env.frames
        env.close()
    plain, drawn = recordings[False], recordings[True]
    assert len(plain) == len(drawn) == 6  # the reset frame and 5 control steps
    assert np.array_equal(plain[0], drawn[0]), "no plan before the first step"
    for a, b in zip(plain[1:], drawn[1:], strict=True):
        assert a.shape == b.shape and not np.array_equal(a, b)
        mask = _has_color(b, PLAN_COLOR)
        assert mask.sum() > 100 and not _has_color(a, PLAN_COLOR).any()
    cols = np.nonzero(_has_color(drawn[1], PLAN_COLOR))[1]
    assert cols.max() - cols.min() > 150, "a 50 m path spans ~200 px at 4 px/m"


def test_compose_frames_stacks_in_sync_and_holds_the_end():
    short = RecordedEpisode(
        "a", [np.full((8, 30, 3), i, np.uint8) for i in range(3)], _metrics(False, 0.2)
    )
    long = RecordedEpisode(
        "b", [np.full((8, 30, 3), 100 + i, np.uint8) for i in range(6)], _metrics(True, 0.5)
    )
    times = gif_times([3, 6])
    assert times == [0, 2, 4, 5] and gif_times([3, 5]) == [0, 2, 4]
    frames = compose_frames([short, long], [0, 5])
    assert frames[0].shape == (2 * (LABEL_HEIGHT + 8), 30, 3)
    second_panel = LABEL_HEIGHT + 8 + LABEL_HEIGHT
    assert (frames[1][LABEL_HEIGHT : LABEL_HEIGHT + 8] == 2).all(), "finished episode holds"
    assert (frames[1][second_panel:] == 105).all()


def test_episode_gif_of_two_planners_on_a_seed_where_they_differ(tmp_path):
    g = episode_gif([("expert", "expert"), ("eager", "eager")], tmp_path, "oncoming", search=2)
    assert g.gif.name == f"episode_oncoming_{SEED}.gif" and g.seed == SEED and "differ" in g.why
    assert [o.split()[0] for _, o in g.outcomes] == ["success", "collision"]
    gif = iio.imread(g.gif, index=None)
    lengths = [round(float(o.split()[-2]) * 10) + 1 for _, o in g.outcomes]  # 10 Hz control
    assert gif.shape == (len(gif_times(lengths)), 2 * (LABEL_HEIGHT + 160), 800, 3)
    assert Image.open(g.still).size == (800, 2 * (LABEL_HEIGHT + 160))


def test_a_gif_of_few_colours_keeps_every_pixel_and_one_of_many_is_still_written(tmp_path):
    rng = np.random.default_rng(0)
    palette = rng.integers(0, 256, (200, 3), dtype=np.uint8)
    frames = [palette[rng.integers(0, 200, (12, 20))] for _ in range(5)]
    write_gif(tmp_path / "few.gif", frames, every=2, last_ms=900)
    assert (iio.imread(tmp_path / "few.gif", index=None) == np.stack(frames[::2])).all()
    with Image.open(tmp_path / "few.gif") as gif:
        gif.seek(gif.n_frames - 1)
        assert gif.info["duration"] == 900
    noise = [rng.integers(0, 256, (12, 20, 3), dtype=np.uint8) for _ in range(3)]
    write_gif(tmp_path / "many.gif", noise, every=1)  # 720 colours: Pillow quantizes each
    assert iio.imread(tmp_path / "many.gif", index=None).shape == (3, 12, 20, 3)


def test_episode_gif_falls_back_to_the_first_seed(tmp_path):
    g = episode_gif([("eager", "eager"), ("eager", "eager")], tmp_path, "oncoming", search=2)
    assert g.seed == SEED and "agree" in g.why


class _Scripted:
    """A planner that drives its n-th episode with the n-th of the given planners."""

    def __init__(self, *planners) -> None:
        self.planners, self.episode = planners, -1

    def reset(self) -> None:
        self.episode += 1

    def __call__(self, obs, env):
        return self.planners[self.episode](obs, env)


def _pretrained_finetuned_reference():
    """Seed 0: both learned planners fail (the reference succeeds); seed 1: only the second."""
    eager, expert = eager_planner(), expert_planner()
    return [_Scripted(eager, eager), _Scripted(eager, expert), expert_planner()]


def test_featured_seed_is_where_the_pretrained_fails_and_the_finetuned_succeeds():
    first_two = seeds("eval", 2)
    seed, why = choose_seed(
        _pretrained_finetuned_reference(), "oncoming", first_two, 5, improved=(0, 1)
    )
    assert seed == first_two[1] and "pretrained planner fails and the fine-tuned succeeds" in why
    seed, why = choose_seed(_pretrained_finetuned_reference(), "oncoming", first_two, 5)
    assert seed == first_two[0] and "differ" in why


def test_featured_seed_falls_back_to_differing_outcomes():
    first_two = seeds("eval", 2)
    planners = [expert_planner(), eager_planner()]  # the "fine-tuned" one never succeeds
    seed, why = choose_seed(planners, "oncoming", first_two, 5, improved=(0, 1))
    assert seed == first_two[0] and "differ" in why and "on none of them" in why


def _write_events(run: Path, scalars: dict[str, list[float]]) -> None:
    writer = SummaryWriter(str(run / "tensorboard"))
    for tag, values in scalars.items():
        for step, v in enumerate(values):
            writer.add_scalar(tag, v, step * 10)
    writer.close()


def _results(path: Path, planner: str, success: float) -> Path:
    payload = {
        "planner": planner,
        "wall_s": 3.0,
        "results": {"clear": _summary(100.0), "oncoming": _summary(success)},
    }
    path.write_text(json.dumps(payload))
    return path


def test_report_from_results_and_event_files(tmp_path):
    pre, ft = tmp_path / "pretrain", tmp_path / "finetune"
    _write_events(
        pre, {"losses/total": [3.0, 2.0, 1.5], "val/ade": [2.0, 1.0], "val/fde": [4.0, 2.0]}
    )
    _write_events(
        ft,
        {
            "train/episode_return": list(np.linspace(0, 5, 40)),
            "train/success": [0, 0.5],
            "losses/loss_il": [1.0, 0.9],
        },
    )
    assert read_scalars(ft / "tensorboard")["train/success"][1].tolist() == [0.0, 0.5]
    evals = [
        load_result(_results(tmp_path / "ft.json", str(ft / "checkpoints" / "best.pt"), 75.0)),
        load_result(_results(tmp_path / "eager.json", "eager", 100.0)),
    ]
    report = build_report(tmp_path / "report", evals, [pre, ft, tmp_path / "empty"])
    text = report.read_text()
    rows = [line for line in text.splitlines() if line.startswith("| oncoming |")]
    assert rows == [
        "| oncoming | eager (rule-based) | 100.0 | 80.0 | 0.0 | 0.0 | 0.0 | 0.0 | 70.0 | 95.0 "
        "| 4 |",
        "| oncoming | checkpoint finetune/best | 75.0 | 80.0 | 25.0 | 0.0 | 25.0 | 0.0 | 70.0 "
        "| 95.0 | 4 |",
    ]
    assert "No TensorBoard scalars in" in text
    assert f"](episode_oncoming_{SEED}.gif)" in text, "the missing checkpoint left out of the GIF"
    assert "- eager (rule-based): collision" in text
    for png in ("success.png", "curves_pretrain.png", "curves_finetune.png"):
        assert f"]({png})" in text
        assert Image.open(report.parent / png).size[0] > 300


def test_labels_of_clashing_checkpoints_grow_until_unique():
    labels = planner_labels(
        {"a/pilot/pre/checkpoints/best.pt": "pretrain", "b/pre/checkpoints/best.pt": "pretrain"}
    )
    assert list(labels.values()) == ["pretrained (IL) pilot/pre/best", "pretrained (IL) b/pre/best"]


def test_a_bad_results_file_names_itself(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(UserError, match=r"bad\.json is not an evaluation result"):
        load_result(bad)


def test_lineage_of_a_finetuned_checkpoint(tmp_path):
    pre = save_checkpoint(
        tmp_path / "pre" / "checkpoints" / "best.pt", Checkpoint("pretrain", {}, {})
    )
    ft = save_checkpoint(
        tmp_path / "ft" / "checkpoints" / "best.pt", Checkpoint("finetune", {}, {"init": str(pre)})
    )
    (tmp_path / "ft" / "tensorboard").mkdir()
    assert lineage(str(ft)) == [str(pre), str(ft)]
    assert lineage(str(pre)) == [str(pre)] and lineage("expert") == ["expert"]
    assert run_dir(str(ft)) == tmp_path / "ft" and run_dir(str(pre)) is None


def _script(monkeypatch: pytest.MonkeyPatch, script: str, *args: str) -> None:
    """Run a script's ``__main__`` in this process: the CLI wiring without a fresh interpreter."""
    monkeypatch.setattr(sys, "argv", [script, *args])
    runpy.run_path(str(ROOT / "scripts" / script), run_name="__main__")


def test_evaluate_writes_a_report_next_to_its_json(tmp_path, monkeypatch):
    out = tmp_path / "eager.json"
    _script(
        monkeypatch,
        "evaluate.py",
        "--policy",
        "eager",
        "--scenarios",
        "oncoming",
        "--episodes",
        "1",
        "--workers",
        "1",
        "--out",
        str(out),
    )
    report = tmp_path / "eager_report" / "report.md"
    text = report.read_text()
    assert "| oncoming | eager (rule-based) |" in text
    assert (report.parent / f"episode_oncoming_{SEED}.gif").stat().st_size > 0


def test_evaluate_seed_offset_picks_other_episodes(tmp_path, monkeypatch):
    """--seed-offset k evaluates the eval seeds from the k-th on: other episodes, other metrics."""
    results = []
    for i, offset in enumerate(("0", "1", "0")):
        out = tmp_path / f"expert_{i}_{offset}.json"
        args = ["--policy", "expert", "--scenarios", "clear", "--episodes", "1", "--workers", "1"]
        _script(monkeypatch, "evaluate.py", *args, "--seed-offset", offset, "--out", str(out))
        payload = json.loads(out.read_text())
        assert payload["seed_offset"] == int(offset)
        assert payload["kernels"] == torch.backends.cpu.get_cpu_capability()
        results.append(payload["results"]["clear"])
    assert results[0] == results[2] and results[0] != results[1]


def test_report_script_combines_results(tmp_path, monkeypatch):
    a = _results(tmp_path / "a.json", "expert", 100.0)
    b = _results(tmp_path / "b.json", "keep", 0.0)
    _script(
        monkeypatch,
        "report.py",
        "--results",
        str(a),
        str(b),
        "--out",
        str(tmp_path / "r"),
        "--no-gif",
    )
    text = (tmp_path / "r" / "report.md").read_text()
    assert "| clear | expert (rule-based) |" in text and "| clear | keep (rule-based) |" in text
