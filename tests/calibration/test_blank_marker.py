"""A marker whose column is blank in every frame of every trial is no data (qa21 #2b): it is named
among the markers not used, and not tracked by the calibration."""

from __future__ import annotations

import dataclasses

import numpy as np

from osimcal.calibration.calibrate import CalibrationOptions, _prepare
from osimcal.mocap import read_markers
from osimcal.model import load_model
from tests.conftest import shared_path


def test_a_blank_marker_column_is_not_used():
    case = lambda name: shared_path("gait2392", name)  # noqa: E731
    model = load_model(case("gait2392_simbody.osim"), markers=case("gait2392_Scale_MarkerSet.xml"))
    trial = read_markers(case("subject01_walk1.trc")).between(0.6, 0.8)
    positions = np.array(trial.positions)
    positions[:, trial.names.index("R.ASIS")] = np.nan
    run, notes = _prepare(model, {"walk": dataclasses.replace(trial, positions=positions)}, None, 1.0, CalibrationOptions())
    assert any(n.startswith("model markers with no data in any trial, not used:") and "R.ASIS" in n for n in notes)
    _, full_notes = _prepare(model, {"walk": trial}, None, 1.0, CalibrationOptions())
    assert not any("R.ASIS" in n for n in full_notes)
