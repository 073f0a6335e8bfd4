"""Path lengths over wrap objects and path-length-scaled force properties, against OpenSim 4.6."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from lxml import etree

from osimcal.model import load_model
from osimcal.model.parse import model_from_tree
from osimcal.scaling import scale_model
from osimcal.scaling.paths import force_paths, path_lengths
from tests.builders import random_poses, two_body_model
from tests.scaling.helpers import opensim_path_lengths, opensim_scale, path_properties, wrap_model

POSE = '<xyz_body_rotation>0.3 -0.2 0.5</xyz_body_rotation><translation>0.01 0.02 -0.01</translation>'
SHAPES = {
    "WrapCylinder": "<radius>0.02</radius><length>0.1</length>",
    "WrapSphere": "<radius>0.03</radius>",
    "WrapEllipsoid": "<dimensions>0.035 0.02 0.025</dimensions>",
}
FAR_SPHERE = '<WrapSphere name="far"><translation>5 5 5</translation><radius>0.01</radius></WrapSphere>'


def _segments(n: int, seed: int):
    """n random segments p1 -> p2 passing near the origin, as coordinates (n, 6)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    p1 = d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0.04, 0.1, (n, 1))
    p2 = -p1 * rng.uniform(0.5, 1.5, (n, 1)) + rng.normal(0, 0.02, (n, 3))
    return np.hstack([p1, p2])


def _compare_lengths(osim, tmp_path, xml: str, q) -> tuple[np.ndarray, np.ndarray]:
    path = tmp_path / "wraps.osim"
    path.write_text(xml)
    model = model_from_tree(etree.ElementTree(etree.fromstring(xml.encode())), path)
    ours = np.array([path_lengths(model, q=row)["spring"] for row in q])
    return ours, opensim_path_lengths(osim, path, "spring", model, q)


@pytest.mark.parametrize("tag", sorted(SHAPES))
@pytest.mark.parametrize("quadrant", ["all", "x", "-y", "z"])
@pytest.mark.parametrize("single", [True, False])
def test_one_segment_over_each_wrap_type_matches_opensim(osim, tmp_path, tag, quadrant, single):
    wraps = f'<{tag} name="W">{POSE}<quadrant>{quadrant}</quadrant>{SHAPES[tag]}</{tag}>' + ("" if single else FAR_SPHERE)
    xml = wrap_model(wraps, [("W", "hybrid")] + ([] if single else [("far", "hybrid")]))
    q = _segments(120, seed=len(tag) + len(quadrant))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # OpenSim and we both give NaN on a few grazing ellipsoid cuts
        ours, theirs = _compare_lengths(osim, tmp_path, xml, q)
    straight = np.linalg.norm(q[:, :3] - q[:, 3:], axis=1)
    wrapped = theirs > straight + 1e-9
    assert wrapped.sum() > 30  # the test exercises wrapping
    both = np.isfinite(theirs)
    np.testing.assert_array_equal(np.isfinite(ours), both)
    assert np.max(np.abs(ours[both] / theirs[both] - 1.0)) < 1e-9


@pytest.mark.parametrize("method", ["midpoint", "axial"])
def test_ellipsoid_methods_match_opensim(osim, tmp_path, method):
    wraps = f'<WrapEllipsoid name="W">{POSE}<quadrant>-x</quadrant>{SHAPES["WrapEllipsoid"]}</WrapEllipsoid>'
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ours, theirs = _compare_lengths(osim, tmp_path, wrap_model(wraps, [("W", method)]), _segments(150, seed=3))
    both = np.isfinite(theirs)
    # 'axial' tangent points come from SIMM's damped least squares stopping at a residual of 1e-8:
    # a handful of segments then differ at the 1e-7 level
    assert np.max(np.abs(ours[both] / theirs[both] - 1.0)) < 1e-6


def test_two_wrap_objects_on_one_path_match_opensim(osim, tmp_path):
    """OpenSim reuses the ground position a wrap point had when first used while the other wrap
    is recomputed: the lengths differ by up to 1.4 % from a path without that quirk."""
    wraps = (f'<WrapEllipsoid name="E">{POSE}<quadrant>z</quadrant><dimensions>0.035 0.02 0.02</dimensions></WrapEllipsoid>'
             '<WrapCylinder name="C"><xyz_body_rotation>1.4 -0.3 2.4</xyz_body_rotation><translation>0.0 0.03 0.0</translation>'
             '<quadrant>x</quadrant><radius>0.01</radius><length>0.05</length></WrapCylinder>')
    ours, theirs = _compare_lengths(osim, tmp_path, wrap_model(wraps, [("E", "hybrid"), ("C", "hybrid")]), _segments(150, seed=9))
    both = np.isfinite(theirs)
    assert np.max(np.abs(ours[both] / theirs[both] - 1.0)) < 1e-9


def test_arm26_muscle_lengths_match_opensim_over_random_poses(osim, shared):
    path = shared("arm26", "arm26.osim")
    model = load_model(path)
    q = random_poses(model, 60, seed=3)
    for fp in force_paths(model):  # BIClong (ellipsoid), BRA (cylinder), TRIlong (3 wraps) wrap here
        ours = np.array([path_lengths(model, [fp], row)[fp.name] for row in q])
        theirs = opensim_path_lengths(osim, path, fp.name, model, q)
        assert np.max(np.abs(ours / theirs - 1.0)) < 1e-9, fp.name


