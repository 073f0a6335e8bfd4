"""The calibration: known synthetic truth, real data evaluated by OpenSim, repeatability,
uncertainty coverage, bad input."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from osimcal.calibration import CalibrationOptions, calibrate, calibrate_trials
from osimcal.calibration.geometry import segment_lengths
from osimcal.errors import ConfigError, OsimcalWarning
from osimcal.ik import inverse_kinematics, read_ik_setup
from osimcal.mocap import read_markers
from osimcal.model import load_model
from tests.calibration.synthetic import make_subject

# gait2392 cannot tell some segment factors from its markers moving (every marker is free):
# the torso (no child segment), the feet (markers only on the calcaneus, toes without markers).
# The calibration ties them to their parents; the synthetic truth does the same.
GAIT_TIES = {"talus_r": "tibia_r", "talus_l": "tibia_l", "calcn_r": "tibia_r", "calcn_l": "tibia_l",
             "toes_r": "tibia_r", "toes_l": "tibia_l", "torso": "pelvis"}


@pytest.fixture(scope="module")
def gait(request):
    from tests.conftest import shared_path

    return load_model(shared_path("gait2392", "gait2392_simbody.osim"), markers=shared_path("gait2392", "gait2392_Scale_MarkerSet.xml"))


def _quiet_calibrate(model, trials, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        return calibrate_trials(model, trials, **kw)


def _determined_marker_error(result, subject):
    """RMS (m) over marker axes the calibration does not report as undetermined."""
    undetermined = {u.split(":", 1)[1] for u in result.undetermined if u.startswith("offset:")}
    errors = []
    for i, (est, true) in enumerate(zip(result.model.markers, subject.model.markers)):
        for a, axis in enumerate("xyz"):
            if f"{est.name}.{axis}" not in undetermined:
                errors.append(est.location_in_body[a] - true.location_in_body[a])
    return float(np.sqrt(np.mean(np.square(errors)))), len(errors)


def test_synthetic_subject_recovered(gait):
    subject = make_subject(gait, seed=11, ties=GAIT_TIES)
    result = _quiet_calibrate(gait, {"trial": subject.trial}, options=CalibrationOptions(seed=11))
    truth = segment_lengths(gait, subject.factors)
    errors = np.array([result.lengths[n] - truth[n] for n in truth])
    assert np.sqrt(np.mean(errors**2)) < 0.002, dict(zip(truth, np.round(1000 * errors, 2)))
    rms, count = _determined_marker_error(result, subject)
    assert count > 80 and rms < 0.005
    assert result.converged and len(result.history) <= 9  # iteration 0, at most 7 of the paper's loop (5 % rule; the first, at the uniform start's noise, is mostly the prior's), the polish
    # it really moved: the uncalibrated lengths are off by centimetres
    generic = np.array([result.generic_lengths[n] - truth[n] for n in truth])
    assert np.sqrt(np.mean(generic**2)) > 0.01


def test_bootstrap_intervals_cover_the_truth(gait):
    """Subjects whose markers lie off their sites as the priors say (landmarks a few mm, wands a
    few cm): measured lengths get intervals that hold the truth; lengths that follow a parent's
    factor (the talus's: no marker of its own) get none. (The truth suite, tests/truth, checks
    coverage on subjects made by OpenSim.)"""
    from osimcal.calibration.priors import marker_priors

    prior_sd = {name: p.sigma for name, p in marker_priors(gait, {}).items()}
    covered = []
    for seed in (21, 22, 23):
        subject = make_subject(gait, seed=seed, ties=GAIT_TIES, n=200, prior_sd=prior_sd)
        result = _quiet_calibrate(gait, {"trial": subject.trial}, options=CalibrationOptions(seed=seed, bootstrap=30))
        truth = segment_lengths(gait, subject.factors)
        intervals = result.uncertainty["lengths_m"]
        assert {n for n, e in result.length_table.items() if not e["measured"]} == {"talus_r->calcn_r", "talus_l->calcn_l"}
        assert set(intervals) == {n for n, e in result.length_table.items() if e["measured"]}
        for name in intervals:
            lo, hi = intervals[name]["ci95"]
            covered.append(lo <= truth[name] <= hi)
    assert np.mean(covered) >= 0.9, f"coverage {np.mean(covered):.2f}"


@pytest.fixture(scope="module")
def real_case():
    from tests.conftest import shared_path

    base = shared_path("gait2392")
    return {
        "model": base / "gait2392_simbody.osim",
        "markers": base / "gait2392_Scale_MarkerSet.xml",
        "static": base / "subject01_static.trc",
        "walk": base / "subject01_walk1.trc",
        "setup": read_ik_setup(base / "subject01_Setup_IK.xml"),
    }


def _walk_rms_by_opensim(osim, calibrated_path, case, tmp_path):
    """Mean per-frame RMS (m) over the IK setup's markers on the walk (0.5-2.5 s), OpenSim
    placing the calibrated model at the coordinates of our IK with that setup."""
    from osimcal.cli import main
    from tests.ik.oracle import weighted_rms_by_opensim

    mot = tmp_path / "walk_eval.mot"
    assert main(["-q", "ik", str(calibrated_path), "--setup", str(case["setup"].path), "-o", str(mot), "--overwrite"]) == 0
    unit = {n: 1.0 for n in case["setup"].tasks.marker_weights}
    _, rms = weighted_rms_by_opensim(osim, calibrated_path, mot, case["walk"], unit)
    return float(rms.mean())


def test_real_gait_calibration_beats_opensim_scale_and_ik(osim, real_case, tmp_path):
    """OpenSim's Scale + IK gives 22.1 mm on this walk (reference/opensim_baseline.md)."""
    from osimcal.cli import main

    out = tmp_path / "cal"
    code = main(["-q", "calibrate", str(real_case["model"]), str(real_case["walk"]), "--static", str(real_case["static"]),
                 "--static-range", "1", "2", "--markers", str(real_case["markers"]), "--mass", "72.6", "-o", str(out)])
    assert code == 0
    calibrated = out / "gait2392_simbody_calibrated.osim"
    model = osim.Model(str(calibrated))
    model.initSystem()
    rms = _walk_rms_by_opensim(osim, calibrated, real_case, tmp_path)
    assert rms <= 0.8 * 0.02214, f"{1000 * rms:.2f} mm"
    total = sum(model.getBodySet().get(i).getMass() for i in range(model.getBodySet().getSize()))
    assert total == pytest.approx(72.6, rel=1e-9)
    # the static-only calibration, like for like with OpenSim's static-based scaling: reported
    static_out = tmp_path / "static_only"
    assert main(["-q", "calibrate", str(real_case["model"]), "--static", str(real_case["static"]), "--static-range", "1", "2",
                 "--markers", str(real_case["markers"]), "-o", str(static_out)]) == 0
    static_rms = _walk_rms_by_opensim(osim, static_out / "gait2392_simbody_calibrated.osim", real_case, tmp_path)
    print(f"walk RMS evaluated by OpenSim: static+walk {1000 * rms:.2f} mm, static only {1000 * static_rms:.2f} mm (OpenSim 22.14 mm)")
    assert static_rms < 0.0245


