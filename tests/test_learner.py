"""The fine-tuning loop's pieces on their own: one PPO iteration (critic warm-up, then the
actor), the checkpoint round trip of a learner, the collectors' actor copy, the learner device."""

from __future__ import annotations

import copy
import threading
from pathlib import Path

import pytest
import torch
from synthetic import tiny_planner

from rl_bridge import keys
from rl_bridge.benchmark import write_random_init
from rl_bridge.checkpoint import load_checkpoint, save_checkpoint
from rl_bridge.config import load_config, to_dict
from rl_bridge.errors import ConfigError
from rl_bridge.train.collection import open_collector, sync_weights
from rl_bridge.train.common import resolve_device
from rl_bridge.train.finetune import FinetuneConfig, build_learner, check_config

# the module-scoped fixtures are built once per process: its tests share one xdist worker
pytestmark = pytest.mark.xdist_group("learner")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def setup(tmp_path_factory) -> tuple[FinetuneConfig, list]:
    """A tiny config from a random planner, and two batches its local collector gathered."""
    root = tmp_path_factory.mktemp("learner")
    init = write_random_init(root, tiny_planner())
    cfg = load_config(
        FinetuneConfig, ROOT / "configs" / "tiny" / "finetune.yaml",
        [f"init={init}", f"out={root / 'run'}", "collector.workers=1"],
    )  # fmt: skip
    learner = build_learner(cfg, torch.device("cpu"))
    with open_collector(cfg.collector, cfg.env, learner.kit.collect_actor, 0, 0, 1) as collector:
        batches = [b.clone() for b in collector]
    return cfg, batches


