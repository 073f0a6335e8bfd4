"""3.x -> 4.x model conversion: our output loads in OpenSim 4.6 and poses exactly like OpenSim's
own conversion (``opensim.Model(old).printToXML(new)``); without OpenSim, our parser sees the
same kinematics in the 3.x file and in our 4.x file."""

from __future__ import annotations

import numpy as np
import pytest
from lxml import etree

from osimcal.errors import ConfigError, OsimcalWarning
from osimcal.model import load_model
from osimcal.model.convert import convert_to_4x
from tests.builders import OpenSimOracle, legacy_model_30000, random_poses
from tests.mesh.legacy import rich_legacy_model


def _convert(tmp_path, text, name):
    old = tmp_path / f"{name}_3x.osim"
    old.write_text(text)
    model = load_model(old)
    with pytest.warns(OsimcalWarning) if "ControllerSet" in text else _no_warning():
        tree = convert_to_4x(model)
    new = tmp_path / f"{name}_4x.osim"
    tree.write(str(new), xml_declaration=True, encoding="UTF-8")
    return old, model, new


class _no_warning:
    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("error", OsimcalWarning)

    def __exit__(self, *exc):
        self._ctx.__exit__(*exc)


@pytest.mark.parametrize("builder", [legacy_model_30000, rich_legacy_model], ids=["legacy_30000", "rich"])
def test_same_kinematics_in_our_parser(tmp_path, builder):
    old, model3, new = _convert(tmp_path, builder(), builder.__name__)
    model4 = load_model(new)
    assert model4.version == 40000 and model4.coordinate_names == model3.coordinate_names
    assert [c.motion_type for c in model4.coordinates] == [c.motion_type for c in model3.coordinates]
    assert model4.marker_names == model3.marker_names and len(model4.couplers) == len(model3.couplers)
    q = random_poses(model3, 25, seed=4)
    np.testing.assert_allclose(model4.marker_positions(q), model3.marker_positions(q), atol=1e-12)
    np.testing.assert_allclose(model4.body_transforms(q), model3.body_transforms(q), atol=1e-12)


def test_written_in_the_4x_form(tmp_path):
    _, _, new = _convert(tmp_path, rich_legacy_model(), "rich")
    root = etree.parse(str(new)).getroot()
    assert root.get("Version") == "40000" and root.find("Model/Ground") is not None
    assert not root.xpath("//Joint | //parent_body | //location_in_parent | //motion_type | //VisibleObject | //isDisabled | //body[not(parent::PointActuator)]")
    assert root.xpath("//JointSet/objects/CustomJoint[@name='j1']/frames/PhysicalOffsetFrame[@name='ground_offset']/socket_parent")[0].text == "/ground"
    functions = root.xpath("//TransformAxis/*[@name='function']")
    assert len(functions) == 6 and not root.xpath("//TransformAxis/function")
    assert [m.findtext("socket_parent_frame") for m in root.iter("Marker")] == ["/bodyset/b1", "/bodyset/b2"]
    assert root.find(".//CoordinateCouplerConstraint/isEnforced").text == "true"
    assert root.find(".//CoordinateActuator/appliesForce").text == "false"
    moving = root.find(".//MovingPathPoint")
    assert moving.findtext("socket_parent_frame") == "/bodyset/b2" and moving.findtext("socket_x_coordinate") == "/jointset/j2/k"
    assert root.find(".//ConditionalPathPoint/socket_coordinate").text == "/jointset/j2/k"
    assert [g.findtext("objects") for g in root.iter("ObjectGroup")] == ["mus act_a push"]
    mesh = root.find(".//Body[@name='b1']/components/PhysicalOffsetFrame[@name='b1_geom_frame_1']/attached_geometry/Mesh")
    assert mesh.get("name") == "b1_geom_1" and mesh.findtext("scale_factors").split() == ["2.2", "2.4", "2.6"]
    assert root.find(".//ControllerSet/objects") is None or len(root.find(".//ControllerSet/objects")) == 0


def test_already_4x_is_refused(shared):
    with pytest.raises(ConfigError, match="already in the 4.x format"):
        convert_to_4x(load_model(shared("arm26", "arm26.osim")))


def _oracles(osim, tmp_path, text, name):
    old, model3, new = _convert(tmp_path, text, name)
    theirs = tmp_path / f"{name}_opensim.osim"
    osim.Model(str(old)).printToXML(str(theirs))
    return model3, OpenSimOracle(osim, new), OpenSimOracle(osim, theirs)


@pytest.mark.parametrize("builder", [legacy_model_30000, rich_legacy_model], ids=["legacy_30000", "rich"])
def test_opensim_poses_our_conversion_like_its_own(tmp_path, osim, builder):
    model3, ours, theirs = _oracles(osim, tmp_path, builder(), builder.__name__)
    assert ours.coordinate_names == theirs.coordinate_names and ours.marker_names == theirs.marker_names
    bodies = [b.name for b in model3.bodies]
    for q in random_poses(model3, 30, seed=7):
        pose = dict(zip(model3.coordinate_names, q))
        ours.pose(pose)
        theirs.pose(pose)
        np.testing.assert_allclose(ours.marker_positions(ours.marker_names), theirs.marker_positions(theirs.marker_names), atol=1e-9, rtol=0)
        np.testing.assert_allclose(ours.body_poses(bodies), theirs.body_poses(bodies), atol=1e-9, rtol=0)
        a, b = ours.model.getMuscles(), theirs.model.getMuscles()
        assert a.getSize() == b.getSize()
        for i in range(a.getSize()):  # path points, conditional / moving points, wrapping
            assert abs(a.get(i).getLength(ours.state) - b.get(i).getLength(theirs.state)) < 1e-9


def test_forces_and_meshes_match_opensims_conversion(tmp_path, osim):
    _, ours, theirs = _oracles(osim, tmp_path, rich_legacy_model(), "rich")
    names = lambda o: sorted(o.model.getForceSet().get(i).getName() for i in range(o.model.getForceSet().getSize()))  # noqa: E731
    assert names(ours) == names(theirs) == ["act_a", "lim_k", "mus", "push"]
    for name in names(ours):
        assert ours.model.getForceSet().get(name).get_appliesForce() == theirs.model.getForceSet().get(name).get_appliesForce()
    ours4, theirs4 = load_model(tmp_path / "rich_4x.osim"), load_model(tmp_path / "rich_opensim.osim")
    for a, b in zip(ours4.bodies, theirs4.bodies):
        key = lambda m: m.name  # noqa: E731
        got, want = sorted(a.meshes, key=key), sorted(b.meshes, key=key)
        assert [(m.name, m.mesh_file, m.frame) for m in got] == [(m.name, m.mesh_file, m.frame) for m in want]
        for m, n in zip(got, want):
            np.testing.assert_allclose(m.scale_factors, n.scale_factors, rtol=1e-15)
            np.testing.assert_allclose(m.X_B_F, n.X_B_F, atol=1e-15)
