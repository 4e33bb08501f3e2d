"""Networks: shapes, masking of absent vehicles, gradients, one encoder call per plan."""

from __future__ import annotations

import copy
import pickle

import pytest
import torch

from rl_bridge.errors import ConfigError
from rl_bridge.nets import AnchorClassifier, Critic, Denoiser, NetConfig, SceneEncoder
from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.trajectory import PLAN_DIM, Normalizer

CFG = NetConfig()


def _obs(batch: int, seed: int = 0, present: float = 0.6) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    obs = torch.randn(batch, CFG.n_tokens, CFG.n_features, generator=gen)
    obs[..., 0] = (torch.rand(batch, CFG.n_tokens, generator=gen) < present).float()
    obs[:, 0, 0] = 1.0
    return obs


def _nets() -> tuple[SceneEncoder, Denoiser, AnchorClassifier, Critic]:
    torch.manual_seed(0)
    return SceneEncoder(CFG), Denoiser(CFG), AnchorClassifier(CFG), Critic(CFG)


def test_shapes() -> None:
    encoder, denoiser, classifier, critic = _nets()
    scene = encoder(_obs(5))
    assert scene.tokens.shape == (5, CFG.n_tokens, CFG.d_model) and scene.mask.shape == (5, 11)
    cache = denoiser.cache(scene)
    x = torch.randn(5, PLAN_DIM)
    assert denoiser(x, 0.3, x, cache).shape == (5, PLAN_DIM)
    assert denoiser(x, torch.rand(5), x, cache).shape == (5, PLAN_DIM)
    assert classifier(scene, torch.randn(60, PLAN_DIM)).shape == (5, 60)
    assert critic(scene).shape == (5,)
    with pytest.raises(ValueError):
        encoder(torch.zeros(5, CFG.n_tokens, CFG.n_features + 1))


def test_absent_vehicles_do_not_change_any_output() -> None:
    encoder, denoiser, classifier, critic = _nets()
    obs = _obs(4)
    changed = obs.clone()
    absent = changed[..., 0] == 0
    changed[..., 1:][absent] = 100.0 * torch.randn(int(absent.sum()), CFG.n_features - 1)
    x, anchors = torch.randn(4, PLAN_DIM), torch.randn(7, PLAN_DIM)
    outputs = []
    for o in (obs, changed):
        scene = encoder(o)
        outputs.append(
            (denoiser(x, 0.5, x, denoiser.cache(scene)), classifier(scene, anchors), critic(scene))
        )
    for a, b in zip(*outputs, strict=True):
        torch.testing.assert_close(a, b)


def test_gradient_reaches_every_parameter() -> None:
    encoder, denoiser, classifier, critic = _nets()
    scene = encoder(_obs(6))
    x = torch.randn(6, PLAN_DIM)
    loss = (
        denoiser(x, torch.rand(6), x, denoiser.cache(scene)).square().mean()
        + classifier(scene, torch.randn(9, PLAN_DIM)).logsumexp(-1).mean()
        + critic(scene).square().mean()
    )
    loss.backward()
    for net in (encoder, denoiser, classifier, critic):
        for name, p in net.named_parameters():
            assert p.grad is not None, f"{type(net).__name__}.{name} gets no gradient"
            assert bool(torch.isfinite(p.grad).all()) and p.grad.abs().sum() > 0, name


def test_encoder_runs_once_per_plan() -> None:
    cfg = PlannerConfig(net=CFG, n_anchors=8, n_steps=20)
    planner = BridgePlanner(cfg, torch.randn(8, PLAN_DIM), Normalizer.identity())
    calls = {"encoder": 0, "denoiser": 0}
    planner.encoder.register_forward_hook(
        lambda *_: calls.__setitem__("encoder", calls["encoder"] + 1)
    )
    planner.denoiser.register_forward_hook(
        lambda *_: calls.__setitem__("denoiser", calls["denoiser"] + 1)
    )
    planner.plan(_obs(3))
    assert calls == {"encoder": 1, "denoiser": 20}
    planner.plan_top_k(_obs(3), k=4)
    assert calls == {"encoder": 2, "denoiser": 40}


