"""Intervals: poses that come back are not new observations (`pose_repeats`), and the posterior
covariance that counts them once (`repeat_covariance`)."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from osimcal.calibration import intervals
from osimcal.calibration.intervals import pose_repeats, repeat_covariance


def _circle(cycles: float, n: int = 300) -> np.ndarray:
    phase = 2 * np.pi * cycles * np.arange(n) / n
    return np.column_stack([np.sin(phase), np.cos(phase), np.full(n, 5.0)])


def test_a_motion_that_comes_back_three_times_repeats_its_poses_three_times():
    # 30 samples, 10 a cycle: each pose is met again in the 2 other cycles, its other neighbours
    # are at least 2 steps of the circle away
    assert pose_repeats(_circle(3), 10, np.array([True, True, False])) == 3.0


def test_a_motion_that_never_comes_back_does_not_repeat():
    ramp = np.column_stack([np.linspace(0, 2, 300), np.linspace(0, -1, 300)])
    assert pose_repeats(ramp, 10, np.array([True, True])) == 1.0
    assert pose_repeats(ramp[:15], 10, np.array([True, True])) == 1.0  # 2 samples: nothing to compare


def test_the_models_placement_in_the_lab_is_not_a_pose():
    q = _circle(3)
    q[:, 2] = np.linspace(0, 10, 300)  # walking forward: the pelvis never comes back
    assert pose_repeats(q, 10, np.array([True, True, False])) == 3.0
    assert pose_repeats(q, 10, np.array([True, True, True])) == 1.0


@dataclass(frozen=True)
class _Problem:
    frame_weights: np.ndarray


def test_repeat_covariance_counts_a_repeating_trials_information_once(monkeypatch):
    rng = np.random.default_rng(3)
    n = 4
    P = np.diag(rng.uniform(0.5, 1.0, n))
    H = [(lambda a: a @ a.T)(rng.normal(size=(n, n))) for _ in range(5)]  # each frame's information
    pairs = np.array([[0, 0], [0, 1], [0, 2], [1, 0], [1, 1]])
    omega = np.array([0.5, 0.5, 0.5, 1.0, 1.0])

    def precision_of(problem, theta, model, q, *, free):
        return P + sum(w * h for w, h in zip(problem.frame_weights, H))

    monkeypatch.setattr(intervals, "joint_precision", precision_of)
    monkeypatch.setattr(intervals, "_prior_precision", lambda problem, theta: P)
    run = SimpleNamespace(coordinate_bounds=lambda: (np.ones(1, dtype=bool), None, None), model=None)
    problem = _Problem(omega)
    precision = precision_of(problem, None, None, None, free=None)
    C = np.linalg.inv(precision)
    np.testing.assert_allclose(repeat_covariance(run, problem, np.zeros(n), None, pairs, precision, {}), C, rtol=1e-9)
    V = repeat_covariance(run, problem, np.zeros(n), None, pairs, precision, {0: 3.0})
    H0 = sum(w * h for w, h in zip(omega[:3], H[:3]))
    np.testing.assert_allclose(V, C @ (3 * H0 + (precision - H0)) @ C, rtol=1e-9, atol=1e-12)
    assert np.linalg.eigvalsh(V - C).min() > -1e-12  # never narrower
    assert np.linalg.eigvalsh(3 * C - V).min() > -1e-12  # at most the trial counted three times less


def test_prior_share_splits_the_posterior_between_data_and_priors():
    """Two parameters: the data measure the first as well as its prior does (share 1/2), say
    nothing of the second (share 1), and a hundred times better than the prior on a third (1/101);
    a combination's share is its variance-weighted mix."""
    data, prior = np.diag([1.0, 0.0, 100.0]), np.eye(3)
    C = np.linalg.inv(data + prior)
    shares = [intervals.prior_share(C, prior, row) for row in np.eye(3)]
    assert np.allclose(shares, [0.5, 1.0, 1.0 / 101.0], rtol=1e-12)
    both = np.array([1.0, 1.0, 0.0])  # variances 1/2 and 1, prior parts 1/4 and 1
    assert intervals.prior_share(C, prior, both) == pytest.approx(1.25 / 1.5, rel=1e-12)
