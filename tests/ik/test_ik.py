"""Inverse kinematics: against OpenSim's IK tool on the shared cases, known truth, bad input."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from osimcal.cli import main
from osimcal.errors import ConfigError, OsimcalWarning, OsimParseError
from osimcal.ik import inverse_kinematics, read_ik_setup
from osimcal.kinematics.motion import coordinates_from_motion
from osimcal.mocap import MarkerTrajectories, read_markers, read_motion
from osimcal.model import load_model
from tests.ik.oracle import run_opensim_ik, weighted_rms_by_opensim

CASES = [
    # case, model (relative to the case folder), IK setup, tolerance on the angle RMS (deg)
    ("gait2392", "OutputReference/subject01_simbody.osim", "subject01_Setup_IK.xml", "OutputReference/subject01_walk1_ik.mot"),
    ("arm26", "arm26.osim", "arm26_Setup_InverseKinematics.xml", "OutputReference/arm26_InverseKinematics.mot"),
    ("leg39", "leg39.osim", "leg39_swing_short_IK_Setup.xml", None),
]


def _angle_rms_deg(model, ours_path, theirs_path, times_range=None):
    ours, theirs = read_motion(ours_path), read_motion(theirs_path)
    q_ours = coordinates_from_motion(model, ours)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        q_theirs = coordinates_from_motion(model, theirs)
    common = [i for i, t in enumerate(theirs.times) if np.min(np.abs(ours.times - t)) < 1e-6]
    rows = [int(np.argmin(np.abs(ours.times - theirs.times[i]))) for i in common]
    rot = model.rotational & np.isin(np.arange(len(model.coordinates)), model.independent)
    diff = np.degrees(q_ours[rows][:, rot] - q_theirs[common][:, rot])
    return np.sqrt(np.mean(diff**2)), len(common)


@pytest.mark.parametrize("case,model_name,setup_name,reference", CASES)
def test_ik_at_least_as_accurate_as_opensim(osim, shared, tmp_path, case, model_name, setup_name, reference):
    setup = read_ik_setup(shared(case, setup_name))
    model_path = shared(case, model_name)
    ours = tmp_path / "ours.mot"
    assert main(["-q", "ik", str(model_path), "--setup", str(setup.path), "-o", str(ours), "--errors", str(tmp_path / "e.sto")]) == 0
    theirs = run_opensim_ik(osim, setup, model_path, tmp_path)
    weights = setup.tasks.marker_weights
    t_ours, rms_ours = weighted_rms_by_opensim(osim, model_path, ours, setup.marker_file, weights)
    t_theirs, rms_theirs = weighted_rms_by_opensim(osim, model_path, theirs, setup.marker_file, weights)
    assert len(t_ours) == len(t_theirs) and np.allclose(t_ours, t_theirs, atol=1e-6)
    worse = rms_ours - rms_theirs
    assert worse.max() <= 1e-4, f"worst frame {1000 * worse.max():.3f} mm worse than OpenSim"
    model = load_model(model_path)
    rms_deg, n = _angle_rms_deg(model, ours, theirs)
    assert n == len(t_ours) and rms_deg < 1.0
    if reference is not None:
        rms_ref, n_ref = _angle_rms_deg(model, ours, shared(case, reference))
        assert n_ref > 0 and rms_ref < 1.0


def _synthetic_trial(model, q, noise=0.0, seed=0):
    x = model.marker_positions(q)
    if noise:
        x = x + np.random.default_rng(seed).normal(0, noise, x.shape)
    times = np.arange(q.shape[0]) / 100.0
    return MarkerTrajectories(times, tuple(model.marker_names), x, 100.0, "synthetic")


def _observable(model):
    """Independent coordinates that move some marker (a coordinate of a marker-less body does not)."""
    _, J = model.marker_jacobian(model.default_q[None])
    moves = np.abs(J[0]).max(axis=(0, 1)) > 1e-9
    return {int(i) for i, m in zip(model.independent, moves) if m}


def _smooth_motion(model, n=60, seed=0, amplitude=0.35):
    """A smooth motion about the default pose, inside the ranges; locked coordinates and
    coordinates no marker observes are held at their defaults."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)[:, None]
    q = np.tile(model.default_q, (n, 1))
    ind = model.independent
    observable = _observable(model)
    for i in ind:
        c = model.coordinates[i]
        if c.locked or int(i) not in observable:
            continue
        lo, hi = c.range
        centre = np.clip(c.default_value, lo, hi)
        span = amplitude * min(hi - lo, 2.0) / 2
        wave = span * np.sin(2 * np.pi * (rng.uniform(0.3, 1.0) * t + rng.uniform()))
        q[:, i] = np.clip(centre + wave[:, 0], lo + 1e-3, hi - 1e-3)
    return q