def test_repeatability_across_seeds(gait, real_case):
    walk = read_markers(real_case["walk"])
    lengths = []
    for seed in range(5):
        result = _quiet_calibrate(gait, {"walk": walk}, options=CalibrationOptions(seed=seed))
        lengths.append(list(result.lengths.values()))
    lengths = np.array(lengths)
    sigma_n = lengths.std(axis=0, ddof=1) / lengths.mean(axis=0)
    assert sigma_n.max() < 0.005, f"normalised SD up to {100 * sigma_n.max():.2f} %"


def test_bad_input(gait, real_case):
    walk = read_markers(real_case["walk"])
    renamed = dataclasses.replace(walk, names=tuple(f"x{n}" for n in walk.names))
    with pytest.raises(ConfigError, match="no model marker"):
        calibrate_trials(gait, {"walk": renamed})
    with pytest.raises(ConfigError, match="nothing to calibrate"):
        calibrate_trials(gait, {"walk": walk}, options=CalibrationOptions(uncertain={}, tied=tuple(gait.body_names)))
    lost = dataclasses.replace(walk, positions=np.full_like(walk.positions, np.nan))
    with pytest.raises(ConfigError, match="no data for them in any frame"):
        _quiet_calibrate(gait, {"walk": lost})
    with pytest.raises(ConfigError, match="subset"):
        calibrate_trials(gait, {"walk": walk}, options=CalibrationOptions(subset="bogus"))
    with pytest.raises(ConfigError, match="height"):
        calibrate(gait, {"walk": walk}, height=-1.0)


def test_mixed_units_are_noted(gait, real_case):
    walk = read_markers(real_case["walk"])
    half = walk.between(0.0, 1.2)
    other = dataclasses.replace(walk.between(1.3, 2.5), metadata=dict(walk.metadata, units="m"))
    with pytest.warns(OsimcalWarning, match="different units"):
        calibrate_trials(gait, {"a": half, "b": other}, options=CalibrationOptions(max_iterations=1))


