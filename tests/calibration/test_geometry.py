"""Segment factors and marker offsets acting on the kinematics: the linear decomposition, the
analytic stage-1 Jacobians, and the written model against OpenSim."""

from __future__ import annotations

import numpy as np
import pytest

from osimcal.calibration.geometry import linear_geometry, scaled_model, segment_lengths
from osimcal.calibration.parameters import build_parameters, mirror_name
from osimcal.calibration.stage1 import FactorPrior, Stage1Problem, _jacobian, _mask, _residuals, isotropy_prior, stack_priors
from osimcal.model import load_model
from tests.builders import random_poses

MODELS = [
    ("gait2392", "gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml"),
    ("leg39", "leg39.osim", None),
    ("arm26", "arm26.osim", None),
    # a ScapulothoracicJoint (ellipsoid radii with the thorax, winging origin with the scapula)
    # and a PointConstraint; an OpenSim 3.0 document
    ("corpus/opensim-core/ik", "subject1_abdbonepin.osim", None),
    ("corpus/opensim-core/formats", "ThoracoscapularShoulderModel.osim", None),
]


def _load(shared, case, name, markers):
    return load_model(shared(case, name), markers=shared(case, markers) if markers else None)


@pytest.mark.parametrize("case,name,markers", MODELS)
def test_linear_geometry_reproduces_scaled_kinematics(shared, case, name, markers):
    model = _load(shared, case, name, markers)
    q = random_poses(model, 6, seed=2)
    rng = np.random.default_rng(0)
    k = rng.uniform(0.85, 1.15, len(model.bodies))
    d = rng.normal(0, 0.02, (len(model.markers), 3))
    expected = scaled_model(model, k, d).marker_positions(q)
    np.testing.assert_allclose(linear_geometry(model, q).positions(k, d), expected, atol=1e-12)
    # and the factors really change the kinematics
    assert np.abs(expected - model.marker_positions(q)).max() > 1e-3
    # per-axis factors (B, 3)
    k3 = rng.uniform(0.85, 1.15, (len(model.bodies), 3))
    np.testing.assert_allclose(linear_geometry(model, q).positions(k3, d), scaled_model(model, k3, d).marker_positions(q), atol=1e-12)


def _problem(model, q, targets, params):
    """A stage with every prior switched on (offsets, a linear factor prior, per-axis isotropy),
    per-marker noise and frame weights, so that all their rows show in the check."""
    rng = np.random.default_rng(7)
    isotropy = isotropy_prior(params.n_factors, 0.02) if params.per_axis else None
    lengths = FactorPrior(rng.normal(0, 5.0, (2, params.n_factors)), rng.normal(0, 1.0, 2))
    D, F, M = len(params.displacements), q.shape[0], len(model.markers)
    return Stage1Problem(linear_geometry(model, q), targets, np.ones(M), np.full(len(model.bodies), 1.05), params.tie_matrix(),
                         params.displacements, (0.8, 1.2), 0.05, rng.uniform(0.005, 0.03, D), rng.uniform(0.002, 0.01, (F, M)),
                         rng.uniform(0.2, 1.0, F), stack_priors(lengths, isotropy))


@pytest.mark.parametrize("per_axis", [False, True])
@pytest.mark.parametrize("case,name,markers", MODELS)
def test_stage1_jacobian_matches_finite_differences(shared, case, name, markers, per_axis):
    model = _load(shared, case, name, markers)
    q = random_poses(model, 4, seed=3)
    params = build_parameters(model, list(range(len(model.markers))), uncertain={m: "xyz" for m in model.marker_names},
                              symmetric=True, per_axis=per_axis)
    targets = model.marker_positions(q) + 0.01
    targets[1, 0] = np.nan
    problem = _problem(model, q, targets, params)
    rng = np.random.default_rng(4)
    theta = np.r_[rng.uniform(0.9, 1.1, params.n_factors), rng.normal(0, 0.01, len(params.displacements))]
    present, sw = _mask(problem)
    J = _jacobian(theta, problem, present, sw)
    h = 1e-7
    for j in range(theta.size):
        e = np.zeros_like(theta)
        e[j] = h
        fd = (_residuals(theta + e, problem, present, sw) - _residuals(theta - e, problem, present, sw)) / (2 * h)
        np.testing.assert_allclose(J[:, j], fd, rtol=1e-6, atol=1e-6 * np.abs(J).max())


