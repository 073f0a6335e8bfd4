"""The Python API's writers and `calibrate`'s trial arguments follow the CLI's rules (qa27 F1, F2,
F6, F7, F10): `write_ik` never writes onto the trial its result was computed from and replaces an
existing file only with overwrite=True; `write_calibration` takes a new or empty folder and
replaces a previous run only with overwrite=True; `calibrate` takes one path, a list of paths or
MarkerTrajectories, refuses a file given twice, trial names that would leave the output folder, and
a rotation of trials given in memory. The runs: arm26 on its elbow-flexion trial (8 frames)."""

from __future__ import annotations

import dataclasses
import os
import shutil
import warnings

import numpy as np
import pytest

import osimcal
from osimcal import cli
from osimcal.calibration import CalibrationOptions
from osimcal.errors import ConfigError, OsimcalWarning
from tests.conftest import shared_path

OPTIONS = CalibrationOptions(frames=8, polish_frames=10, holdout=False, max_iterations=1)


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    """arm26's model and trial copied into a folder of their own: (model path, trial path)."""
    folder = tmp_path_factory.mktemp("arm")
    for name in ("arm26.osim", "arm26_elbow_flex.trc"):
        shutil.copy(shared_path("arm26", name), folder)
    return folder / "arm26.osim", folder / "arm26_elbow_flex.trc"


@pytest.fixture(scope="module")
def calibrated(arm):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return osimcal.calibrate(arm[0], [arm[1]], options=OPTIONS)


