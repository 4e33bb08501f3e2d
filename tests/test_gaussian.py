"""The Gaussian baseline: exact log-probs under torchrl's ClipPPOLoss, behaviour cloning, and a
fine-tuning run that evaluates and resumes like the bridge's."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from cli import run_script as _run
from synthetic import demo_frames, random_obs
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rl_bridge import keys
from rl_bridge.actor import ValueNet
from rl_bridge.checkpoint import load_checkpoint
from rl_bridge.config import to_dict
from rl_bridge.evaluate import CheckpointPlanner, load_actor
from rl_bridge.gaussian import (
    GaussianConfig,
    GaussianPolicy,
    GaussianPPOLoss,
    behaviour_cloning,
    make_actor,
)
from rl_bridge.nets import NetConfig
from rl_bridge.report import read_scalars

# the module-scoped fixtures are built once per process: its tests share one xdist worker
pytestmark = pytest.mark.xdist_group("gaussian")

NET = NetConfig(d_model=16, heads=2, time_features=8, critic_hidden=8)


def _policy(seed: int = 0) -> GaussianPolicy:
    torch.manual_seed(seed)
    return GaussianPolicy(NET, GaussianConfig(hidden=32))


def _explore(policy: GaussianPolicy, obs: torch.Tensor) -> TensorDict:
    td = TensorDict({keys.OBSERVATION: obs}, batch_size=obs.shape[:1])
    with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
        return make_actor(policy)(td)


def test_recomputed_log_probs_equal_collected():
    policy = _policy()
    td = _explore(policy, random_obs(64))
    dist = make_actor(policy).get_dist(td.clone())
    recomputed = dist.log_prob(td[keys.ACTION])
    torch.testing.assert_close(recomputed, td[keys.LOG_PROB], atol=1e-4, rtol=1e-6)
    # and by hand: Gaussian density of u = atanh(2 (plan - low) / (high - low) - 1), minus the
    # log-Jacobian of the squash, so the log-prob is the one the plan was drawn with
    loc, scale = policy(td[keys.OBSERVATION])
    y = 2 * (td[keys.ACTION] - policy.low) / (policy.high - policy.low) - 1
    u = torch.atanh(y.clamp(-1 + 1e-6, 1 - 1e-6).double())
    normal = torch.distributions.Normal(loc.double(), scale.double()).log_prob(u)
    jacobian = torch.log((policy.high - policy.low).double() / 2 * (1 - y.double().square()))
    by_hand = (normal - jacobian).sum(-1).float()
    torch.testing.assert_close(by_hand, td[keys.LOG_PROB], atol=1e-3, rtol=1e-5)


def test_the_ppo_ratio_is_one_before_an_update():
    policy = _policy()
    td = _explore(policy, random_obs(32))
    td[keys.ADVANTAGE] = torch.randn(32, 1)
    td[keys.VALUE_TARGET] = torch.randn(32, 1)
    critic = TensorDictModule(
        ValueNet(policy.encoder, NET), in_keys=[keys.OBSERVATION], out_keys=[keys.VALUE]
    )
    demo = TensorDict({keys.OBSERVATION: random_obs(8), "expert_plan": torch.rand(8, 21) * 20}, [8])
    actor = make_actor(policy)
    loss = GaussianPPOLoss(actor, critic, policy, 0.2, 0.01, 0.5, 1.0, True, lambda: demo)
    out = loss(td)
    assert float(out["approx_kl"].abs().max()) < 1e-5
    assert float(out["clip_fraction"].max()) == 0.0
    total = out["loss_objective"] + out["loss_entropy"] + out["loss_il"] + out["loss_critic"]
    total.backward()
    assert all(p.grad is not None for p in policy.parameters())


def test_median_plan_is_the_deterministic_action_and_stays_in_the_box():
    policy = _policy()
    obs = random_obs(16)
    td = TensorDict({keys.OBSERVATION: obs}, [16])
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        plan = make_actor(policy)(td)[keys.ACTION]
    torch.testing.assert_close(plan, policy.plan(obs).detach(), atol=1e-4, rtol=1e-5)
    sampled = _explore(policy, obs)[keys.ACTION]
    assert ((sampled >= policy.low) & (sampled <= policy.high)).all()


def test_behaviour_cloning_fits_the_demonstrations():
    policy = _policy()
    frames = demo_frames(256).select(keys.OBSERVATION, "expert_plan")
    cfg = GaussianConfig(hidden=32, bc_epochs=30, bc_batch=64, lr=3e-3)
    losses = behaviour_cloning(policy, frames, cfg, torch.Generator().manual_seed(0))
    assert len(losses) == 30 and losses[-1] < 0.25 * losses[0]
    assert math.isfinite(losses[-1])


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("gaussian")
    demos, pre = root / "demos", root / "pre"
    _run("collect_demos.py", "--config", "configs/tiny/collect.yaml", f"out={demos}", "workers=1")
    _run("pretrain_il.py", "--config", "configs/tiny/pretrain.yaml", f"data={demos}", f"out={pre}")
    return demos, pre / "checkpoints" / "best.pt"


def test_a_gaussian_run_trains_evaluates_and_resumes(pretrained, tmp_path):
    demos, init = pretrained
    args = ("--config", "configs/tiny/finetune.yaml", f"init={init}", f"data={demos}",
            "policy=gaussian", "gaussian.bc_epochs=2", "eval.workers=1")  # fmt: skip
    _run("finetune_rl.py", *args, f"out={tmp_path / 'g'}", "collector.total_frames=32")
    first = load_checkpoint(tmp_path / "g" / "checkpoints" / "last.pt")
    assert first.counters["frames"] == 32 and "gaussian" in first.model
    bc = load_checkpoint(tmp_path / "g" / "checkpoints" / "bc.pt")  # the cloned start, kept
    assert bc.counters["frames"] == 0
    assert isinstance(load_actor(tmp_path / "g" / "checkpoints" / "bc.pt"), GaussianPolicy)
    _run("finetune_rl.py", *args, f"out={tmp_path / 'g'}", "--resume")
    last = load_checkpoint(tmp_path / "g" / "checkpoints" / "last.pt")
    assert last.counters == {"iteration": 2, "frames": 64}
    ppo = {t for t in read_scalars(tmp_path / "g" / "tensorboard") if t.startswith("ppo/")}
    assert ppo and all(t.endswith("/plan") for t in ppo)  # one decision, named by its kit
    assert isinstance(load_actor(tmp_path / "g" / "checkpoints" / "best.pt"), GaussianPolicy)
    planner = CheckpointPlanner(tmp_path / "g" / "checkpoints" / "best.pt")
    plans = planner.plan_batch(random_obs(3).numpy())
    assert plans.shape == (3, 21)
    result = _run("evaluate.py", "--checkpoint", str(tmp_path / "g" / "checkpoints" / "best.pt"),
                  "--scenarios", "clear", "--episodes", "1", "--no-report")  # fmt: skip
    assert "| clear |" in result.stdout
    # without a pretrained checkpoint (a sweep's Gaussian skips pretraining): the default
    # encoder architecture, the demonstrations from `data`
    _run("finetune_rl.py", *args, "init=null", f"out={tmp_path / 'n'}", "collector.total_frames=32")
    alone = load_checkpoint(tmp_path / "n" / "checkpoints" / "last.pt")
    assert alone.extra["net_config"] == to_dict(NetConfig())
    assert (
        load_checkpoint(tmp_path / "g" / "checkpoints" / "last.pt").extra["net_config"]
        != (alone.extra["net_config"])
    )  # the tiny init's
