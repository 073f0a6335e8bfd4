"""Every shared model that comes with a trial calibrates end to end, and the written model has the
calibration's own kinematics (leg39 once failed there: its knee translations, driven by coupler
constraints, were not scaled with the femur inside the calibration)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from osimcal.calibration.calibrate import CalibrationOptions
from osimcal.calibration.output import write_calibration
from osimcal.calibration.run import calibrate
from osimcal.model import load_model

CASES = {
    "gait2392": dict(model="gait2392_simbody.osim", markers="gait2392_Scale_MarkerSet.xml",
                     trials=["subject01_walk1.trc"], static="subject01_static.trc"),
    "arm26": dict(model="arm26.osim", trials=["arm26_elbow_flex.trc"]),
    "leg39": dict(model="leg39.osim", trials=["leg39_swing_short.trc"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_shared_model_calibrates_and_writes(shared, tmp_path, case):
    spec = CASES[case]
    path = lambda name: shared(case, name) if name else None  # noqa: E731
    result = calibrate(path(spec["model"]), [path(t) for t in spec["trials"]], static=path(spec.get("static")),
                       markers=path(spec.get("markers")), options=CalibrationOptions(frames=10))
    start, final = result.history[0]["mean_error_m"], _on_the_start_frames(result.history[-1])
    assert final < start, f"{case}: calibration made the fit worse ({start * 1e3:.2f} -> {final * 1e3:.2f} mm)"
    written = write_calibration(result, tmp_path)
    osim = next(p for p in written if p.suffix == ".osim")
    reloaded = load_model(osim)
    q = np.array([result.generic.default_q])
    np.testing.assert_allclose(reloaded.marker_positions(q), result.model.marker_positions(q), atol=1e-9)
    summary = json.loads((tmp_path / "calibration.json").read_text())
    assert set(summary["ik"]) == set(result.ik)


def _on_the_start_frames(entry: dict) -> float:
    """The final mean marker distance on the frames the start was measured on (m)."""
    return entry.get("calibration_frames_error_m", entry["mean_error_m"])


LEGACY = {  # OpenSim 2.x / 3.x documents of the corpus that come with trials
    "tracking10dof (3.0)": ("opensim-core/tracking10dof/subject01.osim", ["opensim-core/tracking10dof/marker_trajectories.trc"]),
    "gait2392_walks (2.3)": ("opensim-core/gait2392_walks/subject01_gait2392_scaled.osim",
                             [f"opensim-core/gait2392_walks/MarkerData/walk_free_0{i}.trc" for i in (1, 2)]),
}


@pytest.mark.parametrize("case", sorted(LEGACY))
def test_a_legacy_model_calibrates_into_a_4x_model_opensim_loads(osim, shared, tmp_path, case):
    model_file, trials = LEGACY[case]
    corpus = lambda name: shared("corpus", *name.split("/"))  # noqa: E731
    with pytest.warns(Warning, match="4.x conversion"):
        result = calibrate(corpus(model_file), [corpus(t) for t in trials], options=CalibrationOptions(frames=10))
        written = write_calibration(result, tmp_path)
    assert _on_the_start_frames(result.history[-1]) < result.history[0]["mean_error_m"]
    assert json.loads((tmp_path / "calibration.json").read_text())["health"]["trustworthy"]
    path = next(p for p in written if p.suffix == ".osim")
    theirs = osim.Model(str(path))
    state = theirs.initSystem()
    ours = load_model(path)
    assert ours.version >= 40000
    q = np.array([result.generic.default_q])
    np.testing.assert_allclose(ours.marker_positions(q), result.model.marker_positions(q), atol=1e-9)
    # OpenSim places the written model's markers where the calibration put them (default pose)
    markers = theirs.getMarkerSet()
    theirs_xyz = np.array([[markers.get(m.name).getLocationInGround(state)[i] for i in range(3)] for m in ours.markers])
    np.testing.assert_allclose(theirs_xyz, ours.marker_positions(np.array([ours.default_q]))[0], atol=1e-9)


def test_a_shoulder_on_a_scapulothoracic_joint_calibrates_and_keeps_its_constraint(osim, shared, tmp_path, capsys):
    """abdbonepin (OpenSim 3.0): a ScapulothoracicJoint, whose ellipsoid and winging origin the
    factors scale, and an acromioclavicular PointConstraint, which the written 4.x model keeps."""
    from osimcal import cli

    folder = ("corpus", "opensim-core", "ik")
    out = tmp_path / "out"
    code = cli.main(["calibrate", str(shared(*folder, "subject1_abdbonepin.osim")), str(shared(*folder, "abdbonepin.trc")),
                     "-o", str(out), "-q", "--frames", "10"])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "calibration.json").read_text())
    assert summary["health"]["trustworthy"]
    start, last = summary["iterations"][0]["mean_error_m"], summary["iterations"][-1]
    assert _on_the_start_frames(last) < start
    assert summary["ik"]["abdbonepin"]["mean_marker_distance_m"] < 0.005  # bone pins: 6.4 mm uniformly scaled
    written = out / "subject1_abdbonepin_calibrated.osim"
    assert [c.name for c in load_model(written).point_constraints] == ["AC"]
    theirs = osim.Model(str(written))
    theirs.initSystem()
    assert theirs.getConstraintSet().getSize() == 1 and theirs.getConstraintSet().get(0).getConcreteClassName() == "PointConstraint"
