"""The stochastic actor and its PPO loss: exact log-probs, gradients, learning, determinism."""

from __future__ import annotations

import pickle

import pytest
import torch
from synthetic import random_obs
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rl_bridge import keys
from rl_bridge.actor import ActorConfig, BridgeActor, ValueNet
from rl_bridge.gaussian import GaussianConfig
from rl_bridge.loss import BridgePPOLoss, PPOLossConfig
from rl_bridge.nets import NetConfig
from rl_bridge.policies.base import Init, KitSettings
from rl_bridge.policies.bridge import BridgePolicy
from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.trajectory import Normalizer

NET = NetConfig(d_model=16, heads=2, time_features=8, critic_hidden=8)


def _planner(n_steps: int = 5, k: int = 6, seed: int = 0) -> BridgePlanner:
    torch.manual_seed(seed)
    cfg = PlannerConfig(net=NET, n_anchors=k, n_steps=n_steps)
    return BridgePlanner(cfg, torch.randn(k, 21), Normalizer.identity())


def _explore(actor: BridgeActor, obs: torch.Tensor) -> TensorDict:
    td = TensorDict({keys.OBSERVATION: obs}, batch_size=obs.shape[:1])
    with set_exploration_type(ExplorationType.RANDOM):
        return actor(td)


@pytest.mark.parametrize(
    ("finetune_steps", "temperature"), [(5, 1.0), (2, 1.0), (5, 0.5), (5, 2.0)]
)
def test_recomputed_log_probs_equal_collected(finetune_steps, temperature):
    cfg = ActorConfig(finetune_steps=finetune_steps, anchor_temperature=temperature)
    actor = BridgeActor(_planner(), cfg)
    td = _explore(actor, random_obs(16))
    assert td[keys.CHAIN].shape == (16, finetune_steps + 1, 21)
    assert td[keys.LOG_PROB].shape == (16, finetune_steps + 1)
    log_prob, _ = actor.evaluate(td[keys.OBSERVATION], td[keys.ANCHOR], td[keys.CHAIN])
    ratio = (log_prob - td[keys.LOG_PROB]).exp()
    torch.testing.assert_close(ratio, torch.ones_like(ratio), rtol=0, atol=1e-5)


def test_collected_log_probs_are_the_gaussian_densities():
    planner = _planner()
    cfg = ActorConfig(finetune_steps=None, min_std_sample=0.0, min_std_logprob=1e-3)
    actor = BridgeActor(planner, cfg)
    td = _explore(actor, random_obs(4))
    logits = planner.anchor_logits(planner.encode(td[keys.OBSERVATION])) / cfg.anchor_temperature
    expected = torch.distributions.Categorical(logits=logits).log_prob(td[keys.ANCHOR])
    torch.testing.assert_close(td[keys.LOG_PROB][:, 0], expected)
    assert torch.equal(td[keys.CHAIN][:, 0], planner.anchors[td[keys.ANCHOR]])


def test_anchor_temperature_scales_the_logits():
    planner = _planner()
    actor = BridgeActor(planner, ActorConfig(finetune_steps=None, anchor_temperature=0.25))
    td = _explore(actor, random_obs(4))
    logits = planner.anchor_logits(planner.encode(td[keys.OBSERVATION])) / 0.25
    expected = torch.distributions.Categorical(logits=logits).log_prob(td[keys.ANCHOR])
    torch.testing.assert_close(td[keys.LOG_PROB][:, 0], expected)
    _, entropy = actor.evaluate(td[keys.OBSERVATION], td[keys.ANCHOR], td[keys.CHAIN])
    torch.testing.assert_close(entropy, torch.distributions.Categorical(logits=logits).entropy())


def test_deterministic_actor_is_the_pretrained_planner():
    planner = _planner(n_steps=6)
    obs = random_obs(8)
    for actor in (
        BridgeActor(planner, ActorConfig(finetune_steps=6)),
        BridgeActor(planner, ActorConfig(finetune_steps=3)),  # frozen copy == planner here
        BridgeActor(planner, ActorConfig(finetune_steps=6, anchor_temperature=0.3)),  # argmax
    ):
        td = actor(TensorDict({keys.OBSERVATION: obs}, [8]))  # no exploration context
        assert torch.equal(td[keys.ACTION], planner.plan(obs))
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            assert torch.equal(actor(td.clone())[keys.ACTION], planner.plan(obs))


def test_the_traced_plans_are_the_eager_ones_bit_for_bit():
    """The planner's plans and the actor's plans and samples run traces of themselves: the same
    numbers as the eager code at any batch, and the same draws from the same generator state
    (the first, tracing call included); after the tuned weights move away from the frozen
    reference (in place) and after a buffer swap; the traces stay out of pickles."""
    planner = _planner(n_steps=6).eval()
    actor = BridgeActor(planner, ActorConfig(finetune_steps=3))
    obs = random_obs(16)

    def check() -> None:
        with torch.no_grad():
            for b in (1, 5, 16):
                assert torch.equal(planner.plan(obs[:b]), planner._plan(obs[:b]))
                eager = actor.act(obs[:b], stochastic=False)[keys.ACTION]
                assert torch.equal(actor.plan(obs[:b]), eager)
                for _ in range(2):
                    torch.manual_seed(b)
                    eager = actor.act(obs[:b], stochastic=True)
                    torch.manual_seed(b)
                    traced = actor.traced_act(obs[:b], stochastic=True)
                    assert all(torch.equal(traced[k], v) for k, v in eager.items())

    check()
    with torch.no_grad():
        for p in planner.parameters():
            p.mul_(1.1)  # an optimiser step: the tuned steps differ from the frozen ones now
    check()
    planner.anchors = planner.anchors + 0.5  # a buffer swapped in: traced again
    check()
    traces = ("_trace_exploit", "_trace_explore")
    assert all(k in actor.__dict__ for k in traces) and "_trace_plan" in planner.__dict__
    clone = pickle.loads(pickle.dumps(actor))
    assert not any(k.startswith("_trace") for k in clone.__dict__)
    assert torch.equal(clone.plan(obs), actor.plan(obs))


