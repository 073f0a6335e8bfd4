"""Choosing the frames of a calibration's geometric stage.

Frames are pooled across trials as (trial index, frame index) pairs. Three rules:
- "random": a random subset (without replacement) — the paper's random subset; bootstrap
  resamples for the uncertainty draw with replacement instead;
- "even": evenly spaced frames;
- "diverse": the most diverse poses: k-means on the marker clouds (standardised), and from
  each cluster the frame nearest its centre.
Deterministic for a given seed.
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.vq import kmeans2

from ..errors import ConfigError

__all__ = ["choose_frames", "bootstrap_frames", "SUBSET_RULES"]

SUBSET_RULES = ("random", "even", "diverse")


def choose_frames(candidates: np.ndarray, n: int, rule: str, seed: int, coordinates=None) -> np.ndarray:
    """Indices into `candidates` (C, 2) of the chosen frames (at most n; all when C <= n).

    coordinates : (C, D) a description of each candidate's pose, e.g. its marker cloud
        ("diverse" only).
    """
    C = candidates.shape[0]
    if rule not in SUBSET_RULES:
        raise ConfigError(f"frame subset rule '{rule}' is not one of {', '.join(SUBSET_RULES)}")
    if n <= 0:
        raise ConfigError(f"number of calibration frames must be positive, got {n}")
    if C <= n:
        return np.arange(C)
    rng = np.random.default_rng(seed)
    if rule == "random":
        return np.sort(rng.choice(C, size=n, replace=False))
    if rule == "even":
        return np.unique(np.floor(np.arange(n) * C / n).astype(int))
    X = np.asarray(coordinates, dtype=float)
    spread = X.std(axis=0)
    Z = (X - X.mean(axis=0)) / np.where(spread > 0, spread, 1.0)
    centres, labels = kmeans2(Z, n, seed=rng, minit="++", iter=30)
    chosen = []
    for c in range(n):
        members = np.flatnonzero(labels == c)
        if members.size:
            chosen.append(members[np.argmin(((Z[members] - centres[c]) ** 2).sum(axis=1))])
    return np.unique(chosen)


def bootstrap_frames(C: int, n: int, rng) -> np.ndarray:
    """n indices drawn with replacement from C candidates."""
    return rng.integers(0, C, size=min(n, C) if C > 0 else 0)