FORCES = """<ForceSet name="forceset"><objects>
<Millard2012EquilibriumMuscle name="mil">{p}<max_isometric_force>100</max_isometric_force><optimal_fiber_length>0.1</optimal_fiber_length><tendon_slack_length>0.2</tendon_slack_length></Millard2012EquilibriumMuscle>
<DeGrooteFregly2016Muscle name="dgf">{p}<max_isometric_force>100</max_isometric_force><optimal_fiber_length>0.1</optimal_fiber_length><tendon_slack_length>0.2</tendon_slack_length></DeGrooteFregly2016Muscle>
<RigidTendonMuscle name="rtm">{p}<max_isometric_force>100</max_isometric_force><optimal_fiber_length>0.1</optimal_fiber_length><tendon_slack_length>0.2</tendon_slack_length></RigidTendonMuscle>
<Thelen2003Muscle name="thl">{p}<max_isometric_force>100</max_isometric_force><optimal_fiber_length>0.1</optimal_fiber_length><tendon_slack_length>0.2</tendon_slack_length></Thelen2003Muscle>
<Ligament name="lig">{p}<resting_length>0.3</resting_length><pcsa_force>10</pcsa_force><force_length_curve><SimmSpline><x>-1 0 1 2</x><y>0 0 1 2</y></SimmSpline></force_length_curve></Ligament>
<PathSpring name="spr">{p}<resting_length>0.3</resting_length><stiffness>10</stiffness><dissipation>0.1</dissipation></PathSpring>
<PathActuator name="act">{p}<optimal_force>10</optimal_force></PathActuator>
</objects></ForceSet>"""
PATH = """<GeometryPath name="path"><PathPointSet><objects>
<PathPoint name="p1"><socket_parent_frame>/bodyset/b1</socket_parent_frame><location>0.02 -0.1 0.01</location></PathPoint>
<PathPoint name="p2"><socket_parent_frame>/bodyset/b1/extra/extra2</socket_parent_frame><location>0.01 -0.05 0.02</location></PathPoint>
<PathPoint name="p3"><socket_parent_frame>/bodyset/b2</socket_parent_frame><location>-0.01 -0.15 0.03</location></PathPoint>
</objects></PathPointSet><PathWrapSet><objects/></PathWrapSet></GeometryPath>"""


def test_every_path_force_type_is_rescaled_as_opensim_does(osim, tmp_path):
    path = tmp_path / "forces.osim"
    path.write_text(two_body_model("PinJoint").replace("<MarkerSet", FORCES.format(p=PATH) + "<MarkerSet"))
    factors = {"b1": np.array([1.1, 1.3, 0.9]), "b2": np.array([0.8, 1.2, 1.1])}
    ours = path_properties(scale_model(load_model(path), factors))
    theirs = path_properties(load_model(opensim_scale(osim, path, None, factors, tmp_path / "theirs.osim")))
    assert ours.keys() == theirs.keys() and len(ours) == 10
    for key, value in ours.items():
        assert value == pytest.approx(theirs[key], rel=1e-12), key
    assert ours[("rtm", "optimal_fiber_length")] == 0.1  # OpenSim 4.6 does not rescale RigidTendonMuscle
    assert ours[("mil", "optimal_fiber_length")] != 0.1


WRAPS_ON_B1 = """<WrapObjectSet name="wrapobjectset"><objects>
<WrapSphere name="s">{pose}<radius>0.05</radius></WrapSphere>
<WrapEllipsoid name="e">{pose}<dimensions>0.03 0.02 0.04</dimensions></WrapEllipsoid>
<WrapCylinder name="c">{pose}<radius>0.02</radius><length>0.1</length></WrapCylinder>
<WrapTorus name="t">{pose}<inner_radius>0.01</inner_radius><outer_radius>0.05</outer_radius></WrapTorus>
</objects></WrapObjectSet>"""


def test_wrap_objects_and_meshes_scale_as_opensim(osim, tmp_path):
    mesh = '<attached_geometry><Mesh name="m"><socket_frame>..</socket_frame><scale_factors>2 0.5 1</scale_factors><mesh_file>x.vtp</mesh_file></Mesh></attached_geometry>'
    text = two_body_model("PinJoint").replace("<inertia>0.1 0.02 0.1 0 0 0</inertia>",
                                              "<inertia>0.1 0.02 0.1 0 0 0</inertia>" + mesh + WRAPS_ON_B1.format(pose=POSE))
    path = tmp_path / "wraps_b1.osim"
    path.write_text(text)
    factors = {"b1": np.array([1.6, 1.0, 1.1]), "b2": np.array([1.2, 0.9, 1.0])}
    from tests.scaling.helpers import compare

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ours = scale_model(load_model(path), factors)
    errors = compare(ours, load_model(opensim_scale(osim, path, None, factors, tmp_path / "theirs.osim")))
    assert errors["wrap_objects"] < 1e-15 and errors["meshes"] < 1e-15, errors
    assert ours.bodies[0].meshes[0].scale_factors.tolist() == pytest.approx([3.2, 0.5, 1.1])
