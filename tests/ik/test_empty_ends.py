"""Frames with no marker at all at a trial's start or end (a recording begun before the subject
was in view): not failures of the IK. They are left out of the IK and its motion, and the verdict
says so as a caution, instead of counting them as failed frames with a copied pose (OpenSim's IK
tool writes them with the pose of the frame before)."""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest

from osimcal.calibration.calibrate import CalibrationOptions, calibrate_trials
from osimcal.calibration.output import result_summary
from osimcal.calibration.run import calibrate
from osimcal.errors import OsimcalWarning
from osimcal.health import calibration_health
from osimcal.ik import inverse_kinematics
from osimcal.mocap import read_markers
from osimcal.model import load_model


@pytest.fixture
def walk(shared):
    case = lambda name: shared("gait2392", name)  # noqa: E731
    model = load_model(case("gait2392_simbody.osim"), markers=case("gait2392_Scale_MarkerSet.xml"))
    trial = read_markers(case("subject01_walk1.trc")).between(0.6, 1.2)
    positions = np.array(trial.positions)
    positions[:10] = np.nan
    positions[-4:] = np.nan
    positions[20, :-3] = np.nan  # a frame inside the trial with 3 markers: a failure of the IK
    return model, trial, dataclasses.replace(trial, positions=positions)


def test_empty_frames_at_the_ends_are_left_out_and_said(walk):
    model, full, holed = walk
    assert holed.empty_ends() == (10, 4) and full.empty_ends() == (0, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no "Mean of empty slice"
        with pytest.warns(OsimcalWarning, match="14 empty frames \\(10 at the start and 4 at the end\\)"):
            result = inverse_kinematics(model, holed)
    np.testing.assert_array_equal(result.times, full.times[10:-4])
    assert result.empty_frames == (10, 4)
    assert np.flatnonzero(result.failed).tolist() == [10]  # frame 20 of the trial, the only failure
    health = result.health  # (gait2392 unscaled: its mean marker distance is a problem of its own)
    assert health["checks"]["failed_frames"]["ok"] and health["checks"]["failed_frames"]["failed"] == {"IK": 1}
    assert any("14 empty frames" in c and "left out" in c for c in health["cautions"])
    # the frames solved fit as those of the trial without holes (to the IK's tolerance)
    whole = inverse_kinematics(model, full, quiet=True)
    solved = ~result.failed
    np.testing.assert_allclose(result.rms[solved], whole.rms[10:-4][solved], atol=2e-4)


def test_more_failures_than_the_limit_still_fail_and_empty_frames_alone_do_not(walk):
    model, full, _ = walk
    positions = np.array(full.positions)
    positions[:15] = np.nan  # 15 of 37 frames empty at its start: still no failure
    result = inverse_kinematics(model, dataclasses.replace(full, positions=positions), quiet=True)
    assert result.health["checks"]["failed_frames"]["ok"] and not result.failed.any()
    positions[20:25, :-2] = np.nan  # 5 frames inside with 2 markers: failures
    result = inverse_kinematics(model, dataclasses.replace(full, positions=positions), quiet=True)
    assert not result.health["checks"]["failed_frames"]["ok"] and int(result.failed.sum()) == 5


def test_calibration_leaves_empty_ends_out_and_cautions(walk):
    model, _, holed = walk
    with pytest.warns(OsimcalWarning, match="14 empty frames"):
        result = calibrate(model, {"walk": holed}, height=1.80, options=CalibrationOptions(frames=5, polish_frames=0))
    summary = json.loads(json.dumps(result_summary(result)))
    assert summary["ik"]["walk"]["empty_frames"] == [10, 4]
    assert summary["ik"]["walk"]["frames"] == holed.n_frames - 14 and summary["ik"]["walk"]["failed_frames"] == 1
    health = calibration_health(summary)
    assert health["checks"]["failed_frames"]["ok"]
    assert any("walk: 14 empty frames" in c for c in health["cautions"])


def test_a_start_without_the_root_s_markers_warns_nothing_from_numpy(walk):
    """The heading search centres the root on its markers: frames without any of them keep the
    start's translation, without numpy's "Mean of empty slice"."""
    model, full, _ = walk
    positions = np.array(full.positions)
    for name in ("R.ASIS", "L.ASIS", "V.Sacral"):
        positions[:3, full.index(name)] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        result = inverse_kinematics(model, dataclasses.replace(full, positions=positions), quiet=True)
    assert not result.failed.any()


def test_calibrate_trials_given_empty_ends_aligns_its_frames(walk):
    """The Python entry below `calibrate` (no reading, no trimming before it) leaves the empty
    ends out too, so every stage indexes the frames the IK solved: the polish's poses are those
    of its own frames, and the result equals that of the trimmed trial."""
    model, _, holed = walk
    options = CalibrationOptions(frames=5, polish_frames=10, holdout=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        given = calibrate_trials(model, {"walk": holed}, uniform_factor=1.05, options=options)
        trimmed = calibrate_trials(model, {"walk": holed.without_empty_ends()}, uniform_factor=1.05, options=options)
    np.testing.assert_array_equal(given.ik["walk"].times, holed.times[10:-4])
    np.testing.assert_allclose(given.factors, trimmed.factors, rtol=1e-9)
