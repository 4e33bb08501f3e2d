"""The planner as a stochastic torchrl actor: anchor ~ Categorical, then a Gaussian bridge chain.

One planning step samples the anchor index k ~ Categorical(softmax(h_phi(z) / tau)) and runs the
bridge with eta = 1 (the exact bridge posterior) and a std floor, so every transition is a
Gaussian with an exact log-density. The ablation generators (rl_bridge.policy) run the same way:
full diffusion has no anchor decision (its log-prob column is 0, and the loss leaves it out) and
starts from x_T ~ N(0, I); truncated diffusion starts from the sampled anchor noised to
truncate_t. Neither start draw depends on the weights, so neither adds a log-prob term.
A temperature tau < 1 keeps the sampled anchors near the classifier's argmax, the one
evaluation drives with. The last K_ft transitions belong to the trainable planner and get a PPO
term each; the earlier ones run a frozen copy of the pretrained planner. Under
``set_exploration_type(DETERMINISTIC)`` (or no exploration context) the actor is the pretrained
procedure: classifier argmax and the eta = 0 chain from the start's mean.

Shapes:
    B: planning steps (flattened batch), N, F: observation rows and features, D: plan dim (21),
    S: bridge steps (20), K: K_ft fine-tuned transitions, D_p: what the planner generates (21
    geometric, 20 temporal).
    observation (..., N, F) -> action (..., D) raw geometric plan; anchor (...,) int64; chain
    (..., K + 1, D_p) normalised states entering and leaving the fine-tuned window;
    action_log_prob (..., 1 + K).
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor, nn
from torchrl.envs.utils import ExplorationType, exploration_type

from rl_bridge import keys
from rl_bridge.bridge import bridge_step, transition_log_prob
from rl_bridge.config import param
from rl_bridge.errors import ConfigError
from rl_bridge.nets import Critic, NetConfig
from rl_bridge.nets.tracing import Traced, traced_call
from rl_bridge.policy import BridgePlanner

ACT_OUTPUTS = (keys.ACTION, keys.ANCHOR, keys.CHAIN, keys.LOG_PROB)


@dataclass
class ActorConfig:
    finetune_steps: int | None = param(
        5, "K_ft: the last bridge transitions fine-tuned, a PPO term each (null: all)", ge=1
    )
    eta: float = param(1.0, "bridge stochasticity while exploring (1: exact posterior)", gt=0)
    min_std_sample: float = param(0.1, "std floor of sampled transitions (normalised)", ge=0)
    min_std_logprob: float = param(0.1, "std floor when evaluating log-probs (normalised)", gt=0)
    anchor_temperature: float = param(
        2.0,
        "the anchor is sampled from softmax(logits / this); above 1 explores further from "
        "argmax (a well-fitted classifier gives the abort's anchor 0.1 % at 1, 0.9 % at 2)",
        gt=0,
    )


class BridgeActor(TensorDictModuleBase, Traced):
    """Writes action, anchor, chain and per-decision log-probs; recomputes log-probs in batch."""

    def __init__(
        self, planner: BridgePlanner, cfg: ActorConfig, reference: BridgePlanner | None = None
    ) -> None:
        super().__init__()
        self.in_keys = [keys.OBSERVATION]
        self.out_keys = [keys.ACTION, keys.ANCHOR, keys.CHAIN, keys.LOG_PROB]
        n_steps = planner.cfg.n_steps
        self.finetune_steps = cfg.finetune_steps or n_steps
        if self.finetune_steps > n_steps:
            raise ConfigError(
                f"config key 'actor.finetune_steps': {cfg.finetune_steps} exceeds the planner's "
                f"{n_steps} bridge steps"
            )
        self.cfg = cfg
        self.planner = planner
        self.first_tuned = n_steps - self.finetune_steps
        if self.first_tuned and reference is None:
            reference = copy.deepcopy(planner)
        self.reference = reference.requires_grad_(False).eval() if self.first_tuned else None
        times = torch.tensor(planner.times)
        self.register_buffer("t_from", times[self.first_tuned : -1].clone(), persistent=False)
        self.register_buffer("t_to", times[self.first_tuned + 1 :].clone(), persistent=False)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        obs = td.get(keys.OBSERVATION)
        lead = obs.shape[:-2]
        stochastic = exploration_type() == ExplorationType.RANDOM
        out = self.traced_act(obs.reshape(-1, *obs.shape[-2:]), stochastic)
        for key, value in out.items():
            td.set(key, value.reshape(*lead, *value.shape[1:]) if lead else value[0])
        return td

    @torch.no_grad()
    def traced_act(self, obs: Tensor, stochastic: bool) -> dict[str, Tensor]:
        """``act`` with the default generator and anchor rank, through a trace of it
        (rl_bridge.nets.tracing): the same numbers, bit for bit, and the same draws from the
        default generator in the same order, at 1.6x the speed at batch 1. Eager where a
        dropout draw would be recorded once."""
        if self.planner.training and self.planner.cfg.net.dropout > 0:
            return self.act(obs, stochastic)
        name = "explore" if stochastic else "exploit"
        act = functools.partial(self._act_outputs, stochastic)
        return dict(zip(ACT_OUTPUTS, traced_call(self, name, act, (obs,)), strict=True))

    def _act_outputs(self, stochastic: bool, obs: Tensor) -> tuple[Tensor, ...]:
        out = self.act(obs, stochastic)
        return tuple(out[key] for key in ACT_OUTPUTS)

    def plan(self, obs: Tensor) -> Tensor:
        """obs (B, N, F) -> the deterministic plans (B, 21) evaluation drives (classifier
        argmax, eta = 0)."""
        return self.traced_act(obs, stochastic=False)[keys.ACTION]

    @property
    def anchor_planner(self) -> BridgePlanner | None:
        """The planner whose anchors a plan starts from; None for full diffusion (none)."""
        return self.planner.gen.anchor.ranked_from(self.planner)

    def act(
        self,
        obs: Tensor,
        stochastic: bool,
        generator: torch.Generator | None = None,
        anchor_rank: int = 1,
    ) -> dict[str, Tensor]:
        """obs (B, N, F) -> {action, anchor, chain, action_log_prob}; the chain loop of a plan.

        Deterministic, it plans with the classifier's anchor_rank-th most likely anchor
        (1: argmax, the planner's own procedure)."""
        planner, cfg = self.planner, self.cfg
        ctx = planner.encode(obs)
        ref_ctx = self.reference.encode(obs) if self.reference is not None else None
        anchor, anchor_lp = planner.gen.anchor.choose(
            planner, ctx, cfg.anchor_temperature, stochastic, anchor_rank, generator
        )
        log_probs = [anchor_lp]
        eta, floor = (cfg.eta, cfg.min_std_sample) if stochastic else (0.0, 0.0)
        shape = (obs.shape[0], planner.plan_dim)
        noise = planner.gen.start_noise(shape, obs, generator) if stochastic else None
        x, x_T = planner.chain_start(anchor, noise)
        times = planner.times[:-1]
        modulation = planner.denoiser.step_modulations(x, times[self.first_tuned :])
        if self.reference is not None:
            modulation |= self.reference.denoiser.step_modulations(x, times[: self.first_tuned])
        states = []
        for i, (t, s) in enumerate(zip(times, planner.times[1:], strict=True)):
            tuned = i >= self.first_tuned
            net, net_ctx = (planner, ctx) if tuned else (self.reference, ref_ctx)
            if i == self.first_tuned:
                states.append(x)
            x0_hat = net.denoise(net_ctx, x, t, x_T, modulation[t])
            x_next, mean, std = bridge_step(
                planner.schedule, x, t, s, x0_hat, x_T, eta, min_std=floor, generator=generator
            )
            if tuned:
                log_probs.append(
                    transition_log_prob(x_next, mean, std.clamp_min(cfg.min_std_logprob))
                )
                states.append(x_next)
            x = x_next
        return {
            keys.ACTION: planner.to_plan(x),
            keys.ANCHOR: anchor,
            keys.CHAIN: torch.stack(states, 1),
            keys.LOG_PROB: torch.stack(log_probs, -1),
        }

    def evaluate(self, obs: Tensor, anchor: Tensor, chain: Tensor) -> tuple[Tensor, Tensor]:
        """Log-probs (B, 1 + K) of stored decisions under the current weights, and the anchor
        distribution's entropy (B,); all K transitions go through the denoiser in one batch.

        obs (B, N, F), anchor (B,), chain (B, K + 1, D).
        """
        planner, cfg = self.planner, self.cfg
        b, k = chain.shape[0], chain.shape[1] - 1
        ctx = planner.encode(obs)
        anchor_lp, entropy = planner.gen.anchor.log_prob(
            planner, ctx, anchor, cfg.anchor_temperature
        )
        x_T = planner.condition(anchor).repeat_interleave(k, 0)
        x_t = chain[:, :-1].reshape(b * k, -1)
        x_s = chain[:, 1:].reshape(b * k, -1)
        t = self.t_from.repeat(b).unsqueeze(-1)
        s = self.t_to.repeat(b).unsqueeze(-1)
        x0_hat = planner.denoise(ctx.repeat_interleave(k), x_t, t, x_T)
        _, mean, std = bridge_step(
            planner.schedule,
            x_t,
            t,
            s,
            x0_hat,
            x_T,
            cfg.eta,
            torch.zeros_like(x_t),
            cfg.min_std_sample,
        )
        step_lp = transition_log_prob(x_s, mean, std.clamp_min(cfg.min_std_logprob))
        return torch.cat([anchor_lp, step_lp.reshape(b, k)], -1), entropy


class ValueNet(nn.Module):
    """A separate critic V(s): its own scene encoder (a copy of the policy's) and head.

    Separate so that value-loss gradients never move the features the policy plans with.
    """

    def __init__(self, encoder: nn.Module, net: NetConfig) -> None:
        super().__init__()
        self.encoder = copy.deepcopy(encoder).requires_grad_(True)
        self.head = Critic(net)

    def forward(self, obs: Tensor) -> Tensor:
        """obs (..., N, F) -> values (..., 1), torchrl's shape for state values."""
        flat = obs.reshape(-1, *obs.shape[-2:])
        return self.head(self.encoder(flat)).reshape(*obs.shape[:-2], 1)
