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
