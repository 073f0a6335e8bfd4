"""Point constraints: read as OpenSim places them, and enforced by IK."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from osimcal.errors import OsimcalWarning
from osimcal.ik import inverse_kinematics
from osimcal.kinematics.forward import kinematic_state, markers_from_state
from osimcal.mocap import read_markers
from osimcal.model import load_model

MODELS = ["opensim-core/ik/subject1_abdbonepin.osim", "opensim-core/formats/ThoracoscapularShoulderModel.osim"]


def _load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        return load_model(path)


@pytest.mark.parametrize("name", MODELS)
def test_point_constraint_points_are_opensims(osim, shared, name):
    """Both points of every PointConstraint in ground, at random poses, as OpenSim puts them."""
    path = shared("corpus", name)
    model = _load(path)
    assert [c.name for c in model.point_constraints] == ["AC"]
    theirs = osim.Model(str(path))
    state = theirs.initSystem()
    constraint = osim.PointConstraint.safeDownCast(theirs.getConstraintSet().get("AC"))
    rng = np.random.default_rng(3)
    coordinates = theirs.getCoordinateSet()
    for _ in range(3):
        q = model.default_q.copy()
        moving = [i for i in model.independent if not model.coordinates[i].locked]  # OpenSim keeps locked ones
        q[moving] += rng.normal(0, 0.2, len(moving))
        q = kinematic_state(model, q[None]).q[0]
        for i, c in enumerate(model.coordinates):
            coordinates.get(c.name).setValue(state, float(q[i]), False)
        theirs.realizePosition(state)
        ours = kinematic_state(model, q[None])
        c = model.point_constraints[0]
        for k, body, location in ((1, c.body_1, c.location_1), (2, c.body_2, c.location_2)):
            frame = osim.PhysicalFrame.safeDownCast(constraint.getConnectee(f"body_{k}"))
            p = frame.findStationLocationInGround(state, getattr(constraint, f"get_location_body_{k}")())
            mine = markers_from_state(ours, np.array([body]), location[None])[0, 0]
            np.testing.assert_allclose(mine, [p.get(k) for k in range(3)], atol=1e-12)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("disabled", [False, True])
def test_constraint_switch_is_read_as_opensim_reads_it(osim, shared, tmp_path, name, disabled):
    """The AC constraint switched off, or given the other OpenSim version's switch (3.x
    <isDisabled>, 4.x <isEnforced>): enforced or not as OpenSim 4.6 takes it."""
    from lxml import etree

    from osimcal.model.document import read_document

    tree = read_document(shared("corpus", name))  # abdbonepin is Latin-1 without saying so
    constraint = next(c for c in tree.iter("PointConstraint") if c.get("name") == "AC")
    own = constraint.find("isEnforced")
    if own is None:  # 3.x: the switch is <isDisabled>
        own, other, other_off = constraint.find("isDisabled"), "isEnforced", "false"
        own_off = "true"
    else:
        other, other_off, own_off = "isDisabled", "true", "false"
    if disabled:
        own.text = own_off
    else:  # own switch on, the other version's switch saying off: OpenSim reads its own version's only
        etree.SubElement(constraint, other).text = other_off
    path = tmp_path / "model.osim"
    tree.write(str(path), xml_declaration=True, encoding="UTF-8")
    theirs = osim.Model(str(path))
    enforced = bool(theirs.getConstraintSet().get("AC").get_isEnforced())
    assert enforced is not disabled
    assert [c.name for c in _load(path).point_constraints] == (["AC"] if enforced else [])


def test_ik_keeps_the_constraint_closed(shared):
    model = _load(shared("corpus", MODELS[0]))
    trial = read_markers(shared("corpus", "opensim-core/ik/abdbonepin.trc")).between(0.0, 0.5)
    c = model.point_constraints[0]

    def gap(result):
        state = kinematic_state(model, result.q)
        return np.linalg.norm(markers_from_state(state, np.array([c.body_1]), c.location_1[None])
                              - markers_from_state(state, np.array([c.body_2]), c.location_2[None]), axis=2)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        closed = inverse_kinematics(model, trial, quiet=True)
        open_ = inverse_kinematics(model, trial, quiet=True, constraint_weight=0.0)
    assert gap(closed).max() < 1e-6
    assert gap(open_).max() > 1e-3  # the markers alone pull it apart: the constraint does work
    assert np.all(closed.rms >= open_.rms - 1e-9)
