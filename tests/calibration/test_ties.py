"""What the ties assume (osimcal.calibration.ties): the measured geometry's response to a tied
segment that is in truth scaled unlike its parent, and the covariance it adds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from osimcal.calibration import lsq
from osimcal.calibration.default_job import free_axes
from osimcal.calibration.geometry import linear_geometry
from osimcal.calibration.joint import solve_joint
from osimcal.calibration.parameters import build_parameters
from osimcal.calibration.stage1 import Stage1Problem
from osimcal.calibration.ties import TIE_SD, tie_covariance, tie_responses
from osimcal.model import load_model
from tests.builders import random_poses

WHOLEBODY = Path(__file__).resolve().parents[2] / "models" / "osim" / "wholebody.osim"
TIED = ("scapula_r", "scapula_l")  # the shipped model's sidecar ties each girdle to the thorax
NOISE = 0.002  # m


@pytest.fixture(scope="module")
def subject():
    """The whole-body model with its girdles tied, known factors and 30 frames:
    (model, params, q, kappa, exact marker positions, free coordinates)."""
    model = load_model(WHOLEBODY)
    params = build_parameters(model, list(range(len(model.markers))), uncertain=free_axes(WHOLEBODY), tied=TIED)
    q = random_poses(model, 30, seed=5)
    kappa = np.random.default_rng(5).uniform(0.95, 1.05, params.n_factors)
    problem = _problem(model, params, q, np.zeros((len(q), len(model.markers), 3)))
    exact = problem.geometry.positions(problem.factors(kappa), np.zeros((len(model.markers), 3)))
    free = np.array([not c.locked for c in model.coordinates])[model.independent]
    return model, params, q, kappa, exact, free


def _problem(model, params, q, targets):
    M, D = len(model.markers), len(params.displacements)
    return Stage1Problem(linear_geometry(model, q), targets, np.ones(M), np.ones(len(model.bodies)), params.tie_matrix(),
                         params.displacements, (0.8, 1.2), 0.1, np.full(D, 0.01), np.full((len(q), M), NOISE))


def test_the_estimate_moves_with_a_tied_segment_as_the_response_says(subject):
    """Markers of a subject whose right girdle is 2 % larger than its thorax says: the joint
    estimate moves by the response's column times 0.02 (to 3 % of its largest component), and
    the left girdle's column is another."""
    model, params, q, kappa, exact, free = subject
    theta0 = np.r_[kappa, np.zeros(len(params.displacements))]
    problem = _problem(model, params, q, exact)
    response, follows = tie_responses(problem, theta0, model, q, params, free=free, declared=TIED)
    assert follows == {"scapula_r": "thorax", "scapula_l": "thorax", "talus_r": "tibia_r", "talus_l": "tibia_l",
                       "ulna_r": "humerus_r", "ulna_l": "humerus_l"}  # declared, and without markers of their own
    k = problem.factors(kappa).copy()
    k[model.body_names.index("scapula_r")] *= 1.02
    moved = problem.geometry.positions(k, np.zeros((len(model.markers), 3)))
    lower = np.array([c.range[0] for c in model.coordinates])[model.independent] - 1.0
    upper = np.array([c.range[1] for c in model.coordinates])[model.independent] + 1.0
    theta, _, _ = solve_joint(_problem(model, params, q, moved), theta0, model, q, free=free, lower=lower, upper=upper,
                              settings=lsq.POLISH)
    predicted = response[:, list(follows).index("scapula_r")] * 0.02
    assert np.abs(predicted).max() > 1e-4  # the thorax factor and the arm's take up the girdle
    assert np.abs((theta - theta0) - predicted).max() <= 0.03 * np.abs(predicted).max()
    assert not np.allclose(response[:, list(follows).index("scapula_l")], response[:, list(follows).index("scapula_r")])


def test_the_ties_covariance_is_their_responses_at_the_tie_sd_and_zero_without_ties(subject):
    model, params, q, kappa, exact, free = subject
    theta0 = np.r_[kappa, np.zeros(len(params.displacements))]
    problem = _problem(model, params, q, exact)
    covariance, follows = tie_covariance(problem, theta0, model, q, params, free=free, declared=TIED)
    response, _ = tie_responses(problem, theta0, model, q, params, free=free, declared=TIED)
    np.testing.assert_allclose(covariance, TIE_SD**2 * response @ response.T, rtol=1e-12, atol=0)
    assert np.all(np.linalg.eigvalsh(covariance) >= -1e-12 * np.abs(covariance).max())
    untied = build_parameters(model, list(range(len(model.markers))), uncertain=free_axes(WHOLEBODY), follow_parent=False)
    own = _problem(model, untied, q, exact)
    theta_own = np.r_[np.ones(untied.n_factors), np.zeros(len(untied.displacements))]
    zero, none = tie_covariance(own, theta_own, model, q, untied, free=free)
    assert none == {} and not zero.any()