@pytest.mark.parametrize("case,name,marker_set", [
    ("gait2392", "OutputReference/subject01_simbody.osim", None),
    ("arm26", "arm26.osim", None),
    ("leg39", "leg39.osim", None),
])
def test_exact_markers_recover_known_coordinates(shared, case, name, marker_set):
    model = load_model(shared(case, name))
    q_true = _smooth_motion(model)
    trial = _synthetic_trial(model, q_true)
    result = inverse_kinematics(model, trial)
    ind = model.independent
    free = np.array([not model.coordinates[i].locked for i in ind])
    err = np.abs(result.q[:, ind[free]] - q_true[:, ind[free]])
    rot = model.rotational[ind[free]]
    assert err[:, rot].max() < 1e-6, f"max angle error {err[:, rot].max():.2e} rad"
    if (~rot).any():
        assert err[:, ~rot].max() < 1e-7
    assert np.nanmax(result.errors) < 1e-7


def test_noisy_markers_give_noise_level_errors(shared):
    model = load_model(shared("gait2392", "OutputReference/subject01_simbody.osim"))
    q_true = _smooth_motion(model, n=40, seed=3)
    noise = 0.002
    result = inverse_kinematics(model, _synthetic_trial(model, q_true, noise=noise, seed=4))
    n_obs, n_free = 3 * len(result.marker_names), int(sum(not model.coordinates[i].locked for i in model.independent))
    expected = noise * np.sqrt(3 * (n_obs - n_free) / n_obs)  # residual RMS of a least-squares fit
    assert np.mean(result.rms) == pytest.approx(expected, rel=0.15)
    # the fit is no worse than the truth itself
    truth_rms = np.sqrt(np.mean(np.sum((model.marker_positions(q_true) - _synthetic_trial(model, q_true, noise, 4).positions) ** 2, axis=2), axis=1))
    assert np.all(result.rms <= truth_rms + 1e-9)
    ind = [i for i in model.independent if model.rotational[i] and not model.coordinates[i].locked]
    assert np.degrees(np.sqrt(np.mean((result.q[:, ind] - q_true[:, ind]) ** 2))) < 2.0


def test_first_frame_far_from_default_pose(shared):
    """A subject walking the other way, away from the origin: the robust first frame finds it."""
    model = load_model(shared("gait2392", "OutputReference/subject01_simbody.osim"))
    q = _smooth_motion(model, n=20, seed=5)
    for name, value in (("pelvis_rotation", np.pi * 0.9), ("pelvis_tx", 3.0), ("pelvis_tz", -2.0)):
        q[:, model.coordinate_index(name)] += value
    result = inverse_kinematics(model, _synthetic_trial(model, q))
    assert np.nanmax(result.errors) < 1e-6


def test_heading_found_when_the_geometry_fits_loosely(shared):
    """Markers of a subject 12 % larger than the model, facing the other way: no pose fits
    well, the heading is settled by the pelvis fits alone, and it is the right one."""
    from osimcal.calibration.geometry import scaled_model

    model = load_model(shared("gait2392", "OutputReference/subject01_simbody.osim"))
    bigger = scaled_model(model, np.full(len(model.bodies), 1.12))
    q = _smooth_motion(model, n=20, seed=6)
    turn = model.coordinate_index("pelvis_rotation")
    q[:, turn] += np.pi * 0.9
    result = inverse_kinematics(model, _synthetic_trial(bigger, q))
    assert np.mean(result.rms) > 0.01  # it really fits loosely
    error = np.angle(np.exp(1j * (result.q[:, turn] - q[:, turn])))
    assert np.degrees(np.abs(error)).max() < 30.0  # the misfit tilts it (measured: up to 13 deg), never a quarter turn


