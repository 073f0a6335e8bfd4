"""Coordinates no measured marker determines (qa21 #19, #2): held, never the drift of their
starts, reported, and judged by the 5 % rule of failed frames; markers without data in any frame
are named and not counted as tracked."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from osimcal.errors import OsimcalWarning
from osimcal.ik import inverse_kinematics
from osimcal.mocap import read_markers
from osimcal.model import load_model
from tests.conftest import shared_path

RIGHT_FOOT = ("R.Heel", "R.Midfoot.Sup", "R.Midfoot.Lat", "R.Toe.Lat", "R.Toe.Med", "R.Toe.Tip")
PELVIS = ("R.ASIS", "L.ASIS", "V.Sacral")


@pytest.fixture(scope="module")
def walk():
    case = lambda name: shared_path("gait2392", name)  # noqa: E731
    model = load_model(case("gait2392_simbody.osim"), markers=case("gait2392_Scale_MarkerSet.xml"))
    trial = read_markers(case("subject01_walk1.trc")).between(0.6, 1.2)
    return model, trial, inverse_kinematics(model, trial, quiet=True)


def _blank(trial, names, frames=slice(None)):
    positions = np.array(trial.positions)
    for n in names:
        positions[frames, trial.names.index(n)] = np.nan
    return dataclasses.replace(trial, positions=positions)


def _column(model, result, name):
    return result.q[:, model.coordinate_index(name)]


def test_occluded_foot_holds_its_coordinates_and_fails_over_five_percent(walk):
    model, trial, whole = walk
    result = inverse_kinematics(model, _blank(trial, RIGHT_FOOT, slice(10, 20)), quiet=True)
    # the right foot's markers are all on calcn_r: ankle, subtalar and mtp lose them (mtp: no
    # marker below it at all, so it is not counted; it stays at its default throughout)
    assert sorted(result.undetermined) == ["ankle_angle_r", "subtalar_angle_r"]
    assert np.flatnonzero(result.undetermined["ankle_angle_r"]).tolist() == list(range(10, 20))
    for name in result.undetermined:
        held = _column(model, result, name)
        np.testing.assert_array_equal(held[10:20], held[9])  # the last frame that determined it
        np.testing.assert_allclose(held[:10], _column(model, whole, name)[:10], atol=1e-4)
    assert np.all(_column(model, result, "mtp_angle_r") == model.coordinates[model.coordinate_index("mtp_angle_r")].default_value)
    check = result.health["checks"]["determined"]
    assert not check["ok"] and check["frames"] == {"IK": {"ankle_angle_r": 10, "subtalar_angle_r": 10}}  # 10 of 37 frames
    assert "ankle_angle_r 10 of 37" in check["problem"]
    assert "ankle_angle_r 10 of 37 frames (10-19)" in result.summary()


def test_one_occluded_frame_is_a_caution(walk):
    model, trial, _ = walk
    result = inverse_kinematics(model, _blank(trial, RIGHT_FOOT, slice(5, 6)), quiet=True)
    check = result.health["checks"]["determined"]
    assert check["ok"] and "ankle_angle_r 1 of 37" in check["caution"]


def test_only_pelvis_markers_with_data_fail_and_leave_the_rest_at_defaults(walk):
    model, trial, _ = walk
    others = [n for n in trial.names if n not in PELVIS and n in model.marker_names]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = inverse_kinematics(model, _blank(trial, others))
    assert not any(issubclass(w.category, RuntimeWarning) for w in caught), [str(w.message) for w in caught]
    said = [str(w.message) for w in caught if issubclass(w.category, OsimcalWarning)]
    assert any("R.Heel" in s and "no data in any frame (not tracked)" in s for s in said)
    assert result.marker_names == tuple(n for n in model.marker_names if n in PELVIS)
    leg = [c.name for c in model.coordinates if not c.name.startswith("pelvis") and not c.name.startswith("mtp")]
    assert sorted(result.undetermined) == sorted(leg)
    for name in leg:
        c = model.coordinates[model.coordinate_index(name)]
        assert np.all(_column(model, result, name) == c.default_value), name
    health = result.health
    assert not health["trustworthy"] and "not determined by any measured marker" in health["problems"][0]


def test_fully_tracked_trial_has_nothing_undetermined(walk):
    _, _, whole = walk
    assert whole.undetermined == {} and whole.health["checks"]["determined"]["ok"]
    assert "caution" not in whole.health["checks"]["determined"]
