"""Choosing the frames of a calibration's geometric stage.

Frames are pooled across trials as (trial index, frame index) pairs. Three rules:
- "random": a random subset (without replacement) — the paper's random subset;
- "even": evenly spaced frames;
- "diverse": the most diverse poses: k-means on the marker clouds (standardised), and from
  each cluster the frame nearest its centre.
Deterministic for a given seed. The uncertainty's bootstrap resamples blocks of consecutive
frames (`block_bootstrap`), as long as the residuals stay correlated (`correlation_frames`).
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.vq import kmeans2

from ..errors import ConfigError

__all__ = ["choose_frames", "correlation_frames", "longest_lag", "block_bootstrap", "SUBSET_RULES"]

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


def longest_lag(n_frames: int, min_blocks: int = 5) -> int:
    """The longest lag (frames) `correlation_frames` looks at in a trial of `n_frames`: it
    returns this when the residuals are still alike there (their correlation is not measured)."""
    return max(1, int(n_frames) // min_blocks)


def correlation_frames(residuals, threshold: float = 0.1, min_blocks: int = 5) -> int:
    """How many frames apart marker residuals stop being alike: the first lag at which their
    autocorrelation (each marker axis demeaned; averaged over markers and axes) falls below
    `threshold`, at most N / `min_blocks`.

    residuals : (N, M, 3) model minus measured positions over a trial, NaN where absent.
    """
    r = np.asarray(residuals, dtype=float).reshape(residuals.shape[0], -1)
    N = r.shape[0]
    present = ~np.isnan(r)
    counts = present.sum(axis=0)
    r = np.where(present, r - np.nanmean(np.where(counts > 0, r, 0.0), axis=0), 0.0)
    longest = longest_lag(N, min_blocks)
    if N < 2 or not present.any():
        return 1
    spectrum = np.fft.rfft(r, n=2 * N, axis=0)
    acf = np.fft.irfft(spectrum * spectrum.conj(), axis=0)[: longest + 1].sum(axis=1)
    if acf[0] <= 0:
        return 1
    below = np.flatnonzero(acf / acf[0] < threshold)
    return int(below[0]) if below.size else longest


def block_bootstrap(frames: np.ndarray, block: int, rng) -> np.ndarray:
    """A block-bootstrap resample of one trial's fitted frames: the trial cut into consecutive
    blocks of `block` frames, as many blocks drawn with replacement as hold fitted frames, and
    the positions (into `frames`) of the fitted frames in them. With noise correlated in time,
    resampling single frames would treat neighbours as independent and give too narrow spreads."""
    frames = np.asarray(frames)
    ids = frames // max(1, int(block))
    blocks = np.unique(ids)
    drawn = rng.choice(blocks, size=blocks.size, replace=True)
    return np.concatenate([np.flatnonzero(ids == b) for b in drawn])