def _params(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def _changed(before: dict, module: torch.nn.Module) -> bool:
    return any(not torch.equal(v, module.state_dict()[k]) for k, v in before.items())


def test_an_iteration_trains_the_critic_first_then_the_actor(setup):
    cfg, batches = setup
    learner = build_learner(cfg, torch.device("cpu"))
    assert cfg.optim.critic_warmup == 1 and learner.kit.collect_actor is learner.kit.actor
    actor, critic = _params(learner.kit.actor), _params(learner.critic)
    stats = learner.iteration(batches[0].clone())
    assert stats["warmup"] == 1.0 and learner.counters == {"iteration": 1, "frames": 32}
    assert not _changed(actor, learner.kit.actor) and _changed(critic, learner.critic)
    stats = learner.iteration(batches[1].clone())
    assert stats["warmup"] == 0.0 and learner.counters == {"iteration": 2, "frames": 64}
    assert _changed(actor, learner.kit.actor)
    assert stats["minibatches"] == cfg.optim.epochs * 32 // cfg.optim.minibatch
    for key in ("loss_objective", "loss_critic", "loss_il", "approx_kl", "explained_variance"):
        assert key in stats


def test_the_loss_branches_on_two_threads_give_one_backward_passs_gradients(setup, monkeypatch):
    """The learner back-propagates the policy's terms here and the critic's and imitation's on
    its branch thread: every gradient and term must be those of one backward pass, bit for bit,
    the imitation batch and its noise drawn as before."""
    cfg, batches = setup
    learner = build_learner(cfg, torch.device("cpu"))
    loss, side_threads = learner.kit.loss, []
    side_terms = loss._side_terms

    def recorded(td):
        side_threads.append(threading.current_thread())
        return side_terms(td)

    monkeypatch.setattr(loss, "_side_terms", recorded)
    batch = batches[1].clone()
    with torch.no_grad():
        learner.gae(batch)
    minibatch = batch.reshape(-1)[: cfg.optim.minibatch]
    params = [*learner.kit.parameters, *learner.critic.parameters()]
    threads, rng = torch.get_num_threads(), torch.get_rng_state()
    torch.set_num_threads(1)
    try:
        out = loss(minibatch)
        total = out["loss_critic"] + out["loss_objective"] + out["loss_entropy"] + out["loss_il"]
        total.backward()
        expected = [p.grad.clone() for p in params]
        torch.set_rng_state(rng)
        terms = learner._losses(minibatch, warmup=False)
    finally:
        torch.set_num_threads(threads)
    main = threading.main_thread()
    assert side_threads[0] is main and side_threads[1] is not main, side_threads
    assert set(terms) == set(out.keys())
    assert all(torch.equal(terms[k], out[k]) for k in terms)
    assert all(torch.equal(p.grad, g) for p, g in zip(params, expected, strict=True))


def test_a_new_policy_is_one_class_and_one_registry_line(setup, monkeypatch):
    """A toy policy defined here (the bridge with its anchor classifier held fixed) plugs in
    through ``POLICIES`` alone: the learner trains it, its checkpoint names it, and loading the
    checkpoint goes back through it."""
    from dataclasses import replace

    from rl_bridge.actor import BridgeActor
    from rl_bridge.policies import POLICIES, actor_from_checkpoint
    from rl_bridge.policies.bridge import BridgePolicy

    class FrozenClassifier(BridgePolicy):
        name = "frozen-classifier"

        def build_kit(self, settings, init, device, resume):
            kit = super().build_kit(settings, init, device, resume)
            kit.actor.planner.classifier.requires_grad_(False)
            return kit

    monkeypatch.setitem(POLICIES, FrozenClassifier.name, FrozenClassifier())
    cfg, batches = setup
    learner = build_learner(replace(cfg, policy=FrozenClassifier.name), torch.device("cpu"))
    planner = learner.kit.actor.planner
    classifier, denoiser = _params(planner.classifier), _params(planner.denoiser)
    for batch in batches:  # the critic's warm-up, then one actor update
        learner.iteration(batch.clone())
    assert not _changed(classifier, planner.classifier) and _changed(denoiser, planner.denoiser)
    ckpt = learner.checkpoint(to_dict(cfg), elapsed_s=1.0)
    assert ckpt.extra["policy"] == FrozenClassifier.name
    assert isinstance(actor_from_checkpoint(ckpt, "in memory"), BridgeActor)


def test_a_checkpoint_from_before_the_policy_registry_holds_the_bridge(setup):
    """Fine-tuning checkpoints written before issue 38 name no policy (the Gaussian ones did):
    they load as the bridge they hold."""
    from rl_bridge.actor import BridgeActor
    from rl_bridge.policies import actor_from_checkpoint

    cfg, _ = setup
    ckpt = build_learner(cfg, torch.device("cpu")).checkpoint(to_dict(cfg), elapsed_s=0.0)
    del ckpt.extra["policy"]
    assert isinstance(actor_from_checkpoint(ckpt, "in memory"), BridgeActor)


def test_a_learner_restores_what_it_saved(setup, tmp_path):
    cfg, batches = setup
    learner = build_learner(cfg, torch.device("cpu"))
    for batch in batches:
        learner.iteration(batch.clone())
    learner.best = 0.5
    path = save_checkpoint(tmp_path / "last.pt", learner.checkpoint(to_dict(cfg), elapsed_s=12.0))
    again = build_learner(cfg, torch.device("cpu"), resume=True)
    again.restore(path)
    assert again.counters == learner.counters and again.best == 0.5
    assert again.elapsed_before == 12.0
    for a, b in ((learner.kit.actor, again.kit.actor), (learner.critic, again.critic)):
        assert not _changed(_params(a), b)
    saved, restored = (x.kit.optimizer.state_dict()["state"] for x in (learner, again))
    assert restored and all(
        torch.equal(v["exp_avg"], saved[k]["exp_avg"]) for k, v in restored.items()
    )
    assert load_checkpoint(path).config == to_dict(cfg)


def test_a_separate_collect_actor_gets_the_learners_weights(setup):
    cfg, batches = setup
    learner = build_learner(cfg, torch.device("cpu"))
    learner.kit.collect_actor = copy.deepcopy(learner.kit.actor)  # as on a GPU learner
    before = _params(learner.kit.collect_actor)
    for batch in batches:
        learner.iteration(batch.clone())
    assert _changed(before, learner.kit.collect_actor)
    assert not _changed(_params(learner.kit.actor), learner.kit.collect_actor)


def test_device_auto_is_the_cpu_without_a_gpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto", "device") == torch.device("cpu")
    assert resolve_device("cpu", "device") == torch.device("cpu")
    with pytest.raises(ConfigError, match="'device': cuda was asked for but torch sees no GPU"):
        resolve_device("cuda", "device")


def test_ray_batches_must_split_over_the_workers(setup):
    cfg, _ = setup
    bad = load_config(
        FinetuneConfig, None,
        [f"init={cfg.init}", "collector.backend=ray", "collector.workers=3",
         "collector.frames_per_batch=32"],
    )  # fmt: skip
    with pytest.raises(ConfigError, match=r"'collector\.frames_per_batch': 32 does not split"):
        check_config(bad)


def test_collector_workers_plan_with_the_weights_last_synced(setup):
    """The workers' traced denoisers plan with the current weights: after a change and a sync,
    the batch's log-probs are those of the changed weights, recomputed here without a trace
    (a trace that kept the weights it was traced with fails this)."""
    cfg, _ = setup
    learner = build_learner(cfg, torch.device("cpu"))
    actor = learner.kit.collect_actor
    with open_collector(cfg.collector, cfg.env, actor, 0, 0, 1) as collector:
        for i, batch in enumerate(collector):
            if i == 0:
                with torch.no_grad():
                    for p in actor.planner.denoiser.parameters():
                        p.mul_(1.3)
                sync_weights(collector)
                continue
            flat = batch.reshape(-1)
            obs, anchor, chain = (flat.get(k) for k in (keys.OBSERVATION, keys.ANCHOR, keys.CHAIN))
            with torch.enable_grad():
                recomputed, _ = actor.evaluate(obs, anchor, chain)
            torch.testing.assert_close(flat.get(keys.LOG_PROB), recomputed.detach())
            break


def test_a_worker_that_fails_to_start_stops_the_run_within_seconds(setup):
    """A family only a worker reads (unchecked here) makes its env fail to build: the run stops
    with the worker's error in one line, and no worker process is left behind (before, the
    interpreter waited for the idle one at exit, forever)."""
    import multiprocessing as mp
    import time
    from dataclasses import replace

    from rl_bridge.train.collection import CollectorError

    cfg, _ = setup
    env = replace(cfg.env, families=["no-such-family", "clear"], weights=[0.5, 0.5])
    collector = replace(cfg.collector, workers=2)
    actor = build_learner(cfg, torch.device("cpu")).kit.collect_actor
    start = time.perf_counter()
    with (
        pytest.raises(CollectorError, match=r"failed to start \(ScenarioError: .*no-such-family"),
        open_collector(collector, env, actor, 0, 0, 1),
    ):
        pass
    assert time.perf_counter() - start < 60
    time.sleep(1.0)
    assert not mp.active_children()


def test_a_worker_that_raises_mid_run_ends_it_in_one_line(setup, tmp_path, monkeypatch, capfd):
    """An env that raises in a worker's 3rd plan: the run stops with the error's own line and the
    file that holds its traceback, and nothing of the traceback reaches the terminal. The
    workers are forked here so that they inherit the patched env (real runs spawn them)."""
    import multiprocessing as mp

    from envs.overtaking import OvertakingEnv
    from rl_bridge.train.collection import CollectorError, WorkerLogs, batches

    advance = OvertakingEnv.advance

    def failing(self, action):
        if self.time > 1.0:
            raise ValueError("boom in the env")
        return advance(self, action)

    monkeypatch.setattr(OvertakingEnv, "advance", failing)
    cfg, _ = setup
    actor = build_learner(cfg, torch.device("cpu")).kit.collect_actor
    logs = WorkerLogs(tmp_path / "workers")
    mp.set_start_method("fork", force=True)
    try:
        with (
            pytest.raises(CollectorError, match=r"ValueError: boom in the env; its traceback: "),
            open_collector(cfg.collector, cfg.env, actor, 0, 0, 1, logs) as collector,
        ):
            for _ in batches(collector, logs):
                pass
    finally:
        mp.set_start_method(None, force=True)
    assert "Traceback" not in capfd.readouterr().err
    (log,) = (tmp_path / "workers").glob("worker-*.log")
    assert "boom in the env" in log.read_text()