def test_walk_ik_after_calibration_is_better_than_before(gait, real_case):
    walk = read_markers(real_case["walk"])
    result = _quiet_calibrate(gait, {"walk": walk})
    assert result.history[-1]["mean_error_m"] < 0.5 * result.history[0]["mean_error_m"]
    setup = real_case["setup"]
    before = inverse_kinematics(gait, walk, setup.tasks.marker_weights, start=0.5, end=2.5, quiet=True)
    after = inverse_kinematics(result.model, walk, setup.tasks.marker_weights, start=0.5, end=2.5, quiet=True)
    assert np.mean(after.rms) < 0.7 * np.mean(before.rms)


def test_per_axis_factors_write_a_model_opensim_agrees_with(osim, gait, tmp_path):
    """Per-axis factors go through OpenSim's non-uniform scaling rules: OpenSim's markers on the
    written model equal the calibration's own kinematics."""
    from osimcal.calibration import write_calibration
    from tests.builders import OpenSimOracle

    subject = make_subject(gait, seed=5, ties=GAIT_TIES, n=120)
    result = _quiet_calibrate(gait, {"trial": subject.trial}, options=CalibrationOptions(per_axis=True, max_iterations=2))
    assert result.factors.shape == (len(gait.bodies), 3)
    assert np.ptp(result.factors, axis=1).max() > 1e-4  # the axes really differ
    write_calibration(result, tmp_path)
    oracle = OpenSimOracle(osim, tmp_path / "gait2392_simbody_calibrated.osim")
    q = result.ik["trial"].q[[0, 60]]
    ours = result.model.marker_positions(q)
    for row in range(2):
        oracle.pose(dict(zip(gait.coordinate_names, q[row])))
        np.testing.assert_allclose(oracle.marker_positions(gait.marker_names), ours[row], atol=1e-9)


def test_per_axis_factors_measure_a_small_subject_as_uniform_ones_do(gait, real_case):
    """A thigh's width axis has no marker spread along it: with per-axis factors the isotropy
    prior holds it to the thigh's other axes, and the segment stays measured. Judged axis by axis
    (before), one such axis tied the whole segment to its parent as "not measured" once the
    subject was small enough: the real walk shrunk to 0.65 (a child) tied both thighs to the
    pelvis (their width axes' SD 0.051 against the 5 % rule; 0.047 at full size)."""
    walk = read_markers(real_case["walk"])
    child = dataclasses.replace(walk, positions=0.65 * walk.positions)
    result = _quiet_calibrate(gait, {"walk": child}, options=CalibrationOptions(per_axis=True, max_iterations=2))
    limbs = [n for n in result.length_table if n.startswith(("femur_r->", "femur_l->", "tibia_r->", "tibia_l->"))]
    assert len(limbs) == 4
    for name in limbs:
        assert result.length_table[name]["measured"], f"{name}: {result.length_table[name]}"


def test_per_axis_factors_on_a_body_opensim_scales_only_uniformly_are_refused_before_any_work():
    """leg39's knee translations follow the knee angle through CoordinateCouplerConstraints,
    whose scale factor takes the femur's one factor: OpenSim defines no non-uniform scaling there.
    Per-axis factors for the femur are refused up front (they were, before, only when the
    calibrated model was written, after the whole run)."""
    from tests.conftest import shared_path

    leg = load_model(shared_path("leg39", "leg39.osim"))
    subject = make_subject(leg, seed=1, n=5)
    with pytest.raises(ConfigError, match="body 'femur_r' needs one uniform factor: it is the parent of joint 'knee_r'"):
        _quiet_calibrate(leg, {"trial": subject.trial}, options=CalibrationOptions(per_axis=True, max_iterations=1))


def test_parameters_at_bounds_are_named():
    from osimcal.calibration.calibrate import parameters_at_bounds

    labels = ["factor:femur_r", "factor:tibia_r", "offset:RKNE.x", "offset:RKNE.z"]
    theta = np.array([1.2, 1.05, -0.05, 0.049])
    assert parameters_at_bounds(theta, labels, 2, (0.8, 1.2), 0.05) == ["factor:femur_r = 1.2000", "offset:RKNE.x = -50.0 mm"]
    assert parameters_at_bounds(np.array([1.0, 0.8, 0.0, 0.0]), labels, 2, (0.8, 1.2), 0.05) == ["factor:tibia_r = 0.8000"]


def test_a_symmetric_calibration_says_what_it_assumes(gait, real_case):
    """Left and right sharing one factor is an assumption the intervals cannot cover: the run
    says so (an asymmetric subject calibrated symmetric falls outside its intervals)."""
    walk = read_markers(real_case["walk"]).between(0.0, 1.0)
    with pytest.warns(OsimcalWarning, match="assume a symmetric subject"):
        calibrate_trials(gait, {"walk": walk}, options=CalibrationOptions(symmetric=True, max_iterations=1, polish_frames=0,
                                                                         holdout=False))