def test_config_rejects_heads_that_do_not_divide_the_width() -> None:
    with pytest.raises(ConfigError):
        NetConfig(d_model=64, heads=3)


def test_the_traced_denoiser_is_the_eager_one_bit_for_bit() -> None:
    """Without gradients the denoiser runs a trace of itself: same numbers at any batch, the
    current weights (updated in place or loaded), nothing in its state_dict, not pickled."""
    encoder, denoiser, _, _ = _nets()
    denoiser.eval()

    def both(batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        cache = denoiser.cache(encoder(_obs(batch, seed=batch)))
        x, x_T = torch.randn(batch, PLAN_DIM), torch.randn(batch, PLAN_DIM)
        with torch.no_grad():
            traced = denoiser(x, 0.4, x_T, cache)
        with torch.enable_grad():
            eager = denoiser(x, 0.4, x_T, cache)
        return traced, eager

    for batch in (1, 3, 64):
        traced, eager = both(batch)
        assert torch.equal(traced, eager)
    with torch.no_grad():
        for p in denoiser.parameters():
            p.mul_(1.5)
    traced, eager = both(4)
    assert torch.equal(traced, eager)
    denoiser.load_state_dict({k: v * 0.5 for k, v in denoiser.state_dict().items()})
    traced, eager = both(4)
    assert torch.equal(traced, eager)
    denoiser.pos = torch.nn.Parameter(denoiser.pos.detach() + 1.0)  # swapped in, not copied
    traced, eager = both(4)
    assert torch.equal(traced, eager)
    assert "_trace_predict" in denoiser.__dict__
    assert "_trace_predict" not in copy.deepcopy(denoiser).__dict__
    assert not any("trace" in k for k in denoiser.state_dict())
    clone = pickle.loads(pickle.dumps(denoiser))
    assert "_trace_predict" not in clone.__dict__
    denoiser.double()  # another dtype: traced again
    cache = denoiser.cache(encoder.double()(_obs(2).double()))
    x = torch.randn(2, PLAN_DIM, dtype=torch.float64)
    with torch.no_grad():
        assert denoiser(x, 0.2, x, cache).dtype == torch.float64


def test_a_chain_modulates_each_step_as_the_step_alone_would() -> None:
    """A chain computes its steps' time modulation in one call of steps x B rows; from 4 rows up
    a step's rows are the ones a call of its own gives, bit for bit, so the chain's steps (and
    every plan of 4 rows or more) are what one denoiser call per step would give."""
    torch.manual_seed(0)
    planner = BridgePlanner(
        PlannerConfig(), torch.randn(60, PLAN_DIM), Normalizer.identity()
    ).eval()
    times = planner.times[:-1]
    with torch.no_grad():
        for batch in (4, 5, 8, 13, 64):
            x = torch.randn(batch, PLAN_DIM)
            chain = planner.denoiser.step_modulations(x, times)
            assert list(chain) == times
            for t in times:
                alone = planner.denoiser.modulations(x.new_full((batch,), t))
                for (gain, shift), (gain_1, shift_1) in zip(chain[t], alone, strict=True):
                    assert torch.equal(gain, gain_1) and torch.equal(shift, shift_1)
            # a modulated step, traced (no gradient) and eager, is the plain step
            cache = planner.denoiser.cache(planner.encoder(_obs(batch, seed=batch)))
            x_T, t = torch.randn(batch, PLAN_DIM), times[3]
            plain = planner.denoiser(x, t, x_T, cache)
            assert torch.equal(planner.denoiser(x, t, x_T, cache, chain[t]), plain)
            with torch.enable_grad():
                eager = planner.denoiser(x, t, x_T, cache, chain[t])
            assert torch.equal(eager.detach(), plain)
    assert "_trace_modulated" in planner.denoiser.__dict__
