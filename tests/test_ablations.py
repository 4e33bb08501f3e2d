"""The paper's planner ablations: plain-diffusion maths, each variant's actor and training, the
sub-optimal-anchor planner, and the sweep's imitation-only and anchor-rank variants."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch
from synthetic import TINY_PLANNER, demo_frames, random_obs
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rl_bridge import keys
from rl_bridge.actor import ActorConfig, BridgeActor
from rl_bridge.bridge import VPDiffusionSchedule, bridge_step
from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.config import load_config
from rl_bridge.data import write_dataset
from rl_bridge.errors import ConfigError
from rl_bridge.evaluate import CheckpointPlanner, describe_anchors, load_actor
from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.sweep import SweepConfig, plan_sweep
from rl_bridge.train.finetune import FinetuneConfig, finetune
from rl_bridge.train.pretrain import PretrainConfig, pretrain
from rl_bridge.trajectory import PLAN_SPACES, Normalizer, geometric_to_temporal, split_plan

# the module-scoped fixtures are built once per process: its tests share one xdist worker
pytestmark = pytest.mark.xdist_group("ablations")

ROOT = Path(__file__).resolve().parents[1]
FULL = VPDiffusionSchedule(beta_d=19.9, beta_min=0.1)
# (plan space, generator) of every variant; full diffusion needs a schedule that reaches N(0, I)
VARIANTS = [
    (space, gen) for space in ("geometric", "temporal") for gen in ("bridge", "full", "truncated")
]


def _variant(space: str, generator: str) -> list[str]:
    schedule = ["planner.beta_d=19.9"] if generator != "bridge" else []
    return [f"planner.plan_space={space}", f"planner.generator={generator}", *schedule]


def _planner(space: str, generator: str, k: int = 6) -> BridgePlanner:
    torch.manual_seed(0)
    overrides = [o.removeprefix("planner.") for o in [*TINY_PLANNER, *_variant(space, generator)]]
    cfg = load_config(PlannerConfig, None, overrides)
    dim = PLAN_SPACES[space]
    return BridgePlanner(cfg, torch.randn(k, dim), Normalizer.identity(dim))


def test_diffusion_step_is_the_ddpm_posterior():
    """Against the closed forms written with alpha and sigma only (Ho et al. 2020, DDIM)."""
    t, s = 0.6, 0.45
    x0, x_t = torch.tensor([[0.7, -1.2]]), torch.tensor([[0.3, 0.5]])
    alpha = {u: FULL.alpha(u) for u in (t, s)}
    sigma2 = {u: 1.0 - alpha[u] ** 2 for u in (t, s)}
    a_ts = alpha[t] / alpha[s]
    var_ts = sigma2[t] - a_ts**2 * sigma2[s]
    mean = alpha[s] * var_ts / sigma2[t] * x0 + a_ts * sigma2[s] / sigma2[t] * x_t
    _, got_mean, got_std = bridge_step(FULL, x_t, t, s, x0, torch.zeros_like(x0), eta=1.0)
    torch.testing.assert_close(got_mean, mean)
    torch.testing.assert_close(float(got_std), (var_ts * sigma2[s] / sigma2[t]) ** 0.5)
    ddim = alpha[s] * x0 + sigma2[s] ** 0.5 * (x_t - alpha[t] * x0) / sigma2[t] ** 0.5
    _, got_ddim, _ = bridge_step(FULL, x_t, t, s, x0, torch.zeros_like(x0), eta=0.0)
    torch.testing.assert_close(got_ddim, ddim)


def test_diffusion_step_matches_monte_carlo_of_the_forward_process():
    """x_s ~ q(x_s | x_0), x_t ~ q(x_t | x_s): regressing x_s on x_t gives the step's k and std."""
    t, s, x0 = 0.5, 0.3, 0.8
    gen = torch.Generator().manual_seed(0)
    n = 400_000
    _, b_s, c_s = FULL.coefficients(s)
    x_s = b_s * x0 + c_s * torch.randn(n, generator=gen, dtype=torch.float64)
    a_ts = FULL.alpha(t) / FULL.alpha(s)
    x_t = a_ts * x_s + (1 - a_ts**2) ** 0.5 * torch.randn(n, generator=gen, dtype=torch.float64)
    cov = torch.cov(torch.stack([x_s, x_t]))
    slope = float(cov[0, 1] / cov[1, 1])
    residual = float((cov[0, 0] - cov[0, 1] ** 2 / cov[1, 1]).sqrt())
    probe = torch.tensor([[0.0], [1.0]], dtype=torch.float64)
    _, mean, std = bridge_step(FULL, probe, t, s, torch.full_like(probe, x0), probe, eta=1.0)
    assert float(mean[1] - mean[0]) == pytest.approx(slope, abs=5e-3)
    assert float(std) == pytest.approx(residual, abs=5e-3)


