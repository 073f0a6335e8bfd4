"""The pose-following skin artefact (osimcal.calibration.skin): which coordinates move a segment's
skin, how the estimate responds to the artefact, and the share of the noise it recovers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from osimcal.calibration import lsq
from osimcal.calibration.default_job import free_axes
from osimcal.calibration.geometry import linear_geometry
from osimcal.calibration.joint import scaled_jacobians, solve_joint
from osimcal.calibration.parameters import build_parameters
from osimcal.calibration.skin import _basis, _moments, adjacent_coordinates, skin_covariance
from osimcal.calibration.stage1 import Stage1Problem
from osimcal.model import load_model
from tests.builders import random_poses
from tests.conftest import shared_path

WHOLEBODY = Path(__file__).resolve().parents[2] / "models" / "osim" / "wholebody.osim"
NOISE = 0.002  # m


def test_a_segments_skin_moves_with_its_own_joint_and_its_childrens_not_with_its_placement():
    model = load_model(shared_path("gait2392", "gait2392_simbody.osim"))
    adjacent = {b.name: [model.coordinates[c].name for c in a] for b, a in zip(model.bodies, adjacent_coordinates(model))}
    assert adjacent["femur_r"] == ["hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r"]
    assert adjacent["tibia_r"] == ["knee_angle_r", "ankle_angle_r"]  # the knee's coupled translations are not angles
    assert adjacent["pelvis"] == ["hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "hip_flexion_l", "hip_adduction_l",
                                  "hip_rotation_l", "lumbar_extension", "lumbar_bending", "lumbar_rotation"]


@pytest.fixture(scope="module")
def subject():
    """The whole-body model scaled by known factors, 40 motion frames and 3 frames of one static
    pose: (model, params, q (43, n), dynamic (43,), factors (P,), exact marker positions)."""
    model = load_model(WHOLEBODY)
    params = build_parameters(model, list(range(len(model.markers))), uncertain=free_axes(WHOLEBODY))
    rng = np.random.default_rng(3)
    q = random_poses(model, 41, seed=3)
    q = np.vstack([np.repeat(q[:1], 3, axis=0), q[1:]])
    kappa = rng.uniform(0.95, 1.05, params.n_factors)
    problem = _problem(model, params, q, np.zeros((len(q), len(model.markers), 3)))
    exact = problem.geometry.positions(problem.factors(kappa), np.zeros((len(model.markers), 3)))
    return model, params, q, np.arange(len(q)) >= 3, kappa, exact


def _problem(model, params, q, targets):
    M, D = len(model.markers), len(params.displacements)
    return Stage1Problem(linear_geometry(model, q), targets, np.ones(M), np.ones(len(model.bodies)), params.tie_matrix(),
                         params.displacements, (0.8, 1.2), 0.1, np.full(D, 0.01), np.full((len(q), M), NOISE))


def _solve(model, problem, theta, q):
    free = np.array([not c.locked for c in model.coordinates])[model.independent]
    lower = np.array([c.range[0] for c in model.coordinates])[model.independent] - 1.0
    upper = np.array([c.range[1] for c in model.coordinates])[model.independent] + 1.0
    theta, q, _ = solve_joint(problem, theta, model, q, free=free, lower=lower, upper=upper, settings=lsq.POLISH)
    return theta, q, free


def _skin_in_metres(model, problem, theta, q, free, dynamic, a):
    """The artefact sum_j a_j b_j of the basis at (theta, q), in metres (F, M, 3)."""
    s = scaled_jacobians(problem, theta, model, q, free=free)[0]
    markers, b = _basis(model, problem, s, q, dynamic)
    e = np.zeros(problem.targets.shape)
    np.add.at(e, (slice(None), markers), b * a[None, :, None] / s.sw[:, markers, None])
    return e, markers, b, s


def test_the_estimate_moves_with_the_skin_as_the_covariance_says(subject):
    """A small artefact along one basis column moves the joint estimate by (C V) of that column,
    the response skin_covariance propagates (to 2 % of the largest component)."""
    model, params, q, dynamic, kappa, exact = subject
    theta0 = np.r_[kappa, np.zeros(len(params.displacements))]
    problem = _problem(model, params, q, exact)
    free = np.array([not c.locked for c in model.coordinates])[model.independent]
    s, J_t, J_q, A_inv, C = scaled_jacobians(problem, theta0, model, q, free=free)
    markers, b = _basis(model, problem, s, q, dynamic)
    _, V, _, _, _ = _moments(s, J_t, J_q, A_inv, C, markers, b, np.ones(len(q)))
    knee_marker = [m.name for m in model.markers].index(next(m.name for m in model.markers if "KNE" in m.name.upper()))
    for j in np.flatnonzero(markers == knee_marker)[[0, -1]]:  # an angle's column and the static-to-motion shift's
        a = np.zeros(markers.size)
        a[j] = 0.3  # about 0.6 mm of skin (NOISE x the unit-RMS feature)
        e, *_ = _skin_in_metres(model, problem, theta0, q, free, dynamic, a)
        theta, _, _ = _solve(model, _problem(model, params, q, exact + e), theta0, q)
        predicted = C @ V[:, j] * a[j]
        assert np.abs((theta - theta0) - predicted).max() <= 0.02 * np.abs(predicted).max(), j


@pytest.mark.parametrize("share", [0.0, 0.5])
def test_the_pose_share_of_the_noise_is_recovered(subject, share):
    """Markers with white noise of SD 2 mm plus a pose-following artefact of `share` x its variance
    (drawn from the module's own model): the moments give the share back (within 0.1 of 0 without
    one, 40 % of 0.5 with it), and a covariance it adds."""
    model, params, q, dynamic, kappa, exact = subject
    rng = np.random.default_rng(11)
    theta0 = np.r_[kappa, np.zeros(len(params.displacements))]
    probe = _problem(model, params, q, exact)
    free = np.array([not c.locked for c in model.coordinates])[model.independent]
    s = scaled_jacobians(probe, theta0, model, q, free=free)[0]
    markers, _ = _basis(model, probe, s, q, dynamic)
    e, *_ = _skin_in_metres(model, probe, theta0, q, free, dynamic, rng.normal(0.0, np.sqrt(share), markers.size))
    noisy = exact + e + rng.normal(0.0, NOISE, exact.shape)
    problem = _problem(model, params, q, noisy)
    theta, q_fit, free = _solve(model, problem, theta0, q)
    covariance, summary = skin_covariance(problem, theta, model, q_fit, free=free, dynamic=dynamic)
    if share == 0.0:
        assert summary["pose_share"] <= 0.1, summary
    else:
        assert abs(summary["pose_share"] - share) <= 0.4 * share, summary
        assert np.trace(covariance) > 0.0