def _calibrate(model, trials, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return osimcal.calibrate(model, trials, options=OPTIONS, **kw)


def _files(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_write_ik_never_writes_onto_its_trial_and_replaces_a_file_only_with_overwrite(arm, tmp_path):
    model_path, trial = arm
    before = trial.read_bytes()
    model = osimcal.load_model(model_path)
    for given in (trial, osimcal.read_markers(trial)):  # a path, or trajectories read from it
        ik = osimcal.inverse_kinematics(model, given, quiet=True)
        with pytest.raises(ConfigError, match=f"would overwrite the input {trial}"):
            osimcal.write_ik(model, ik, trial, overwrite=True)
        with pytest.raises(ConfigError, match="would overwrite the input"):
            osimcal.write_ik(model, ik, tmp_path / "ok.mot", trial, overwrite=True)  # the errors .sto onto it
        with pytest.raises(ConfigError, match="would overwrite the input"):
            osimcal.write_ik(model, ik, model_path, overwrite=True)
    assert trial.read_bytes() == before and not (tmp_path / "ok.mot").exists()
    out = tmp_path / "walk_ik.mot"
    assert osimcal.write_ik(model, ik, out) == [out]
    first = out.read_bytes()
    with pytest.raises(ConfigError, match=f"output {out} exists already: .*overwrite=True"):
        osimcal.write_ik(model, ik, out, tmp_path / "new.sto")
    assert not (tmp_path / "new.sto").exists()  # refused before anything was written
    shifted = dataclasses.replace(ik, q=ik.q + 0.01)
    assert osimcal.write_ik(model, shifted, out, overwrite=True) == [out] and out.read_bytes() != first


def test_write_calibration_takes_a_new_folder_and_replaces_a_run_only_with_overwrite(arm, calibrated, tmp_path):
    out = tmp_path / "out"
    written = osimcal.write_calibration(calibrated, out)
    assert all(p.exists() and p.parent == out for p in written) and (out / "arm26_elbow_flex_ik.mot") in written
    listing = _files(out)
    with pytest.raises(ConfigError, match=f"output folder {out} is not empty .*overwrite=True"):
        osimcal.write_calibration(calibrated, out)
    (out / "notes.txt").write_text("mine")
    with pytest.warns(OsimcalWarning, match="kept in .*: notes.txt"):
        assert osimcal.write_calibration(calibrated, out, overwrite=True) == written
    assert _files(out) == sorted(listing + ["notes.txt"]) and (out / "notes.txt").read_text() == "mine"
    other = tmp_path / "lab"
    other.mkdir()
    (other / "session.txt").write_text("x")
    with pytest.raises(ConfigError, match="holds no osimcal run"):
        osimcal.write_calibration(calibrated, other, overwrite=True)
    assert _files(other) == ["session.txt"]
    with pytest.raises(ConfigError, match="not empty"):  # the trial's own folder
        osimcal.write_calibration(calibrated, arm[1].parent)


def test_calibrate_takes_one_path_or_trajectories_as_inverse_kinematics_does(arm, calibrated):
    model, trial = arm
    one = _calibrate(model, str(trial))  # a str is one trial, not its characters
    assert list(one.ik) == ["arm26_elbow_flex"]
    np.testing.assert_allclose(one.factors, calibrated.factors, rtol=0, atol=1e-12)
    read = _calibrate(model, [osimcal.read_markers(trial)])
    assert list(read.ik) == ["arm26_elbow_flex"] and read.setup is None
    np.testing.assert_allclose(read.factors, calibrated.factors, rtol=0, atol=1e-12)
    with pytest.raises(ConfigError, match="trials must be .trc/.c3d paths, MarkerTrajectories or .* got a int"):
        _calibrate(model, [3])


@pytest.mark.parametrize("name", ["../../escaped", "sub/dir x", "..", "a\\b", ""])
def test_a_trial_name_that_would_leave_the_output_folder_is_refused(arm, calibrated, tmp_path, name):
    trial = osimcal.read_markers(arm[1])
    with pytest.raises(ConfigError, match=f"trial name {name!r}".replace("\\", "\\\\")):
        _calibrate(arm[0], {name: trial, "fine": trial.between(None, 0.5)})
    renamed = dataclasses.replace(calibrated, ik={name: calibrated.ik["arm26_elbow_flex"]})  # built by hand
    out = tmp_path / "a" / "b" / "out"
    with pytest.raises(ConfigError, match="cannot name output files"):
        osimcal.write_calibration(renamed, out)
    assert _files(tmp_path) == []  # nothing written, inside the folder or outside


def test_rotate_with_trials_in_memory_is_refused_as_inverse_kinematics_refuses_it(arm):
    trial = osimcal.read_markers(arm[1])
    model = osimcal.load_model(arm[0])
    with pytest.raises(ValueError) as ik_error:
        osimcal.inverse_kinematics(model, trial, rotate="zup")
    for trials, static in (({"walk": trial}, None), ([trial], None), ([arm[1]], trial)):
        with pytest.raises(ValueError) as error:
            _calibrate(model, trials, static=static, rotate="zup")
        assert str(error.value) == str(ik_error.value)


def test_a_trial_file_given_twice_is_refused(arm, tmp_path, capsys):
    model, trial = arm
    link = tmp_path / "again.trc"
    os.symlink(trial, link)
    for twice in ([trial, trial], [trial, link]):
        with pytest.raises(ConfigError, match=f"trial file {twice[1]} is given twice"):
            _calibrate(model, twice)
    read = osimcal.read_markers(trial)
    for twice in ({"a": read, "b": read}, [read, read]):
        with pytest.raises(ConfigError, match="trials '.+' and '.+' are the same MarkerTrajectories: each trial is given once"):
            _calibrate(model, twice)
    halves = _calibrate(model, {"first": read.between(None, 0.5), "second": read.between(0.5, None)})  # parts of one file
    assert list(halves.ik) == ["first", "second"]
    out = tmp_path / "out"
    assert cli.main(["-q", "calibrate", str(model), str(trial), str(trial), "-o", str(out)]) == 2
    assert f"trial file {trial} is given twice" in capsys.readouterr().err and not out.exists()
    assert cli.main(["-q", "calibrate", str(model), str(trial), "--cross", str(link), "-o", str(out)]) == 2
    assert f"trial file {link} is given twice (as {trial})" in capsys.readouterr().err and not out.exists()


def test_the_warnings_of_reading_the_trials_are_kept_with_the_calibration(arm):
    """A hole in a trial's time column, filtered run by run, is said while the trial is read: the
    warning is raised as before and kept in the result (calibration.json, the report), as the
    calibration's own are; it was shown but missing from the result's count and files."""
    trial = osimcal.read_markers(arm[1])
    keep = np.r_[0:20, 40:trial.n_frames]
    holed = dataclasses.replace(trial, times=trial.times[keep], positions=trial.positions[keep])
    with pytest.warns(OsimcalWarning, match="the time column jumps"):
        result = osimcal.calibrate(arm[0], {"holed": holed}, filter_hz=6.0, options=OPTIONS)
    assert [w for w in result.warnings if "the time column jumps" in w]