def test_full_diffusion_needs_a_schedule_that_reaches_the_noise():
    assert FULL.alpha(1.0) < 0.01 and FULL.coefficients(1.0)[2] > 0.99
    with pytest.raises(ConfigError, match=r"planner\.beta_d.*19\.9"):
        PlannerConfig(generator="full").check()
    PlannerConfig(generator="full", beta_d=19.9).check()


@pytest.mark.parametrize(("space", "generator"), VARIANTS)
def test_each_variant_recomputes_its_log_probs_exactly(space, generator):
    planner = _planner(space, generator)
    actor = BridgeActor(planner, ActorConfig(finetune_steps=3))
    td = TensorDict({keys.OBSERVATION: random_obs(12)}, batch_size=[12])
    with set_exploration_type(ExplorationType.RANDOM):
        td = actor(td)
    assert td[keys.ACTION].shape == (12, 21)
    assert td[keys.CHAIN].shape == (12, 4, PLAN_SPACES[space])
    log_prob, entropy = actor.evaluate(td[keys.OBSERVATION], td[keys.ANCHOR], td[keys.CHAIN])
    torch.testing.assert_close(log_prob, td[keys.LOG_PROB], rtol=0, atol=1e-5)
    if generator == "full":  # no anchor decision: a constant 0 term, no entropy
        assert not log_prob[:, 0].any() and not entropy.any()
    else:
        assert (log_prob[:, 0] < 0).all()


@pytest.mark.parametrize(("space", "generator"), VARIANTS)
def test_each_deterministic_actor_is_its_planners_procedure(space, generator):
    planner = _planner(space, generator)
    obs = random_obs(5)
    action = BridgeActor(planner, ActorConfig(finetune_steps=2)).act(obs, stochastic=False)
    torch.testing.assert_close(action[keys.ACTION], planner.plan(obs), rtol=0, atol=1e-6)
    # by hand: the start's mean, then the eta = 0 chain with x0_hat from the denoiser
    ctx = planner.encode(obs)
    anchor = planner.select_anchor(ctx)
    y = planner.anchors[anchor]
    x = {"bridge": y, "full": torch.zeros_like(y), "truncated": planner.schedule.alpha(0.05) * y}
    x, cond = x[generator], y if generator == "bridge" else torch.zeros_like(y)
    for t, s in zip(planner.times[:-1], planner.times[1:], strict=True):
        x = bridge_step(planner.schedule, x, t, s, planner.denoise(ctx, x, t, cond), cond, 0.0)[0]
    # the traced plan and these eager ops round apart by float32 ulps, which 20 steps of random
    # weights amplify: over 200 draws, with AVX2 or AVX-512 kernels, up to 0.1 of the tolerance
    # (temporal plans reach tens of metres); an eta of 0.3 for 0 is 50-28,000x over it (one draw)
    tol = 1e-5 if space == "geometric" else 1e-2
    torch.testing.assert_close(planner.to_plan(x), planner.plan(obs), rtol=tol, atol=tol)


def test_temporal_plans_are_driven_through_their_path_and_mean_speed():
    """Driven at constant speed, the geometric plan of a temporal one visits its waypoints."""
    planner = _planner("temporal", "bridge")
    path, speed = split_plan(demo_frames(8)["expert_plan"])  # straight paths, 12-28 m/s
    waypoints = geometric_to_temporal(path, speed)
    plan = planner.to_plan(planner.normalize(waypoints.flatten(-2)))
    torch.testing.assert_close(plan[:, -1], speed, rtol=1e-5, atol=1e-4)
    driven = geometric_to_temporal(*split_plan(plan))
    torch.testing.assert_close(driven, waypoints, rtol=0, atol=1e-4)


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("demos") / "d", demo_frames(), {})


def _pretrain(demos: Path, out: Path, *overrides: str) -> Path:
    extra = ["optim.epochs=1", "threads=1", f"data={demos}", f"out={out}"]
    return pretrain(load_config(PretrainConfig, None, [*TINY_PLANNER, *overrides, *extra]))


