"""Reading .osim models: structure, motion types and 3.x files against OpenSim; bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from osimcal.errors import OsimParseError, UnsupportedComponentError
from osimcal.model import load_model
from tests.builders import COORDINATE_NAMES, JOINT_XML, OpenSimOracle, constant, legacy_model_30000, random_poses, two_body_model

MOTION_TYPES = {1: "rotational", 2: "translational", 3: "coupled"}


def _opensim_motion_types(osim, path, marker_set=None):
    model = osim.Model(str(path))
    model.initSystem()
    cs = model.getCoordinateSet()
    return {cs.get(i).getName(): MOTION_TYPES[int(cs.get(i).getMotionType())] for i in range(cs.getSize())}


@pytest.mark.parametrize("case,name", [("gait2392", "gait2392_simbody.osim"), ("arm26", "arm26.osim"), ("leg39", "leg39.osim")])
def test_structure_and_motion_types_match_opensim(osim, shared, case, name):
    path = shared(case, name)
    model = load_model(path)
    theirs = _opensim_motion_types(osim, path)
    assert {c.name: c.motion_type for c in model.coordinates} == theirs
    om = osim.Model(str(path))
    assert len(model.bodies) == om.getBodySet().getSize()
    assert len(model.joints) == om.getJointSet().getSize()
    # coordinate order as OpenSim lists them (the column order of its .mot files)
    cs = om.getCoordinateSet()
    assert model.coordinate_names == [cs.get(i).getName() for i in range(cs.getSize())]
    for b in model.bodies:
        ob = om.getBodySet().get(b.name)
        assert b.mass == pytest.approx(ob.getMass(), rel=1e-15)
        assert b.parent == -1 or b.parent < model.body_index(b.name)


_S = '<SimmSpline name="function"><x>-2 -1 0 1 2</x><y>0.01 0.02 0 -0.015 0.03</y></SimmSpline>'
_L = '<LinearFunction name="function"><coefficients>{} 0.1</coefficients></LinearFunction>'


_RULES = {
    "rotation slope 1": {"rotation1": _L.format(1)},
    "rotation slope -1": {"rotation1": _L.format(-1)},
    "translation slope -1": {"translation1": _L.format(-1)},
    "rotation slope 2": {"rotation1": _L.format(2)},
    "translation slope 0.5": {"translation2": _L.format(0.5)},
    "rotation spline": {"rotation1": _S},
    "rotation slope 1.0000001": {"rotation3": _L.format(1.0000001)},
    "rotation 1, translation spline": {"rotation1": _L.format(1), "translation1": _S},
    "rotation spline, translation 1": {"rotation1": _S, "translation1": _L.format(1)},
    "rotation 1, translation 1": {"rotation1": _L.format(1), "translation2": _L.format(1)},
    "rotation -1, translation 2": {"rotation1": _L.format(-1), "translation2": _L.format(2)},
    "rotation spline, rotation 1": {"rotation1": _S, "rotation2": _L.format(1)},
    "no function": {"rotation1": ""},
    "rotation 1, translation without function": {"rotation1": _L.format(1), "translation1": ""},
}


@pytest.mark.parametrize("rules", list(_RULES.values()), ids=list(_RULES))
def test_motion_types_and_kinematics_as_opensim_decides_them(osim, tmp_path, rules):
    """OpenSim 4.6's rule: an axis driven through slope +1 or -1 types the coordinate (the last
    such axis wins), any other axis makes it coupled unless typed; an axis naming the coordinate
    without a function has OpenSim's default function, Constant(0)."""
    from tests.builders import constant

    names = ["rotation1", "rotation2", "rotation3", "translation1", "translation2", "translation3"]
    axes = [("k", axis, rules[n]) if n in rules else ("", axis, constant(0.0))
            for n, axis in zip(names, [(1, 0, 0), (0, 1, 0), (0, 0, 1)] * 2)]
    path = tmp_path / "m.osim"
    path.write_text(two_body_model("PinJoint", b2_axes=axes))
    model = load_model(path)
    assert {c.name: c.motion_type for c in model.coordinates} == _opensim_motion_types(osim, path)
    oracle = OpenSimOracle(osim, path)
    q = random_poses(model, 3, seed=12)
    for k in range(3):
        oracle.pose(dict(zip(model.coordinate_names, q[k])))
        np.testing.assert_allclose(model.marker_positions(q[k:k + 1])[0], oracle.marker_positions(model.marker_names),
                                   rtol=0, atol=1e-12)


