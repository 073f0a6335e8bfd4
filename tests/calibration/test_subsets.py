"""Frame choice and the block bootstrap: the subset rules, the correlation length of residuals
(against processes whose autocorrelation is known), and block resampling."""

from __future__ import annotations

import numpy as np
import pytest

from osimcal.calibration.subsets import block_bootstrap, choose_frames, correlation_frames
from osimcal.errors import ConfigError


def _ar1(rng, n, m, phi):
    """(n, m, 3) first-order autoregressive noise: autocorrelation phi**lag."""
    x = np.zeros((n, m, 3))
    e = rng.normal(size=(n, m, 3))
    for t in range(1, n):
        x[t] = phi * x[t - 1] + e[t]
    return x


def test_white_residuals_are_uncorrelated_after_one_frame():
    rng = np.random.default_rng(0)
    assert correlation_frames(rng.normal(size=(4000, 6, 3))) == 1


def test_correlation_length_of_an_autoregressive_process():
    rng = np.random.default_rng(1)
    # 0.9 ** 21 = 0.109, 0.9 ** 22 = 0.098: the autocorrelation falls below 0.1 at lag 22
    lag = correlation_frames(_ar1(rng, 20000, 8, 0.9))
    assert 19 <= lag <= 25, lag


def test_gaps_are_ignored_and_the_length_is_capped():
    rng = np.random.default_rng(2)
    x = _ar1(rng, 20000, 8, 0.9)
    x[::7, 2] = np.nan
    x[:, 5] = np.nan  # a marker never seen
    assert 19 <= correlation_frames(x) <= 25
    walk = np.cumsum(rng.normal(size=(500, 4, 3)), axis=0)  # never decorrelates
    assert correlation_frames(walk) == 100  # at most N / 5: at least five blocks
    assert correlation_frames(np.full((50, 2, 3), np.nan)) == 1


def test_block_bootstrap_draws_whole_blocks_with_replacement():
    frames = np.array([0, 3, 6, 9, 12, 15, 18, 21, 24, 27, 40, 41])
    block = 10
    ids = frames // block  # blocks 0, 1, 2 hold 4, 3, 3 frames; block 4 holds 2
    draws = [block_bootstrap(frames, block, np.random.default_rng(seed)) for seed in range(50)]
    for positions in draws:
        drawn = ids[positions]
        kinds, counts = np.unique(drawn, return_counts=True)
        size = {b: int((ids == b).sum()) for b in np.unique(ids)}
        assert all(c % size[b] == 0 for b, c in zip(kinds, counts))  # whole blocks only
        assert sum(c // size[b] for b, c in zip(kinds, counts)) == 4  # as many blocks as there are
    assert len({tuple(p) for p in draws}) > 10  # they differ
    assert np.array_equal(block_bootstrap(frames, block, np.random.default_rng(3)),
                          block_bootstrap(frames, block, np.random.default_rng(3)))
    single = block_bootstrap(frames, 1, np.random.default_rng(4))  # blocks of one frame: the plain bootstrap
    assert single.size == frames.size and np.unique(single).size < frames.size


def test_subset_rules():
    candidates = np.column_stack([np.zeros(100, int), np.arange(100)])
    assert np.array_equal(choose_frames(candidates, 10, "even", 0), np.arange(0, 100, 10))
    random = choose_frames(candidates, 10, "random", 5)
    assert random.size == 10 and np.unique(random).size == 10
    assert np.array_equal(random, choose_frames(candidates, 10, "random", 5))
    assert np.array_equal(choose_frames(candidates, 200, "random", 0), np.arange(100))
    with pytest.raises(ConfigError, match="not one of"):
        choose_frames(candidates, 10, "clever", 0)