@pytest.mark.parametrize(("space", "generator"), VARIANTS)
def test_each_variant_trains_and_round_trips_through_a_checkpoint(
    demos, tmp_path, space, generator
):
    best = _pretrain(demos, tmp_path, *_variant(space, generator))
    actor = load_actor(best)
    assert actor.planner.cfg.plan_space == space and actor.planner.cfg.generator == generator
    assert actor.planner.anchors.shape == (6, PLAN_SPACES[space])
    obs = random_obs(3)
    plans = CheckpointPlanner(best).plan_batch(obs.numpy())
    torch.testing.assert_close(torch.from_numpy(plans), actor.planner.plan(obs))
    # full diffusion has no classifier to score: no accuracy rather than a 0
    val = load_checkpoint(best, kind="pretrain").extra["val"]
    assert ("top1" in val and "top3" in val) == (generator != "full")


def test_planning_with_a_sub_optimal_anchor(demos, tmp_path):
    best = _pretrain(demos, tmp_path / "bridge")
    planner, obs = load_actor(best).planner, random_obs(4)
    ranked, _ = planner.plan_top_k(obs, k=3)
    for rank in (1, 2, 3):
        got = CheckpointPlanner(best, anchor_rank=rank).plan_batch(obs.numpy())
        torch.testing.assert_close(torch.from_numpy(got), ranked[:, rank - 1])
    with pytest.raises(ConfigError, match=r"anchor rank 7.*1\.\.6"):
        CheckpointPlanner(best, anchor_rank=7)
    full = _pretrain(demos, tmp_path / "full", *_variant("geometric", "full"))
    with pytest.raises(ConfigError, match="without anchors"):
        CheckpointPlanner(full, anchor_rank=2)


def test_ablation_sweep_shares_stages_and_skips_fine_tuning_where_asked(tmp_path):
    cfg = load_config(
        SweepConfig, ROOT / "configs" / "sweeps" / "ablations.yaml", [f"out={tmp_path}"]
    )
    runs = {(r.variant, r.seed): r for r in plan_sweep(cfg)}
    base, second = runs["bridge", 0], runs["bridge-anchor2", 0]
    assert [s.key for s in second.stages] == [s.key for s in base.stages if s.name != "finetune"]
    assert second.evals["pretrained"][1] != base.evals["pretrained"][1]
    assert second.eval_cfg.anchor_rank == 2 and base.eval_cfg.anchor_rank == 1
    for variant in cfg.imitation_only:
        assert [s.name for s in runs[variant, 0].stages] == ["collect", "pretrain"]
        assert list(runs[variant, 0].evals) == ["pretrained"]
    tuned = {v for v, _ in runs if v not in cfg.imitation_only}
    assert tuned == {"bridge", "full-geometric"}
    assert runs["full-geometric", 0].stages[0].key == base.stages[0].key  # one demo set per seed
    with pytest.raises(ConfigError, match="imitation_only"):
        plan_sweep(replace(cfg, imitation_only=["no-such-variant"]))


@pytest.mark.parametrize(("space", "generator"), [("temporal", "full"), ("geometric", "truncated")])
def test_a_variant_fine_tunes_with_ppo_and_its_imitation_term(demos, tmp_path, space, generator):
    init = _pretrain(demos, tmp_path / "pre", *_variant(space, generator))
    out = tmp_path / "ft"
    overrides = [f"init={init}", f"data={demos}", f"out={out}"]  # 2 iterations: critic, then both
    cfg = load_config(FinetuneConfig, ROOT / "configs" / "tiny" / "finetune.yaml", overrides)
    finetune(cfg)
    last = load_checkpoint(out / "checkpoints" / "last.pt")
    assert last.counters["frames"] == 64
    before, after = load_actor(init).planner, load_actor(out / "checkpoints" / "last.pt").planner
    assert after.cfg == before.cfg
    moved = [
        not torch.equal(a, b) for a, b in zip(before.parameters(), after.parameters(), strict=True)
    ]
    assert any(moved)
    plans = CheckpointPlanner(out / "checkpoints" / "best.pt").plan_batch(random_obs(2).numpy())
    assert plans.shape == (2, 21)


def test_anchors_are_listed_with_their_speeds(demos, tmp_path):
    best = _pretrain(demos, tmp_path / "bridge")
    planner = load_actor(best).planner
    text = describe_anchors(load_actor(best), best)
    rows = [line for line in text.splitlines()[3:] if line.startswith("| ")]
    assert len(rows) == planner.cfg.n_anchors
    speeds = [float(row.split("|")[2]) for row in rows]
    assert speeds == sorted(speeds)
    assert f"{min(speeds):.1f} .. {max(speeds):.1f} m/s" in text.splitlines()[0]
    full = _pretrain(demos, tmp_path / "full", *_variant("geometric", "full"))
    with pytest.raises(ConfigError, match="without anchors"):
        describe_anchors(load_actor(full), full)
