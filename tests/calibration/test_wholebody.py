"""The shipped whole-body model calibrated: the default job on the synthetic throws (known
truth), cross-throw repeatability, and the seed lab's real SideStep .c3d."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from osimcal.calibration import CalibrationOptions, calibrate, write_calibration
from osimcal.calibration.default_job import declared_ties, default_setup, free_axes, models_folder, truth_lengths
from osimcal.cli import main
from osimcal.errors import ConfigError, OsimcalWarning
from osimcal.mocap import match_markers, read_markers, read_motion
from osimcal.mesh import find_model_meshes
from osimcal.mesh.lookup import copy_model_meshes
from osimcal.model import load_model

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_default_job_from_the_readme(tmp_path, monkeypatch, capsys):
    """`osimcal calibrate` with no arguments: the shipped model on the shipped throws."""
    monkeypatch.chdir(tmp_path)
    assert main(["-q", "calibrate"]) == 0
    out = capsys.readouterr().out
    assert "truth" in out and "segment lengths" in out and "95% [" in out and "--bootstrap 20" not in out
    folder = tmp_path / "osimcal_output" / "sample_calibration"
    names = sorted(p.name for p in folder.iterdir())
    assert "wholebody_calibrated.osim" in names and "calibration.json" in names and "setup_calibrate.xml" in names
    assert [n for n in names if n.endswith("_ik.mot")] == [f"throw{i}_ik.mot" for i in range(1, 5)]
    assert not [n for n in names if n.startswith(".")], "no temporary files left"
    summary = json.loads((folder / "calibration.json").read_text())
    model = load_model(MODELS / "osim" / "wholebody.osim")
    truth = truth_lengths(model)
    errors = np.array([summary["segment_lengths_m"][k] - v for k, v in truth.items()])
    assert len(errors) == 20 and np.abs(errors).max() < 0.002, dict(zip(truth, np.round(1000 * errors, 2)))
    # (measured: at most 0.9 mm off, the left forearm.) Every length has a bootstrap interval,
    # and they are honest: throws drawn with replacement, blocks of frames within each; 19 of the
    # 20 cover the truth as measured (the left forearm's ends 0.5 mm short); the test allows two misses
    uncertainty = summary["uncertainty"]
    measured = {n for n, e in summary["lengths"].items() if e["measured"]}
    assert set(uncertainty["lengths_m"]) == measured and len(measured) == 14  # the talus, ulna, scapula lengths follow a parent
    assert all("ci95" not in e and e["follows"] for n, e in summary["lengths"].items() if n not in measured)
    assert uncertainty["trials_resampled"] and all(b > 5 for b in uncertainty["block_frames"].values())
    covered = [uncertainty["lengths_m"][k]["ci95"][0] <= v <= uncertainty["lengths_m"][k]["ci95"][1] for k, v in truth.items()
               if k in measured]
    assert np.mean(covered) >= 0.9, dict(zip(truth, covered))
    # the filled-in setup repeats the run
    assert main(["-q", "calibrate", "--setup", str(folder / "setup_calibrate.xml"), "-o", str(tmp_path / "again")]) == 0
    again = json.loads((tmp_path / "again" / "calibration.json").read_text())
    for key, value in summary["segment_lengths_m"].items():
        assert again["segment_lengths_m"][key] == pytest.approx(value, abs=1e-9)


def test_calibrated_wholebody_loads_in_opensim(osim, tmp_path):
    setup = default_setup()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        result = calibrate(setup.model_file, list(setup.trial_files[:1]), height=setup.height, mass=setup.mass,
                           rotate="zup", options=CalibrationOptions(max_iterations=2, polish_frames=0))
    write_calibration(result, tmp_path, mass=setup.mass)
    model = osim.Model(str(tmp_path / "wholebody_calibrated.osim"))
    model.initSystem()
    assert model.getBodySet().getSize() == 21
    total = sum(model.getBodySet().get(i).getMass() for i in range(21))
    assert total == pytest.approx(setup.mass, rel=1e-9)
    # the meshes travel with it, so it renders from the output folder alone
    calibrated = load_model(tmp_path / "wholebody_calibrated.osim")
    found = find_model_meshes(calibrated, warn=False)
    assert len(found) == 21 and all(path is not None and path.parent == tmp_path / "Geometry" for path in found.values())
    for name, path in found.items():
        assert path.read_bytes() == (MODELS / "osim" / "Geometry" / name).read_bytes()
    # OpenSim's inverse dynamics takes the model and the IK motion as they are. With no ground
    # reaction forces, the pelvis's vertical residual carries the body weight: over a throw that
    # starts and ends at rest its mean is m g.
    tool = osim.InverseDynamicsTool()
    tool.setModelFileName(str(tmp_path / "wholebody_calibrated.osim"))
    tool.setCoordinatesFileName(str(tmp_path / "throw1_ik.mot"))
    tool.setLowpassCutoffFrequency(6.0)
    tool.setResultsDir(str(tmp_path))
    tool.setOutputGenForceFileName("id.sto")
    assert tool.run()
    moments = read_motion(tmp_path / "id.sto")
    assert moments.n_rows > 250 and np.isfinite(moments.values).all()
    kinds = {c.name: "force" if c.motion_type == "translational" else "moment" for c in calibrated.coordinates}
    assert {f"{name}_{kind}" for name, kind in kinds.items()} == set(moments.columns)
    weight = np.mean(moments.column("pelvis_ty_force"))
    assert weight == pytest.approx(setup.mass * 9.80665, rel=0.02), weight  # measured: 736.2 N against 735.5


def test_outputs_written_beside_the_generic_model_keep_its_meshes(tmp_path):
    """Writing a calibration into the generic model's own folder is refused, as the CLI refuses a
    non-empty folder (qa27 F1); the meshes copied beside the generic model leave its Geometry as it is."""
    shutil.copytree(MODELS / "osim" / "Geometry", tmp_path / "Geometry")
    shutil.copy(MODELS / "osim" / "wholebody.osim", tmp_path / "wholebody.osim")
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "Geometry").iterdir()}
    setup = default_setup()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        result = calibrate(tmp_path / "wholebody.osim", list(setup.trial_files[:1]), height=setup.height, rotate="zup",
                           options=CalibrationOptions(frames=10, max_iterations=1, polish_frames=0))
    with pytest.raises(ConfigError, match=f"output folder {tmp_path} is not empty"):
        write_calibration(result, tmp_path, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Geometry", "wholebody.osim"]
    assert not copy_model_meshes(result.generic, tmp_path)
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "Geometry").iterdir()} == before


def test_throws_calibrated_one_by_one_give_repeatable_lengths():
    """The paper's Table 1: one calibration per trial, every segment's length within 0.5 %
    (normalised SD across the four throws). Measured on the shipped throws: 0.07-0.17 %; over
    generator seeds 1-6 (pooled), 0.07-0.27 %, the pelvis the widest."""
    setup = default_setup()
    lengths = []
    for trial in setup.trial_files:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OsimcalWarning)
            result = calibrate(setup.model_file, [trial], height=setup.height, rotate="zup", filter_hz=5.0)
        lengths.append(list(result.lengths.values()))
    lengths = np.array(lengths)
    sigma_n = dict(zip(result.lengths, lengths.std(axis=0, ddof=1) / lengths.mean(axis=0)))
    assert len(sigma_n) == 20
    assert max(sigma_n.values()) < 0.005, {k: round(100 * v, 2) for k, v in sigma_n.items()}


@pytest.mark.parametrize("model_file, bound, acromion_bound", [("wholebody.osim", 0.012, 0.030), ("wholebody_sc.osim", 0.0105, 0.016)])
def test_real_sidestep_c3d(shared, model_file, bound, acromion_bound):
    """The seed lab's SideStep trial (1.78 m, 80 kg, Z-up): names match, and the mean marker
    distance beats the seed toolbox's 12.0 mm with its own model (the issue's bound is 15 mm).
    Measured with the priors on marker placement (offsets held near the landmark sites instead
    of a +-50 mm box; before them: 9.38 mm welded, acromions 20 and 19 mm; 7.61 mm with the SC
    DoF, acromions 8 and 7 mm): see the printed line."""
    path = shared("c3d", "ChgtDirection04.c3d")
    model = load_model(MODELS / "osim" / model_file)
    trial = read_markers(path, rotate="zup")
    match = match_markers(trial.names, model.marker_names)
    assert len(match.pairs) >= 38
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        result = calibrate(model, {"sidestep": trial}, height=1.78, mass=80.0)
    ik = result.ik["sidestep"]
    per_marker = dict(zip(ik.marker_names, np.nanmean(ik.errors[~ik.failed], axis=0)))
    mean = float(np.nanmean(ik.errors[~ik.failed]))
    print(f"{model_file}: mean marker distance {1000 * mean:.2f} mm, acromions {1000 * per_marker['RSHO']:.1f} and "
          f"{1000 * per_marker['LSHO']:.1f} mm")
    assert mean < bound, f"{1000 * mean:.2f} mm"
    assert max(per_marker["RSHO"], per_marker["LSHO"]) < acromion_bound, {k: per_marker[k] for k in ("RSHO", "LSHO")}
    assert result.history[-1]["mean_error_m"] < result.history[0]["mean_error_m"]


def test_free_axes_beside_the_model_are_used():
    axes = free_axes(MODELS / "osim" / "wholebody.osim")
    assert declared_ties(MODELS / "osim" / "wholebody.osim") == ("scapula_r", "scapula_l")
    assert declared_ties(MODELS / "osim" / "wholebody_legs.osim") == ()
    assert axes and all(set(v) <= set("xyz") for v in axes.values())
    assert models_folder() == MODELS
    assert free_axes(MODELS / "osim" / "wholebody_legs.osim") is None


def test_ties_beside_the_model_are_applied_and_checked(tmp_path):
    """A <model>_tied.json ties the bodies it lists to their parent's factor; a body the model
    does not have is an error that names the file."""
    model = tmp_path / "wb.osim"
    shutil.copy(MODELS / "osim" / "wholebody.osim", model)
    setup = default_setup()
    quick = CalibrationOptions(frames=10, max_iterations=1, polish_frames=0)
    (tmp_path / "wb_tied.json").write_text('["scapula_r"]')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        result = calibrate(model, [setup.trial_files[0]], height=setup.height, rotate="zup", options=quick)
    k = dict(zip(result.generic.body_names, result.factors))
    assert k["scapula_r"] == k["thorax"] and k["scapula_l"] != k["thorax"]
    (tmp_path / "wb_tied.json").write_text('["collarbone"]')
    with pytest.raises(ConfigError, match="wb_tied.json.*collarbone"):
        calibrate(model, [setup.trial_files[0]], height=setup.height, rotate="zup", options=quick)


def test_model_markers_without_data_are_named():
    """A model marker that no trial has is left out of the calibration, and the warning names it."""
    setup = default_setup()
    trial = read_markers(setup.trial_files[0], rotate="zup")
    trial = trial.select([n for n in trial.names if n not in ("RTOE", "LFHD")])
    quick = CalibrationOptions(frames=10, max_iterations=1, polish_frames=0)
    with pytest.warns(OsimcalWarning, match="no data in any trial, not used: LFHD, RTOE|no data in any trial, not used: RTOE, LFHD"):
        result = calibrate(setup.model_file, {"throw": trial}, height=setup.height, options=quick)
    assert len(result.ik["throw"].marker_names) == 38 and "RTOE" not in result.ik["throw"].marker_names
    # without a bootstrap the printed lengths carry the posterior's intervals, and say how to add resampling
    from osimcal.calibration.report_text import format_result

    assert "--bootstrap 20" in format_result(result) and "95% [" in format_result(result)


def test_per_axis_factors_recover_a_per_axis_subject():
    """A subject whose long bones are longer but slimmer (or shorter but wider) than the model:
    per-axis factors recover the axes the markers see (the thighs' length, the shanks' length and
    width, their depth to 0.025), and fit the markers better than one factor per segment
    can. Measured: within 0.002 (shank depth 0.018); mean marker distance 1.39 mm against 2.49 mm. The axes the markers barely see (the
    thigh's and upper arm's depth, x) stay near their segment's other axes (the isotropy prior)
    instead of running to the bounds, as they did without it."""
    from tests.calibration.synthetic import motion
    from osimcal.calibration.geometry import scaled_model, segment_lengths
    from osimcal.mocap import MarkerTrajectories

    path = MODELS / "osim" / "wholebody.osim"
    model, axes = load_model(path), free_axes(path)
    names = model.body_names
    rng = np.random.default_rng(5)
    k = np.repeat(rng.uniform(0.94, 1.06, len(names))[:, None], 3, axis=1)
    shapes = {"femur": (0.95, 1.06, 0.95), "tibia": (1.06, 0.95, 1.06), "humerus": (0.94, 1.05, 0.94)}
    for side in "rl":
        for body, shape in shapes.items():
            k[names.index(f"{body}_{side}")] = shape
        for body, partner in (("talus", f"tibia_{side}"), ("ulna", f"humerus_{side}"), ("scapula", "thorax")):
            k[names.index(f"{body}_{side}")] = k[names.index(partner)]
    d = np.zeros((len(model.markers), 3))
    for i, m in enumerate(model.markers):  # three draws per marker, whatever its free axes (a stable stream)
        d[i] = rng.uniform(-0.02, 0.02, 3) * [a in axes.get(m.name, ()) for a in "xyz"]
    q = motion(model, 300, 100.0, 6, amplitude=0.4)
    x = scaled_model(model, k, d).marker_positions(q) + rng.normal(0, 0.001, (300, len(model.markers), 3))
    trial = MarkerTrajectories(np.arange(300) / 100.0, tuple(model.marker_names), x, 100.0, "synthetic", {"units": "m"})
    truth = segment_lengths(model, k)
    fits = {}
    for per_axis in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OsimcalWarning)
            result = calibrate(path, {"t": trial}, options=CalibrationOptions(per_axis=per_axis, seed=5))
        errors = [result.lengths[n] - v for n, v in truth.items()]
        # one factor per segment cannot be a tibia 5 % shorter and 6 % wider at once (measured: 4.4 mm
        # at the shanks, the heel's height free; 0.9 mm elsewhere); per-axis factors can
        assert np.abs(errors).max() < (0.003 if per_axis else 0.005), (per_axis, np.round(1000 * np.array(errors), 2))
        fits[per_axis] = float(np.nanmean(result.ik["t"].errors))
    estimated = np.asarray(result.factors)
    for side in "rl":
        np.testing.assert_allclose(estimated[names.index(f"tibia_{side}"), 1:], shapes["tibia"][1:], atol=0.01)
        # the shank's depth (x) is seen less since the heel's height is free: measured 1.078 for 1.06
        np.testing.assert_allclose(estimated[names.index(f"tibia_{side}"), 0], shapes["tibia"][0], atol=0.025)
        # the thigh's width (z) is not seen: both knee markers sit on the flexion axis, where the
        # motion cannot tell how far they are from the knee centre along it
        np.testing.assert_allclose(estimated[names.index(f"femur_{side}"), 1], shapes["femur"][1], atol=0.01)
    assert fits[True] < 0.7 * fits[False], fits
    assert not [w for w in result.warnings if "bounds" in w], result.warnings
    assert np.abs(estimated - 1.0).max() < 0.15