def test_marker_set_file_is_merged(shared):
    model = load_model(shared("gait2392", "gait2392_simbody.osim"), markers=shared("gait2392", "gait2392_Scale_MarkerSet.xml"))
    assert len(model.markers) == 39
    sternum = model.markers[model.marker_index("Sternum")]
    assert sternum.frame == "/bodyset/torso"
    np.testing.assert_allclose(sternum.location, [0.07, 0.30, 0.0])
    assert sternum.fixed is False


def test_legacy_3x_model_matches_opensim_and_its_conversion(osim, tmp_path):
    old = tmp_path / "legacy.osim"
    old.write_text(legacy_model_30000())
    model = load_model(old)
    assert model.version == 30000
    assert model.coordinate_names == ["a", "b", "c", "k"]
    q = random_poses(model, 30, seed=11)
    # OpenSim reads the 3.x file itself ...
    oracle = OpenSimOracle(osim, old)
    # ... and its own 4.x conversion must give the same kinematics through our 4.x reader.
    converted = tmp_path / "converted.osim"
    oracle.model.printToXML(str(converted))
    model4 = load_model(converted)
    assert model4.version >= 40000
    np.testing.assert_allclose(model4.marker_positions(q), model.marker_positions(q), atol=1e-12)
    ours = model.marker_positions(q)
    for k in range(q.shape[0]):
        oracle.pose(dict(zip(model.coordinate_names, q[k])))
        np.testing.assert_allclose(ours[k], oracle.marker_positions(model.marker_names), atol=1e-9)