def _loss(actor: BridgeActor, **cfg) -> BridgePPOLoss:
    critic = TensorDictModule(
        ValueNet(actor.planner.encoder, actor.planner.cfg.net),
        in_keys=[keys.OBSERVATION],
        out_keys=[keys.VALUE],
    )
    demo = TensorDict({keys.OBSERVATION: random_obs(8), "expert_plan": torch.randn(8, 21)}, [8])
    return BridgePPOLoss(actor, critic, PPOLossConfig(**cfg), lambda: demo)


def test_gradients_reach_denoiser_classifier_and_critic():
    actor = BridgeActor(_planner(), ActorConfig(finetune_steps=None))
    loss = _loss(actor, il_coef=0.0)
    td = _explore(actor, random_obs(8))
    td[keys.ADVANTAGE] = torch.randn(8, 1)
    td[keys.VALUE_TARGET] = torch.randn(8, 1)
    # make every ratio differ from 1 so no decision sits exactly at the clip boundary
    td[keys.LOG_PROB] = td[keys.LOG_PROB] - 1e-4
    out = loss(td)
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    for part in ("denoiser", "classifier", "encoder"):
        grads = [p.grad for p in getattr(actor.planner, part).parameters()]
        assert all(g is not None for g in grads), part
        assert sum(g.abs().sum() for g in grads) > 0, part
    assert all(p.grad is not None for p in loss.critic.parameters())
    assert out["clip_fraction"].shape == (6,) and out["approx_kl"].shape == (6,)


@pytest.mark.parametrize(
    ("generator", "names"),
    [("bridge", ["anchor", "step_01", "step_02"]), ("full", ["step_01", "step_02"])],
)
def test_ppo_columns_are_named_for_their_decisions(generator, names):
    """Full diffusion makes no anchor decision: its first PPO column is its first chain step,
    and the kit's TensorBoard names (ppo/approx_kl/<name>) say so."""
    torch.manual_seed(0)
    beta_d = 19.9 if generator == "full" else 2.0  # full diffusion must reach N(0, I)
    cfg = PlannerConfig(net=NET, n_anchors=6, n_steps=5, generator=generator, beta_d=beta_d)
    planner = BridgePlanner(cfg, torch.randn(6, 21), Normalizer.identity())
    settings = KitSettings(
        None, 0, ActorConfig(finetune_steps=2), PPOLossConfig(il_coef=0.0), GaussianConfig(),
        1e-4, None, 8,
    )  # fmt: skip
    kit = BridgePolicy().build_kit(
        settings, Init(None, cfg, planner.state_dict(), None), torch.device("cpu"), False
    )
    td = _explore(kit.actor, random_obs(4))
    td[keys.ADVANTAGE] = torch.randn(4, 1)
    td[keys.VALUE_TARGET] = torch.randn(4, 1)
    out = kit.loss(td)
    assert [kit.decision(j) for j in range(out["approx_kl"].numel())] == names


def test_il_term_is_added_and_frozen_reference_stays_put():
    actor = BridgeActor(_planner(), ActorConfig(finetune_steps=2))
    loss = _loss(actor, il_coef=0.5)
    td = _explore(actor, random_obs(4))
    td[keys.ADVANTAGE] = torch.randn(4, 1)
    td[keys.VALUE_TARGET] = torch.randn(4, 1)
    out = loss(td)
    assert out["loss_il"] > 0
    out["loss_il"].backward()
    assert all(p.grad is None for p in actor.reference.parameters())


def test_ppo_raises_the_return_of_a_bandit():
    """One observation, reward = -|plan - target|^2 with a target near one anchor."""
    torch.manual_seed(0)
    planner = _planner(n_steps=4, k=4)
    target = planner.anchors[2] + 0.3
    actor = BridgeActor(
        planner, ActorConfig(finetune_steps=None, min_std_sample=0.2, min_std_logprob=0.2)
    )
    loss = _loss(actor, il_coef=0.0, clip_first=0.05, clip_last=0.1, entropy_coef=0.0)
    opt = torch.optim.Adam(planner.parameters(), lr=3e-3)
    obs = random_obs(1).expand(64, -1, -1).clone()

    def reward(plan: torch.Tensor) -> torch.Tensor:
        return -(plan - target).square().mean(-1)

    with torch.no_grad():
        before = reward(_explore(actor, obs)[keys.ACTION]).mean()
    for _ in range(15):
        with torch.no_grad():
            td = _explore(actor, obs)
        r = reward(td[keys.ACTION])
        td[keys.ADVANTAGE] = (r - r.mean()).unsqueeze(-1)
        td[keys.VALUE_TARGET] = r.unsqueeze(-1)
        for _ in range(4):
            out = loss(td)
            opt.zero_grad()
            (out["loss_objective"]).backward()
            opt.step()
    with torch.no_grad():
        after = reward(_explore(actor, obs)[keys.ACTION]).mean()
        greedy = reward(planner.plan(obs[:1])).item()
    assert after > before + 0.5 * abs(before)
    assert greedy > before
