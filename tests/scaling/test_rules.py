"""scale_model: OpenSim 4.6's value rules, checked analytically and against OpenSim's Model.scale."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from lxml import etree

from osimcal.errors import ConfigError, OsimcalWarning, UnsupportedComponentError
from osimcal.model import load_model
from osimcal.model.functions import LinearFunction, MultiplierFunction
from osimcal.model.parse import model_from_tree
from osimcal.model.write import write_model
from osimcal.scaling import scale_model
from osimcal.scaling.measurements import setup_factors
from osimcal.scaling.rules import scale_inertia
from osimcal.scaling.setup import read_scale_setup
from osimcal.mocap import read_markers
from tests.builders import constant, legacy_model_30000, linear, simm_spline, two_body_model, two_body_model_joined_by
from tests.scaling.helpers import case_paths, compare, opensim_fk_error, opensim_scale, random_factors

TRANSLATIONS = [
    ("", (0.0, 0.0, 1.0), constant(0.1)),
    ("k", (1.0, 0.0, 0.0), simm_spline([-2, -1, 0, 0.5, 1.5, 2], [0.1, -0.2, 0.0, 0.3, 0.1, -0.1])),
    ("", (0.0, 1.0, 0.0), constant(0.2)),
    ("k", (1.0, 0.0, 0.0), simm_spline([-2, -1, 0, 1, 2], [0.01, 0.02, 0.0, -0.015, 0.03])),
    ("k", (0.0, 0.6, 0.8), linear(0.05, 0.3)),
    ("", (0.0, 0.0, 2.0), constant(0.01)),  # non-unit axis: the scale uses it as written
]


def _model(tmp_path, **kwargs):
    path = tmp_path / "two.osim"
    path.write_text(two_body_model("PinJoint", **kwargs))
    return load_model(path)


# ----------------------------------------------------------------------------- analytic rules

def test_cylinder_inertia_heuristic_and_uniform_rule():
    m, I = scale_inertia(8.0, [0.15, 0.04, 0.16, 0, 0, 0], [1.1, 1.2, 1.3], True)
    assert m == pytest.approx(8.0 * 1.1 * 1.2 * 1.3)
    np.testing.assert_allclose(I[:3], [0.3703128, 0.0981552, 0.3703128], rtol=1e-6)
    m, I = scale_inertia(2.0, [0.1, 0.02, 0.1, 0.01, 0.0, -0.02], [1.2] * 3, False)
    assert m == 2.0
    np.testing.assert_allclose(I, np.array([0.1, 0.02, 0.1, 0.01, 0.0, -0.02]) * 1.44, rtol=1e-15)
    _, I = scale_inertia(2.0, [0.1, 0.02, 0.1, 0.01, 0.0, -0.02], [1.2] * 3, True)
    np.testing.assert_allclose(I, np.array([0.1, 0.02, 0.1, 0.01, 0.0, -0.02]) * 1.44 * 1.728, rtol=1e-15)
    assert not np.any(scale_inertia(0.0, [1, 1, 1, 0, 0, 0], [1, 2, 3], True)[1])  # massless: zero inertia


def test_values_rules_on_a_small_model(tmp_path):
    model = _model(tmp_path, b2_axes=[("k", (0.2, 0.1, 1.0), linear()), *TRANSLATIONS[1:3], *TRANSLATIONS[3:]])
    s1, s2 = np.array([0.9, 1.1, 1.3]), np.array([1.2, 0.8, 1.05])
    scaled = scale_model(model, {"b1": s1, "b2": s2})
    j1, j2 = (scaled.joints[scaled.joint_names.index(n)] for n in ("j1", "j2"))
    # parent side x s(parent), child side x s(child); ground frames unchanged
    np.testing.assert_allclose(j1.X_P_F[:3, 3], model.joints[0].X_P_F[:3, 3], rtol=0)
    np.testing.assert_allclose(j2.X_P_F[:3, 3], model.joints[1].X_P_F[:3, 3] * s1, rtol=1e-15)
    np.testing.assert_allclose(j2.X_B_M[:3, 3], model.joints[1].X_B_M[:3, 3] * s2, rtol=1e-15)
    # translation functions: wrapped in MultiplierFunction(axis as written . s(parent)), DOF untouched
    axes = j2.axes[3:]
    assert [type(a.function) for a in axes] == [MultiplierFunction] * 3
    assert [a.function.scale for a in axes] == pytest.approx([1.0 * 0.9, 0.6 * 1.1 + 0.8 * 1.3, 2.0 * 1.3])
    assert isinstance(scaled.joints[0].axes[0].function, LinearFunction)
    # markers x s of the base body of their frame (also on an offset frame of an offset frame)
    for a, b in zip(model.markers, scaled.markers):
        s = {0: s1, 1: s2}.get(a.body, np.ones(3))
        np.testing.assert_allclose(b.location, a.location * s, rtol=1e-15)
    # masses, centres of mass; mass normalisation to the subject mass
    assert [b.mass for b in scaled.bodies] == pytest.approx([2 * s1.prod(), 1 * s2.prod()])
    np.testing.assert_allclose(scaled.bodies[0].mass_center, model.bodies[0].mass_center * s1)
    kept = scale_model(model, {"b1": s1}, mass=12.0, preserve_mass_distribution=True)
    assert [b.mass for b in kept.bodies] == pytest.approx([8.0, 4.0])
    # scaling twice multiplies an existing MultiplierFunction's scale
    twice = scale_model(scaled, {"b1": s1})
    assert [a.function.scale for a in twice.joints[1].axes[3:]] == pytest.approx([0.9 * 0.9, (0.66 + 1.04) ** 2, (2 * 1.3) ** 2])


def test_input_model_and_document_are_untouched(tmp_path):
    model = _model(tmp_path)
    before = etree.tostring(model.document)
    locations = [m.location.copy() for m in model.markers]
    scale_model(model, {"b1": 1.3, "b2": (1.1, 0.9, 1.2)}, mass=50.0)
    assert etree.tostring(model.document) == before
    assert all(np.array_equal(a, m.location) for a, m in zip(locations, model.markers))


@pytest.mark.parametrize("factors,match", [
    ({"b1": 0.0}, "b1"), ({"b1": (1.0, -1.0, 1.0)}, "b1"), ({"b2": (1.0, float("nan"), 1.0)}, "b2"),
    ({"nobody": 1.1}, "nobody"), ({"b1": (1.0, 2.0)}, "b1"), ({"b1": "big"}, "b1"),
])
def test_bad_factors_are_config_errors(tmp_path, factors, match):
    model = _model(tmp_path)
    with pytest.raises(ConfigError, match=match):
        scale_model(model, factors)


@pytest.mark.parametrize("mass", [0.0, -70.0, float("nan"), "heavy"])
def test_bad_mass_is_a_config_error(tmp_path, mass):
    with pytest.raises(ConfigError, match="mass"):
        scale_model(_model(tmp_path), {"b1": 1.1}, mass=mass)


def test_a_legacy_document_is_scaled_in_its_4x_conversion_with_a_warning(tmp_path):
    path = tmp_path / "legacy.osim"
    path.write_text(legacy_model_30000())
    legacy = load_model(path)
    with pytest.warns(OsimcalWarning, match="version 30000: scaled in its 4.x conversion"):
        scaled = scale_model(legacy, {"b1": 1.1})
    assert scaled.version >= 30500 and scaled.document.getroot().find(".//JointSet") is not None
    assert legacy.version == 30000  # the input is not modified


def test_non_uniform_factors_on_a_coupled_translation_parent_are_refused(shared):
    model = load_model(shared("leg39", "leg39.osim"))
    factors = {b.name: np.array([1.1, 1.0, 1.0]) for b in model.bodies}
    with pytest.raises(ConfigError, match="CoordinateCouplerConstraint"):
        scale_model(model, factors)


# ----------------------------------------------------------------------------- against OpenSim

def _setup_factors(shared):
    setup = read_scale_setup(shared("gait2392", "subject01_Setup_Scale.xml"))
    model = load_model(setup.model_file, markers=setup.marker_set_file)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return setup_factors(model, setup, read_markers(setup.scaler_marker_file))[0]


@pytest.mark.parametrize("case,kind,preserve", [
    ("gait2392", "setup", True), ("gait2392", "random", False), ("gait2392", "random", True),
    ("arm26", "random", False), ("arm26", "uniform", True), ("leg39", "random", False), ("leg39", "random", True),
])
def test_same_factors_same_model_as_opensim(osim, shared, tmp_path, case, kind, preserve):
    model_path, marker_set = case_paths(shared, case)
    model = load_model(model_path, markers=marker_set)
    if kind == "setup":
        factors = _setup_factors(shared)
    elif kind == "uniform":
        factors = {b.name: np.full(3, f) for b, f in zip(model.bodies, np.random.default_rng(5).uniform(0.8, 1.2, len(model.bodies)))}
    else:
        factors = random_factors(model, seed=len(case) + preserve)
    ours = scale_model(model, factors, mass=72.6, preserve_mass_distribution=preserve)
    theirs_path = opensim_scale(osim, model_path, marker_set, factors, tmp_path / "theirs.osim", preserve=preserve, mass=72.6)
    errors = compare(ours, load_model(theirs_path))
    assert errors["bodies"] < 1e-9 and errors.get("markers", 0.0) < 1e-9 and errors["mass_center"] < 1e-12, errors
    assert errors["mass"] < 1e-9 and errors["inertia"] < 1e-9, errors
    assert errors["muscles"] < 1e-6, errors
    assert sum(b.mass for b in ours.bodies) == pytest.approx(72.6, rel=1e-12)
    # our file loads in OpenSim 4.6, and OpenSim's FK of it agrees with ours
    ours_path = write_model(ours, tmp_path / "ours.osim")
    osim.Model(str(ours_path)).initSystem()
    assert opensim_fk_error(osim, ours_path, load_model(ours_path)) < 1e-9


@pytest.mark.parametrize("model_file", ["opensim-core/tracking10dof/subject01.osim",  # version 30000
                                        "opensim-core/gait2392_walks/subject01_gait2392_scaled.osim",  # 20303
                                        "opensim-core/ik/constraintTest_ikOnly.osim"])  # 20302
def test_legacy_corpus_models_scale_as_opensim_scales_them(osim, shared, tmp_path, model_file):
    """OpenSim 4.6 converts a 2.x/3.x model on loading and scales that: so does scale_model."""
    model_path = shared("corpus", *model_file.split("/"))
    model = load_model(model_path)
    factors = random_factors(model, seed=len(model_file))
    with pytest.warns(OsimcalWarning, match="4.x conversion"):
        ours = scale_model(model, factors, mass=70.0)
    theirs = load_model(opensim_scale(osim, model_path, None, factors, tmp_path / "theirs.osim", mass=70.0))
    errors = compare(ours, theirs)
    # OpenSim prints its conversion's offset frames rounded (6 digits): its printed, unscaled
    # conversion of constraintTest poses 1.2e-6 m from its own FK of the 3.x file, where osimcal's
    # conversion poses within 1e-15 m of it. So bodies and markers to 5e-6 m here, and the FK of
    # the file osimcal writes, in OpenSim, to 1e-9 m below.
    assert errors["bodies"] < 5e-6 and errors.get("markers", 0.0) < 5e-6 and errors["mass"] < 1e-9, errors
    assert errors["muscles"] < 1e-5, errors
    # and the inertia by up to 3e-6 of its value (the same print of tracking10dof): relative, 1e-5
    ours_I, theirs_I = (np.array([b.inertia for b in m.bodies]) for m in (ours, theirs))
    assert np.all(np.abs(ours_I - theirs_I) <= 1e-5 * np.abs(theirs_I).max(axis=1, keepdims=True) + 1e-15), (ours_I, theirs_I)
    ours_path = write_model(ours, tmp_path / "ours.osim")
    assert opensim_fk_error(osim, ours_path, load_model(ours_path)) < 1e-9


@pytest.mark.parametrize("joint_type", ["EllipsoidJoint", "ScapulothoracicJoint", "ConstantCurvatureJoint"])
def test_joint_shapes_scale_as_opensim_scales_them(osim, tmp_path, joint_type):
    """Ellipsoid radii with the parent body, the winging origin and the curvature length with the
    child body: the scaled model poses as OpenSim's."""
    path = tmp_path / "shaped.osim"
    path.write_text(two_body_model_joined_by(joint_type))
    model = load_model(path)
    factors = {"b1": (1.1, 1.3, 0.7), "b2": (0.9, 1.2, 1.5)}
    theirs = load_model(opensim_scale(osim, path, None, factors, tmp_path / "theirs.osim"))
    errors = compare(scale_model(model, factors), theirs)
    assert errors["bodies"] < 1e-12 and errors["markers"] < 1e-12, errors


def test_unscaled_bodies_and_scaled_document_round_trip(shared, tmp_path):
    model = load_model(shared("arm26", "arm26.osim"))
    scaled = scale_model(model, {"r_humerus": (1.1, 1.2, 0.9)})
    again = model_from_tree(etree.ElementTree(etree.fromstring(etree.tostring(scaled.document))), scaled.path)
    assert again.body_names == model.body_names
    np.testing.assert_array_equal(again.bodies[0].mass_center, model.bodies[0].mass_center)
    assert again.bodies[1].mass_center[1] == pytest.approx(model.bodies[1].mass_center[1] * 1.2)