def test_parameters_ties(shared):
    model = _load(shared, "gait2392", "gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml")
    tracked = list(range(len(model.markers)))
    params = build_parameters(model, tracked)
    names = params.factor_names()
    # talus has no markers: it follows the tibia; toes likewise follow the calcaneus
    assert "tibia_r+talus_r" in names and "calcn_r+toes_r" in names
    assert len(params.displacements) == 3 * len(model.markers)  # every marker has fixed=false
    sym = build_parameters(model, tracked, symmetric=True)
    assert sym.n_factors == 5  # pelvis, torso, and the femur, tibia+talus, calcn+toes pairs
    assert any("femur_r" in n and "femur_l" in n for n in sym.factor_names())
    assert mirror_name("femur_r") == "femur_l" and mirror_name("r_humerus") == "l_humerus" and mirror_name("pelvis") is None
    assert mirror_name("RightThigh") == "LeftThigh" and mirror_name("upright_r") == "upright_l"
    only = build_parameters(model, tracked, uncertain={"R.ASIS": "xz"})
    assert [params.marker_names[m] + "xyz"[a] for m, a in only.displacements] == ["R.ASISx", "R.ASISz"]


def test_segment_lengths_scale_with_factors(shared):
    model = _load(shared, "gait2392", "gait2392_simbody.osim", None)
    base = segment_lengths(model)
    k = np.full(len(model.bodies), 1.1)
    scaled = segment_lengths(model, k)
    assert set(base) == set(scaled) and len(base) == 11
    for key in base:
        assert scaled[key] == pytest.approx(1.1 * base[key])
    # femur length: hip to knee centre at the default knee angle, about 40 cm in gait2392
    assert base["femur_r->tibia_r"] == pytest.approx(0.3958, abs=2e-3)


def test_bounded_step_is_the_box_constrained_minimum():
    """The step of a quadratic model under box bounds, against scipy's bounded least squares."""
    from scipy.optimize import lsq_linear

    from osimcal.calibration.lsq import bounded_step

    rng = np.random.default_rng(3)
    for trial in range(20):
        n = 8
        J = rng.normal(size=(30, n)) @ np.diag(rng.uniform(0.1, 3.0, n))
        r = rng.normal(size=30) * 3.0
        theta = rng.uniform(-1.0, 1.0, n)
        lo, hi = np.full(n, -1.0), np.full(n, 1.0)
        theta[:2] = (lo[0], hi[1])  # two parameters start on a bound
        step = bounded_step(J.T @ J, -J.T @ r, theta, lo, hi)
        # min |J (theta + s - theta) + r|^2 over lo <= theta + s <= hi
        best = lsq_linear(J, -r + J @ theta, bounds=(lo, hi), tol=1e-12).x - theta
        assert np.all(theta + step >= lo - 1e-12) and np.all(theta + step <= hi + 1e-12)
        cost = lambda s: np.sum((J @ s + r) ** 2)  # noqa: E731
        assert cost(step) <= cost(best) * (1 + 1e-6) + 1e-9, trial


@pytest.mark.parametrize("case,name,markers", MODELS)
def test_calibration_kinematics_follow_the_scaling_rule(shared, case, name, markers):
    """The calibration's scaled kinematics are those of the model written by OpenSim's scaling
    rule (leg39: knee translations driven by coupler constraints scale with the femur)."""
    from osimcal.scaling.rules import scale_model

    model = _load(shared, case, name, markers)
    k = np.random.default_rng(3).uniform(0.8, 1.2, len(model.bodies))
    written = scale_model(model, {b.name: float(k[i]) for i, b in enumerate(model.bodies)})
    q = random_poses(model, 6, seed=4)
    np.testing.assert_allclose(scaled_model(model, k).marker_positions(q), written.marker_positions(q), atol=1e-12)


@pytest.mark.parametrize("joint_type", ["EllipsoidJoint", "ScapulothoracicJoint", "ConstantCurvatureJoint"])
def test_joint_shapes_decompose_exactly_and_follow_the_scaling_rule(tmp_path, joint_type):
    """Ellipsoid radii scale with the parent's factors, the winging origin (x, y) and the bent
    length (y) with the child's: linear in the factors, and as the scaling rule writes them (which
    tests/scaling checks against OpenSim's Model.scale for these joints)."""
    from osimcal.scaling.rules import scale_model
    from tests.builders import two_body_model_joined_by

    path = tmp_path / "shaped.osim"
    path.write_text(two_body_model_joined_by(joint_type))
    model = load_model(path)
    q = random_poses(model, 6, seed=2)
    rng = np.random.default_rng(0)
    k = rng.uniform(0.8, 1.2, (len(model.bodies), 3))
    d = rng.normal(0, 0.02, (len(model.markers), 3))
    expected = scaled_model(model, k, d).marker_positions(q)
    np.testing.assert_allclose(linear_geometry(model, q).positions(k, d), expected, atol=1e-12)
    written = scale_model(model, {b.name: k[i] for i, b in enumerate(model.bodies)})
    np.testing.assert_allclose(scaled_model(model, k).body_transforms(q), written.body_transforms(q), atol=1e-12)
    on_bodies = [i for i, m in enumerate(model.markers) if m.frame in ("/ground", *(f"/bodyset/{b.name}" for b in model.bodies))]
    np.testing.assert_allclose(scaled_model(model, k).marker_positions(q)[:, on_bodies], written.marker_positions(q)[:, on_bodies], atol=1e-12)
