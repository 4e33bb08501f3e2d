"""Anchors: K typical plans from k-means over normalised (path, speed), and nearest assignment.

Shapes:
    N: plans in the training set, K: anchors (60 by default, the paper's best), D: plan dim (21).
    plans: (N, D) normalised; anchors: (K, D) normalised float32, kept as a buffer of the model.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

N_ANCHORS = 60


def fit_anchors(
    plans: Tensor,
    k: int = N_ANCHORS,
    seed: int = 0,
    n_init: int = 4,
    max_iter: int = 300,
    stops: Tensor | None = None,
    n_stops: int = 0,
) -> Tensor:
    """K-means centres of normalised plans (N, D) -> anchors (K, D), float32.

    Path and speed cluster together (paper Sec. 3.1); the z-scoring beforehand keeps metres
    and m/s on one scale. Same plans and seed give the same anchors; they are sorted by
    (speed, final lateral offset) so that anchor indices read in a stable, meaningful order.
    With ``n_stops``, that many of the K are fitted to the plans where the mask ``stops`` (N,)
    holds, and the other K - n_stops to all plans: stopping behind a standing column is about
    1 % of the demonstrated plans, too few for a centre of its own in one k-means, so the
    slowest anchor sits at 3-4 m/s and the bridge must carry a stop from there.
    """
    centres = _kmeans(plans, k - n_stops, seed, n_init, max_iter)
    if n_stops:  # too few stops: _kmeans says so
        centres = np.concatenate([_kmeans(plans[stops], n_stops, seed, n_init, max_iter), centres])
    order = np.lexsort((centres[:, -2], centres[:, -1]))
    return torch.from_numpy(centres[order]).float()


def _kmeans(plans: Tensor, k: int, seed: int, n_init: int, max_iter: int) -> np.ndarray:
    if plans.ndim != 2 or plans.shape[0] < k:
        raise ValueError(f"k-means with k={k} needs at least {k} plans (N, D), got {plans.shape}")
    # imported here: scikit-learn costs 1.5 s to import, and every evaluation and collector
    # worker imports this module without clustering anything
    from sklearn.cluster import KMeans

    km = KMeans(n_clusters=k, n_init=n_init, max_iter=max_iter, random_state=seed)
    km.fit(plans.detach().cpu().double().numpy())
    return km.cluster_centers_


def nearest_anchor(x: Tensor, anchors: Tensor, chunk: int = 4096) -> Tensor:
    """Index (...,) of the Euclidean-nearest anchor (K, D) to each plan x (..., D).

    Exact squared differences rather than torch.cdist, whose matrix-product shortcut can pick the
    wrong anchor among near ties; chunks bound the (chunk, K, D) temporary.
    """
    flat = x.reshape(-1, x.shape[-1])
    anchors = anchors.to(flat)
    idx = [(part.unsqueeze(1) - anchors).square().sum(-1).argmin(-1) for part in flat.split(chunk)]
    out = torch.cat(idx) if idx else flat.new_zeros(0, dtype=torch.long)
    return out.reshape(x.shape[:-1])