def _write(tmp_path, text, name="bad.osim"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_malformed_xml_names_file_and_line(tmp_path):
    text = two_body_model("PinJoint").replace("</BodySet>", "</BodySetX>", 1)
    path = _write(tmp_path, text)
    with pytest.raises(OsimParseError) as err:
        load_model(path)
    assert str(path) in str(err.value) and "malformed XML" in str(err.value) and err.value.line


def test_unknown_joint_type(tmp_path):
    text = two_body_model("PinJoint").replace("PinJoint", "FancyJoint")
    with pytest.raises(UnsupportedComponentError, match=r"FancyJoint.*j1|j1.*FancyJoint"):
        load_model(_write(tmp_path, text))


def test_unknown_function_type(tmp_path):
    text = two_body_model("PinJoint").replace("<LinearFunction", "<FancyFunction").replace("</LinearFunction>", "</FancyFunction>")
    with pytest.raises(UnsupportedComponentError, match="FancyFunction"):
        load_model(_write(tmp_path, text))


def test_joint_with_missing_body(tmp_path):
    text = two_body_model("PinJoint").replace("<socket_parent>/bodyset/b2</socket_parent>", "<socket_parent>/bodyset/nobody</socket_parent>")
    with pytest.raises(OsimParseError, match="nobody") as err:
        load_model(_write(tmp_path, text))
    assert err.value.line is not None


def test_marker_on_unknown_frame(tmp_path):
    text = two_body_model("PinJoint").replace("<socket_parent_frame>/bodyset/b2</socket_parent_frame>", "<socket_parent_frame>/bodyset/b9</socket_parent_frame>")
    with pytest.raises(OsimParseError, match=r"m_b2.*b9") as err:
        load_model(_write(tmp_path, text))
    assert err.value.line is not None


@pytest.mark.parametrize("defined", [["w", "u", "k"], ["k"]], ids=["reordered", "made"])
def test_custom_joint_coordinates_in_opensim_order_and_made_when_undefined(osim, tmp_path, defined):
    """OpenSim orders a CustomJoint's coordinates as its axes first use them, and makes one an axis
    names but the joint does not define (value 0, range -10..10); so do we, with a warning."""
    from tests.builders import linear, simm_spline

    axes = [("k", (1, 0, 0), linear()), ("u", (0, 1, 0), linear()), ("", (0, 0, 1), constant(0.0)),
            ("u", (1, 0, 0), simm_spline([-1, 0, 1], [0, 0.1, 0])), ("", (0, 1, 0), constant(0.0)), ("w", (0, 0, 1), linear())]
    path = _write(tmp_path, two_body_model("PinJoint", b2_axes=axes, b2_coordinates=defined))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = load_model(path)
    made = [str(w.message) for w in caught if "which it does not define" in str(w.message)]
    assert len(made) == 3 - len(defined) and all("CustomJoint 'j2' moves coordinate" in m for m in made)
    oracle = OpenSimOracle(osim, path)
    assert model.coordinate_names == oracle.coordinate_names == ["j1_rz", "k", "u", "w"]
    for name in ("u", "w"):
        ours, theirs = model.coordinates[model.coordinate_index(name)], oracle.model.getCoordinateSet().get(name)
        assert (ours.default_value, ours.range) == (theirs.getDefaultValue(), (theirs.getRangeMin(), theirs.getRangeMax()))


def test_cycle_in_tree(tmp_path):
    # b1 hangs from b2 and b2 from b1: no body reaches the ground
    text = two_body_model("PinJoint").replace("<socket_parent>/ground</socket_parent>", "<socket_parent>/bodyset/b2</socket_parent>")
    with pytest.raises(OsimParseError, match="cycle|not connected"):
        load_model(_write(tmp_path, text))


def test_missing_file_is_reported(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_model(tmp_path / "nothing.osim")


def test_info_cli(shared, capsys):
    from osimcal.cli import main

    assert main(["info", str(shared("arm26", "arm26.osim")), "--json"]) == 0
    import json

    info = json.loads(capsys.readouterr().out)
    assert [c["name"] for c in info["coordinates"]] == ["r_shoulder_elev", "r_elbow_flex"]
    assert info["dof"] == 2 and len(info["markers"]) == 3
    assert main(["info", str(shared("arm26", "arm26.osim")) + ".missing"]) == 2


def test_every_joint_type_parses(tmp_path):
    for joint_type, names in COORDINATE_NAMES.items():
        model = load_model(_write(tmp_path, two_body_model(joint_type, extra_joint_xml=JOINT_XML.get(joint_type, "")), f"{joint_type}.osim"))
        assert model.coordinate_names == [f"j1_{n}" for n in names] + ["k"]


def test_model_write_round_trips_and_protects_its_source(shared, tmp_path):
    from osimcal.errors import ConfigError

    model = load_model(shared("arm26", "arm26.osim"))
    out = model.write(tmp_path / "copy.osim")
    again = load_model(out)
    q = random_poses(model, 5)
    np.testing.assert_array_equal(again.marker_positions(q), model.marker_positions(q))
    assert "ForceSet" in out.read_text() and "Thelen2003Muscle" in out.read_text()  # what we do not model survives
    with pytest.raises(ConfigError, match="overwrite"):
        model.write(shared("arm26", "arm26.osim"))


def test_a_3x_point_constraint_survives_the_4x_conversion(osim, shared, tmp_path):
    """abdbonepin's acromioclavicular PointConstraint (body_1/body_2 by name in 3.0) becomes
    socket paths; OpenSim loads the converted file with it, and its FK agrees with ours."""
    import warnings

    from osimcal.model.convert import model_4x
    from osimcal.model.write import write_model
    from tests.scaling.helpers import opensim_fk_error

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        legacy = load_model(shared("corpus", "opensim-core", "ik", "subject1_abdbonepin.osim"))
        converted = model_4x(legacy)
    assert not [w for w in caught if "dropped" in str(w.message)]
    (old,), (new,) = legacy.point_constraints, converted.point_constraints
    assert (old.name, old.body_1, old.body_2) == (new.name, new.body_1, new.body_2) == ("AC", 1, 2)
    np.testing.assert_array_equal(old.location_1, new.location_1)
    np.testing.assert_array_equal(old.location_2, new.location_2)
    path = write_model(converted, tmp_path / "abdbonepin_4x.osim")
    theirs = osim.Model(str(path))
    theirs.initSystem()
    assert theirs.getConstraintSet().get("AC").getConcreteClassName() == "PointConstraint"
    assert opensim_fk_error(osim, path, load_model(path)) < 1e-9


def _split_sets(src, folder, tags) -> "Path":
    """`src` rewritten into `folder` with each set of `tags` moved to its own file (an
    OpenSimDocument, as OpenSim prints an object not inlined) named by a ``file`` attribute."""
    import copy

    from lxml import etree

    tree = etree.parse(str(src))
    model = tree.getroot().find("Model")
    for tag in tags:
        element = model.find(tag)
        doc = etree.Element("OpenSimDocument", Version=tree.getroot().get("Version"))
        doc.append(copy.deepcopy(element))
        etree.ElementTree(doc).write(str(folder / f"{tag}.xml"), xml_declaration=True, encoding="UTF-8")
        for part in list(element):
            element.remove(part)
        element.set("file", f"{tag}.xml")
    tree.write(str(folder / "split.osim"), xml_declaration=True, encoding="UTF-8")
    return folder / "split.osim"


def test_sets_in_other_files_are_read_as_opensim_reads_them(osim, shared, tmp_path):
    """`<ConstraintSet file="...">` / MarkerSet / BodySet / JointSet: OpenSim's Object reader takes the set
    from the file; osimcal dropped the coupler (markers 273 mm off), or said 'no markers' (qa27r R8)."""
    src = shared("corpus", "opensim-models", "models", "leg6dof9musc.osim")
    split = _split_sets(src, tmp_path, ["ConstraintSet", "MarkerSet", "BodySet", "JointSet"])
    om = osim.Model(str(split))
    om.initSystem()
    ours, inline = load_model(split), load_model(src)
    assert (len(ours.couplers), len(ours.markers)) == (om.getConstraintSet().getSize(), om.getMarkerSet().getSize()) == (1, 12)
    assert ours.body_names == inline.body_names and om.getBodySet().getSize() == len(ours.bodies) == 7
    q = random_poses(inline, 3, seed=2)
    np.testing.assert_array_equal(ours.marker_positions(q[0]), inline.marker_positions(q[0]))
    oracle = OpenSimOracle(osim, split)
    oracle.pose(dict(zip(inline.coordinate_names, q[1])))
    np.testing.assert_allclose(ours.marker_positions(q[1])[0], oracle.marker_positions(ours.marker_names), atol=1e-9)


def test_a_missing_or_wrong_set_file_names_the_model_line(tmp_path, shared):
    split = _split_sets(shared("corpus", "opensim-models", "models", "leg6dof9musc.osim"), tmp_path, ["ConstraintSet"])
    (tmp_path / "ConstraintSet.xml").unlink()
    with pytest.raises(OsimParseError, match=r'split.osim:\d+: <ConstraintSet file="ConstraintSet.xml">: no such file'):
        load_model(split)
    (tmp_path / "ConstraintSet.xml").write_text('<OpenSimDocument Version="40000"><MarkerSet/></OpenSimDocument>')
    with pytest.raises(OsimParseError, match=r"holds <MarkerSet>, not <ConstraintSet>"):
        load_model(split)


@pytest.mark.parametrize("clamped, default, refused", [
    ("true", 1.2, True), ("true", -0.7, True), ("false", 1.2, False), ("true", 0.5 + 1e-9, False),
    ("true", 0.5 + 1e-7, True), ("true", 0.3, False)])
def test_a_clamped_default_outside_its_range_is_refused_as_opensim_refuses_it(osim, tmp_path, clamped, default, refused):
    """OpenSim 4.6 refuses the model ('Default coordinate value is greater than range maximum', within
    SimTK::SqrtEps); osimcal accepted it and posed the coordinate there (qa27r R2)."""
    text = two_body_model("PinJoint").replace(
        '<Coordinate name="k"><default_value>0.0</default_value><range>-1.5 1.5</range><clamped>false</clamped>',
        f'<Coordinate name="k"><default_value>{default!r}</default_value><range>-0.5 0.5</range><clamped>{clamped}</clamped>')
    path = tmp_path / "clamped.osim"
    path.write_text(text)
    try:
        osim.Model(str(path)).initSystem()
        theirs = False
    except Exception as exc:
        theirs = "Default coordinate value" in str(exc)
    assert theirs == refused
    if refused:
        with pytest.raises(OsimParseError, match=rf"clamped.osim:\d+: coordinate 'k': default_value .* lies outside its "
                                                 r"clamped range \[-0.5, 0.5\]"):
            load_model(path)
    else:
        assert load_model(path).coordinates[-1].default_value == default
