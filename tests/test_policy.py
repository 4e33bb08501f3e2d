"""BridgePlanner: plan shapes, de-normalisation, state_dict round trip, sampling, IL loss."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch

from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.trajectory import PLAN_DIM, Normalizer

CFG = PlannerConfig(n_anchors=12, n_steps=8)


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread() -> Iterator[None]:
    """Backward passes of tiny nets on the shared 2-core machine run ~4x faster on one thread."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _obs(*batch: int, seed: int = 0) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    obs = torch.randn(*batch, CFG.net.n_tokens, CFG.net.n_features, generator=gen)
    obs[..., 0] = (torch.rand(*batch, CFG.net.n_tokens, generator=gen) < 0.6).float()
    obs[..., 0, 0] = 1.0
    return obs


def _normalizer() -> Normalizer:
    mean = torch.linspace(0.0, 50.0, PLAN_DIM)
    return Normalizer(mean, torch.linspace(0.5, 3.0, PLAN_DIM))


def _planner(seed: int = 0, normalizer: Normalizer | None = None) -> BridgePlanner:
    torch.manual_seed(seed)
    anchors = torch.randn(CFG.n_anchors, PLAN_DIM)
    return BridgePlanner(CFG, anchors, normalizer or _normalizer()).eval()


def test_plan_shapes() -> None:
    planner = _planner()
    assert planner.plan(_obs(5)).shape == (5, PLAN_DIM)
    assert planner.plan(_obs(2, 3)).shape == (2, 3, PLAN_DIM)
    plans, idx = planner.plan_top_k(_obs(5), k=3)
    assert plans.shape == (5, 3, PLAN_DIM) and idx.shape == (5, 3)
    assert torch.equal(idx[:, 0], planner.anchor_logits(planner.encode(_obs(5))).argmax(-1))
    torch.testing.assert_close(plans[:, 0], planner.plan(_obs(5)))
    ctx = planner.encode(_obs(5))
    chain = planner.run_bridge(ctx, planner.anchors[:5], eta=1.0, min_std=0.1)
    assert chain.samples.shape == (5, CFG.n_steps + 1, PLAN_DIM)
    assert chain.means.shape == chain.stds.shape == (5, CFG.n_steps, PLAN_DIM)


def test_denormalisation_round_trip() -> None:
    planner = _planner()
    plans = 10.0 * torch.randn(7, PLAN_DIM)
    torch.testing.assert_close(planner.denormalize(planner.normalize(plans)), plans)
    # The same weights under another normaliser give the affinely mapped plan.
    identity = _planner(normalizer=Normalizer.identity())
    norm = _normalizer()
    torch.testing.assert_close(planner.plan(_obs(4)), norm.denormalize(identity.plan(_obs(4))))


def test_state_dict_round_trip_gives_identical_plans() -> None:
    planner = _planner(seed=1)
    state = {k: v.clone() for k, v in planner.state_dict().items()}
    assert {"anchors", "norm_mean", "norm_std"} <= state.keys()
    restored = BridgePlanner.from_state_dict(CFG, state).eval()
    other = _planner(seed=2)
    obs = _obs(6, seed=3)
    assert torch.equal(restored.plan(obs), planner.plan(obs))
    assert not torch.equal(other.plan(obs), planner.plan(obs))
    assert torch.equal(restored.normalizer.std, planner.normalizer.std)


def test_sampling_is_reproducible_with_a_generator() -> None:
    planner = _planner()
    obs = _obs(4)
    first = planner.plan(obs, eta=1.0, generator=torch.Generator().manual_seed(5))
    again = planner.plan(obs, eta=1.0, generator=torch.Generator().manual_seed(5))
    assert torch.equal(first, again)
    assert not torch.allclose(first, planner.plan(obs))
    assert torch.equal(planner.plan(obs), planner.plan(obs))


def test_il_loss_trains_denoiser_and_classifier() -> None:
    planner = _planner().train()
    obs = _obs(16, seed=4)
    expert = planner.denormalize(planner.anchors[torch.arange(16) % CFG.n_anchors] + 0.1)
    out = planner.il_loss(obs, expert, generator=torch.Generator().manual_seed(0))
    assert set(out) == {"loss", "loss_bridge", "loss_cls", "cls_accuracy", "anchor_logits"}
    assert out["anchor_logits"].shape == (16, CFG.n_anchors)
    torch.testing.assert_close(out["loss"], out["loss_bridge"] + out["loss_cls"])
    same = planner.il_loss(
        obs, planner.normalize(expert), normalized=True, generator=torch.Generator().manual_seed(0)
    )
    torch.testing.assert_close(same["loss"], out["loss"])
    optim = torch.optim.AdamW(planner.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(1)
    first = None
    for _ in range(30):
        loss = planner.il_loss(obs, expert, generator=gen)["loss"]
        first = loss.item() if first is None else first
        optim.zero_grad()
        loss.backward()
        optim.step()
    assert loss.item() < 0.7 * first


def test_a_new_generator_is_one_class_and_one_registry_line(monkeypatch):
    """A toy generator (the bridge started halfway from the anchor to 0) plugs in through
    ``GENERATORS`` alone: the planner plans and imitates with it, and its start is its own."""
    from dataclasses import replace

    from rl_bridge.generators import GENERATORS, Generator

    class Halfway(Generator):
        name = "halfway"

        def start(self, schedule, anchor, cond, noise):
            return 0.5 * cond

    monkeypatch.setitem(GENERATORS, "halfway", Halfway())
    bridge = _planner()
    toy = BridgePlanner(replace(CFG, generator="halfway"), bridge.anchors, bridge.normalizer)
    toy.load_state_dict(bridge.state_dict())
    obs = _obs(3)
    anchor = bridge.select_anchor(bridge.encode(obs))
    start, cond = toy.chain_start(anchor)
    assert torch.equal(start, 0.5 * bridge.anchors[anchor]) and torch.equal(
        cond, bridge.anchors[anchor]
    )
    plan = toy.plan(obs)
    assert plan.shape == (3, PLAN_DIM) and torch.isfinite(plan).all()
    assert not torch.allclose(plan, bridge.plan(obs))
    assert torch.isfinite(toy.il_loss(obs, bridge.plan(obs))["loss"])
