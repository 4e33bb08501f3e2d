"""K-means anchors and nearest-anchor assignment."""

from __future__ import annotations

import pytest
import torch

from rl_bridge.anchors import fit_anchors, nearest_anchor
from rl_bridge.trajectory import PLAN_DIM


def test_nearest_anchor_is_the_true_nearest() -> None:
    gen = torch.Generator().manual_seed(0)
    anchors = torch.randn(60, PLAN_DIM, generator=gen)
    x = torch.randn(2, 150, PLAN_DIM, generator=gen)
    idx = nearest_anchor(x, anchors, chunk=64)
    assert idx.shape == (2, 150) and idx.dtype == torch.long
    dist = ((x[..., None, :] - anchors) ** 2).sum(-1)  # (2, 150, 60)
    brute = torch.tensor([[min(range(60), key=lambda k: float(d[k])) for d in row] for row in dist])
    assert torch.equal(idx, brute)
    assert torch.equal(nearest_anchor(anchors, anchors), torch.arange(60))


def test_nearest_anchor_resolves_near_ties_exactly() -> None:
    """Far from the origin a matrix-product distance loses the digits that separate anchors."""
    base = torch.full((PLAN_DIM,), 1000.0)
    anchors = torch.stack([base, base + 1e-3])
    x = (base + 0.6e-3).expand(5, PLAN_DIM)
    assert torch.equal(nearest_anchor(x, anchors), torch.ones(5, dtype=torch.long))


def _blobs(n: int, k: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    centres = 10.0 * torch.randn(k, PLAN_DIM, generator=gen)
    labels = torch.arange(n) % k
    return centres[labels] + 0.1 * torch.randn(n, PLAN_DIM, generator=gen), centres


def test_kmeans_is_seeded_and_reproducible() -> None:
    plans, _ = _blobs(300, 12, seed=1)
    jittered = plans + 3.0 * torch.randn(plans.shape, generator=torch.Generator().manual_seed(9))
    first = fit_anchors(jittered, k=20, seed=3, n_init=2)
    assert first.shape == (20, PLAN_DIM) and first.dtype == torch.float32
    assert torch.equal(first, fit_anchors(jittered, k=20, seed=3, n_init=2))
    assert bool((first[1:, -1] >= first[:-1, -1]).all())  # sorted by speed


def test_kmeans_recovers_separated_clusters() -> None:
    plans, centres = _blobs(240, 6, seed=2)
    anchors = fit_anchors(plans, k=6, seed=0, n_init=2)
    matched = centres[nearest_anchor(anchors, centres)]
    assert (matched - anchors).abs().max() < 0.1
    with pytest.raises(ValueError):
        fit_anchors(plans[:5], k=6)


def test_stop_anchors_cover_a_rare_cluster_one_kmeans_merges() -> None:
    """1 % of the plans at speed -3 (a stop): one k-means of 3 spends no centre on them, 1 of
    the 3 fitted to the stops alone sits on them."""
    gen = torch.Generator().manual_seed(4)
    common = torch.randn(990, PLAN_DIM, generator=gen) * 0.3
    common[:, 0] += 4.0 * (torch.arange(990) % 3)  # three common clusters far apart in x
    stop = torch.randn(10, PLAN_DIM, generator=gen) * 0.05
    stop[:, -1] -= 3.0
    plans = torch.cat([common, stop])
    is_stop = plans[:, -1] < -2.0
    plain = fit_anchors(plans, k=3, seed=0, n_init=2)
    with_stop = fit_anchors(plans, k=3, seed=0, n_init=2, stops=is_stop, n_stops=1)
    assert plain[:, -1].min() > -1.0
    assert with_stop.shape == (3, PLAN_DIM)
    assert (with_stop[0] - stop.mean(0)).abs().max() < 0.1  # sorted by speed: the stop first
    assert torch.equal(with_stop, fit_anchors(plans, 3, 0, 2, stops=is_stop, n_stops=1))
    with pytest.raises(ValueError, match="k-means with k=2 needs at least 2 plans"):
        fit_anchors(plans, k=3, stops=torch.arange(1000) == 0, n_stops=2)