def test_missing_markers_and_failed_frames(shared, tmp_path):
    model = load_model(shared("arm26", "arm26.osim"))
    trial = read_markers(shared("arm26", "arm26_elbow_flex.trc"))
    pos = trial.positions.copy()
    pos[10:13, 1] = np.nan  # one marker missing: frames with 2 markers fail
    pos[40, :] = np.nan
    extra = np.concatenate([pos, np.zeros((pos.shape[0], 1, 3))], axis=1)
    trial = dataclasses.replace(trial, positions=extra, names=trial.names + ("NotInModel",))
    with pytest.warns(OsimcalWarning) as record:
        result = inverse_kinematics(model, trial)
    text = " ".join(str(w.message) for w in record)
    assert "NotInModel" in text and "failed" in text
    assert result.failed[10:13].all() and result.failed[40] and not result.failed[:10].any()
    assert np.isnan(result.errors[40]).all() and np.isfinite(result.errors[0]).all()
    from osimcal.ik import write_marker_errors

    write_marker_errors(tmp_path / "e.sto", result)
    table = read_motion(tmp_path / "e.sto")
    assert table.column("failed")[10] == 1.0 and table.column("failed")[0] == 0.0
    # a failed frame has no error, not a perfect fit: NaN, also where its markers fit exactly (10-12)
    summary = ("total_squared_error", "marker_error_RMS", "marker_error_max")
    for name in summary:
        assert np.isnan(table.column(name)[result.failed]).all() and np.isfinite(table.column(name)[~result.failed]).all()
    assert table.column("marker_error_RMS")[0] == pytest.approx(result.rms[0], abs=1e-10)
    # OpenSim's reader gives NaN there too (its legacy Storage cannot read NaN in any column)
    opensim = pytest.importorskip("opensim")
    read = opensim.TimeSeriesTable(str(tmp_path / "e.sto"))
    for name in summary:
        column = read.getDependentColumn(name).to_numpy()
        assert np.isnan(column[result.failed]).all()
        assert np.allclose(column[~result.failed], table.column(name)[~result.failed], atol=1e-9)


def test_time_range_outside_trial(shared):
    model = load_model(shared("arm26", "arm26.osim"))
    with pytest.raises(ConfigError, match="time range"):
        inverse_kinematics(model, shared("arm26", "arm26_elbow_flex.trc"), start=5.0, end=6.0)


def test_an_open_time_range_is_said_as_such(shared):
    model = load_model(shared("arm26", "arm26.osim"))
    with pytest.raises(ConfigError, match=r"no frame in the time range from 50 s \(the trial spans 0-"):
        inverse_kinematics(model, shared("arm26", "arm26_elbow_flex.trc"), start=50)


def test_api_weights_name_what_left_nothing_to_track(shared):
    """weights= tracks only the markers it names: a misspelt one is named with the model's
    closest marker (it was 'no marker of the trial matches a model marker', both lists alike),
    and a negative weight is an error (it was left out silently)."""
    model = load_model(shared("arm26", "arm26.osim"))
    trial = shared("arm26", "arm26_elbow_flex.trc")
    name = model.marker_names[0]
    with pytest.raises(ConfigError, match=rf"only those are tracked: not in the model: {name}X \(did you mean '{name}'\?\)"):
        inverse_kinematics(model, trial, weights={name + "X": 2.0}, quiet=True)
    with pytest.raises(ConfigError, match=rf"weights: marker '{name}' has weight -1.0: a weight is a number >= 0"):
        inverse_kinematics(model, trial, weights={name: -1.0}, quiet=True)


def test_setup_naming_missing_file_and_no_partial_output(shared, tmp_path, capsys):
    text = shared("arm26", "arm26_Setup_InverseKinematics.xml").read_text().replace("arm26_elbow_flex.trc", "missing.trc")
    setup = tmp_path / "setup.xml"
    setup.write_text(text)
    out = tmp_path / "out.mot"
    code = main(["ik", str(shared("arm26", "arm26.osim")), "--setup", str(setup), "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "missing.trc" in err and str(setup) in err
    assert list(tmp_path.iterdir()) == [setup]


def test_setup_reader(shared):
    setup = read_ik_setup(shared("gait2392", "subject01_Setup_IK.xml"))
    assert setup.time_range == (0.5, 2.5)
    assert len(setup.tasks.marker_weights) == 31
    assert sorted(set(setup.tasks.marker_weights.values())) == [0.1, 0.5, 1.0, 10.0]
    assert [t.name for t in setup.tasks.coordinate_tasks] == ["subtalar_angle_r", "mtp_angle_r", "subtalar_angle_l", "mtp_angle_l"]
    assert read_ik_setup(shared("arm26", "arm26_Setup_InverseKinematics.xml")).constraint_weight == np.inf
    with pytest.raises(OsimParseError):
        read_ik_setup(shared("arm26", "arm26.osim"))
