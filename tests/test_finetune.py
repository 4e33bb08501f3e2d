"""Choosing best.pt (only the training families count, never the held-out one) and the
planner's optimiser groups."""

from __future__ import annotations

import pytest
import torch

from rl_bridge.errors import ConfigError
from rl_bridge.policies.bridge import actor_optimizer
from rl_bridge.policy import BridgePlanner, PlannerConfig
from rl_bridge.train.finetune import FinetuneConfig, check_config
from rl_bridge.train.validation import selection_score
from rl_bridge.trajectory import Normalizer


def test_held_out_family_never_chooses_the_checkpoint():
    results = {
        "clear": {"success_rate": 100.0},
        "oncoming": {"success_rate": 90.0},
        "oncoming-hard": {"success_rate": 0.0},
    }
    assert selection_score(results, ["oncoming", "clear", "parked"]) == 95.0
    results["oncoming-hard"]["success_rate"] = 100.0
    assert selection_score(results, ["oncoming", "clear", "parked"]) == 95.0


def test_classifier_has_its_own_learning_rate():
    planner = BridgePlanner(PlannerConfig(), torch.randn(60, 21), Normalizer.identity())
    opt = actor_optimizer(planner, 3e-5, 1e-4)
    rest, classifier = opt.param_groups
    assert (rest["lr"], classifier["lr"]) == (3e-5, 1e-4)
    assert {id(p) for p in classifier["params"]} == {id(p) for p in planner.classifier.parameters()}
    n_params = len(list(planner.parameters()))
    assert len(rest["params"]) + len(classifier["params"]) == n_params
    same = actor_optimizer(planner, 3e-5, None)
    assert [g["lr"] for g in same.param_groups] == [3e-5, 3e-5]


def test_only_the_gaussian_starts_without_a_pretrained_checkpoint():
    with pytest.raises(ConfigError, match="config key 'init': policy 'bridge'"):
        check_config(FinetuneConfig(init=None))
    check_config(FinetuneConfig(init=None, policy="gaussian"))
