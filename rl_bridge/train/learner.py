"""The learner: one PPO iteration on a collected batch, and everything a checkpoint holds.

An iteration scales the rewards, computes GAE at the planning step, runs PPO epochs over
minibatches drawn without replacement (the first ``critic_warmup`` iterations train only the
critic), and refreshes the collectors' copy of the actor. It runs on the learner's device; the
batch arrives from the collectors on the CPU. On the CPU at one intra-op thread, a minibatch's
loss branches (``BridgePPOLoss.branches``) are back-propagated two at once, on two cores.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.objectives.value import GAE

from rl_bridge import keys
from rl_bridge.checkpoint import Checkpoint, capture_rng, load_checkpoint, restore_rng
from rl_bridge.errors import CheckpointError
from rl_bridge.optim import adamw
from rl_bridge.policies import PolicyKit
from rl_bridge.ppo_math import explained_variance
from rl_bridge.train.common import NonFiniteGuard
from rl_bridge.train.finetune_config import OptimConfig
from rl_bridge.train.threads import ThreadTuner

CHECKPOINT_KIND = "finetune"
TRAINED_TERMS = ("loss_critic", "loss_objective", "loss_entropy", "loss_il")  # what backward sees


class Learner:
    """The policy kit, the critic's optimiser and the run's counters, on ``device``: it reads
    the optimiser's settings and the batch's size, nothing else of the run's config."""

    def __init__(
        self,
        kit: PolicyKit,
        optim: OptimConfig,
        batch_frames: int,
        tuner: ThreadTuner,
        device: torch.device,
    ) -> None:
        self.kit, self.optim, self.tuner, self.device = kit, optim, tuner, device
        self.critic = kit.critic
        self.critic_opt = adamw(self.critic.parameters(), optim.lr_critic, weight_decay=0.0)
        self.gae = GAE(gamma=optim.gamma, lmbda=optim.lmbda, value_network=self.critic)
        self.buffer = ReplayBuffer(
            storage=LazyTensorStorage(batch_frames, device=device),
            sampler=SamplerWithoutReplacement(),
            batch_size=optim.minibatch,
        )
        self.guard = NonFiniteGuard(optim.nonfinite_patience)
        self.counters = {"iteration": 0, "frames": 0}
        self.best = -1.0
        self.elapsed_before = 0.0  # wall time of the earlier sessions of a resumed run
        self.branch_thread = ThreadPoolExecutor(1, thread_name_prefix="loss-branch")

    def restore(self, path: Path) -> None:
        """Continue from a checkpoint of this run: weights, optimisers, counters, RNG."""
        if not path.exists():
            raise CheckpointError(f"--resume: {path} does not exist")
        ckpt = load_checkpoint(path, kind=CHECKPOINT_KIND)
        self.kit.load(ckpt.model)
        self.kit.sync_collect_actor()
        self.critic.module.load_state_dict(ckpt.model["critic"])
        self.kit.optimizer.load_state_dict(ckpt.optimizer["actor"])
        self.critic_opt.load_state_dict(ckpt.optimizer["critic"])
        self.counters.update(ckpt.counters)
        self.best = ckpt.extra["best_success"]
        self.elapsed_before = ckpt.extra.get("elapsed_s", 0.0)
        restore_rng(ckpt.rng)

    def checkpoint(
        self, config: dict, elapsed_s: float, evaluation: dict | None = None
    ) -> Checkpoint:
        """Everything to resume from, with the run's config (a dict) to rebuild it."""
        return Checkpoint(
            kind=CHECKPOINT_KIND,
            model={**self.kit.state(), "critic": self.critic.module.state_dict()},
            optimizer={
                "actor": self.kit.optimizer.state_dict(),
                "critic": self.critic_opt.state_dict(),
            },
            counters=dict(self.counters),
            rng=capture_rng(),
            config=config,
            extra={
                **self.kit.extra,
                "best_success": self.best,
                "elapsed_s": elapsed_s,
                "eval": evaluation or {},
            },
        )

    def iteration(self, batch: TensorDictBase) -> dict[str, torch.Tensor | float]:
        """One PPO iteration on a collected batch; returns its losses and diagnostics."""
        self.counters["iteration"] += 1
        self.counters["frames"] += batch.numel()
        cfg = self.optim
        batch = batch.to(self.device)
        batch.set(("next", keys.REWARD), batch.get(("next", keys.REWARD)) * cfg.reward_scale)
        with torch.no_grad():
            self.gae(batch)
        flat = batch.reshape(-1)
        warmup = self.counters["iteration"] <= cfg.critic_warmup
        stats = self._ppo_epochs(flat, warmup)
        self.kit.sync_collect_actor()
        with torch.no_grad():
            values = self.critic(flat.select(keys.OBSERVATION).copy()).get(keys.VALUE)
        stats["explained_variance"] = explained_variance(
            values.reshape(-1), flat.get(keys.VALUE_TARGET).reshape(-1)
        )
        return stats

    def _ppo_epochs(self, flat: TensorDictBase, warmup: bool) -> dict[str, torch.Tensor | float]:
        """PPO epochs over one batch; returns the mean of every loss and diagnostic."""
        cfg, kit, guard = self.optim, self.kit, self.guard
        sums: dict[str, torch.Tensor] = {}
        count = 0
        n_mb = max(flat.numel() // cfg.minibatch, 1)
        stop = False
        for _ in range(cfg.epochs):
            if stop:
                break
            self.buffer.empty()
            self.buffer.extend(flat)
            for _ in range(n_mb):
                with self.tuner.timed():
                    out = self._losses(self.buffer.sample(), warmup)
                    total = sum(out[k].detach() for k in TRAINED_TERMS if k in out)
                    groups = [self.critic.parameters()]
                    if not warmup:
                        groups.append(kit.parameters)
                    stepped = guard.check_groups(total, groups, cfg.grad_clip)
                    if stepped:
                        self.critic_opt.step()
                        if not warmup:
                            kit.optimizer.step()
                for k, v in out.items():
                    sums[k] = sums.get(k, 0) + v.detach().cpu()
                norms = guard.last_grad_norms
                sums["grad_norm_critic"] = sums.get("grad_norm_critic", 0) + torch.tensor(norms[0])
                if not warmup:
                    sums["grad_norm_actor"] = sums.get("grad_norm_actor", 0) + torch.tensor(
                        norms[1]
                    )
                count += 1
                target = cfg.target_kl
                if not warmup and target is not None and float(out["approx_kl"][0]) > target:
                    stop = True
                    break
        stats: dict[str, torch.Tensor | float] = {k: v / count for k, v in sums.items()}
        stats["approx_kl_mean"] = float(stats["approx_kl"].mean())
        stats["skipped_updates"] = guard.skipped
        stats["warmup"] = float(warmup)
        stats["minibatches"] = count
        return stats

    def _losses(self, minibatch: TensorDictBase, warmup: bool) -> dict[str, torch.Tensor]:
        """The loss's terms on a minibatch, each branch's trained terms back-propagated (only
        the critic's in warm-up). The first branch runs here, the others on the branch thread
        when the learner is on the CPU at one intra-op thread, so that each has a core (at more,
        their OpenMP teams would share the cores)."""
        self.kit.optimizer.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        trained = ("loss_critic",) if warmup else TRAINED_TERMS

        def run(branch: Callable[[], dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
            out = branch()
            terms = [v for k, v in out.items() if k in trained]
            if terms:
                sum(terms).backward()
            return out

        first, *rest = self.kit.loss.branches(minibatch)
        if self.device.type != "cpu" or torch.get_num_threads() > 1:
            outs = [run(first), *(run(b) for b in rest)]
        else:
            futures = [self.branch_thread.submit(run, b) for b in rest]
            try:
                head = run(first)
            finally:  # the others finish (or raise) before this one's error, if any, goes on
                tail = [f.result() for f in futures]
            outs = [head, *tail]
        return {k: v for out in outs for k, v in out.items()}
