"""The calibrated model's document (osimcal.calibration.output): OpenSim's scaling rules, then the
markers where the calibration put them."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from osimcal.calibration.geometry import scaled_model
from osimcal.calibration.output import calibrated_document_model
from osimcal.model import load_model
from osimcal.model.write import write_model
from tests.builders import constant, linear, random_poses, two_body_model
from tests.scaling.helpers import opensim_fk_error


def test_a_marker_on_an_offset_frame_of_a_rotated_offset_frame_is_written_where_the_calibration_put_it(tmp_path, osim):
    """Per-axis factors: OpenSim scales each offset frame's translation in its parent frame's axes,
    the calibration's kinematics the frame's composed pose in the body's. The marker on
    b1/extra/extra2 (both frames rotated) is written relative to the frame OpenSim's rules give, so
    the written model's markers are the calibration's (to 1e-12 m), in any pose, and OpenSim reads
    the written file so (1e-9 m; it was 6.9 mm off and refused by the write's own check)."""
    path = tmp_path / "two.osim"
    path.write_text(two_body_model("PinJoint"))
    generic = load_model(path)
    k = np.array([[1.1, 0.9, 1.2], [0.95, 1.05, 1.15]])
    d = np.random.default_rng(2).normal(0.0, 0.01, (len(generic.markers), 3))
    calibrated = scaled_model(generic, k, d)
    written = calibrated_document_model(SimpleNamespace(generic=generic, factors=k, model=calibrated))
    q = random_poses(generic, 5, seed=2)
    np.testing.assert_allclose(written.marker_positions(q), calibrated.marker_positions(q), rtol=0, atol=1e-12)
    write_model(written, tmp_path / "written.osim")
    assert opensim_fk_error(osim, tmp_path / "written.osim", written) < 1e-9


def _joint_on_nested_rotated_frames() -> str:
    """`two_body_model` whose joint j2 has its parent frame on b1/extra/extra2 (both rotated) and
    its child frame on b2/turned/inner (both rotated); its translation axes are the frame's (an
    oblique translation axis is scaled by axis . s, which is not 1 for s = 1, in OpenSim too), at 0
    in the default pose."""
    axes = [("k", (0.2, 0.1, 1.0), linear()), ("", (1.0, 0.0, 0.0), constant(0.1)), ("", (0.0, 1.0, 0.0), constant(0.2)),
            ("k", (1.0, 0.0, 0.0), linear(0.05, 0.0)), ("", (0.0, 1.0, 0.0), constant(0.0)), ("", (0.0, 0.0, 1.0), constant(0.0))]
    text = two_body_model("PinJoint", b2_axes=axes).replace("<socket_parent_frame>b1_distal</socket_parent_frame>",
                                              "<socket_parent_frame>/bodyset/b1/extra/extra2</socket_parent_frame>")
    text = text.replace("<socket_child_frame>b2_proximal</socket_child_frame>",
                        "<socket_child_frame>/bodyset/b2/turned/inner</socket_child_frame>")
    nested = ('<components><PhysicalOffsetFrame name="turned"><socket_parent>..</socket_parent><translation>0.02 0.15 -0.03'
              '</translation><orientation>0.5 -0.2 0.3</orientation><components><PhysicalOffsetFrame name="inner">'
              '<socket_parent>..</socket_parent><translation>0.04 0.05 0.06</translation><orientation>-0.4 0.6 0.1'
              '</orientation></PhysicalOffsetFrame></components></PhysicalOffsetFrame></components>')
    return text.replace('<inertia>0.05 0.01 0.05 0 0 0</inertia></Body>', f"<inertia>0.05 0.01 0.05 0 0 0</inertia>{nested}</Body>")


def test_a_joint_on_offset_frames_of_rotated_offset_frames_scales_as_in_opensim(tmp_path, osim):
    """Per-axis factors on a joint whose parent and child frames are offset frames of rotated
    offset frames: OpenSim 4.6's Model.scale scales each frame's translation in its parent frame's
    axes. The calibration's kinematics (scaled_model, linear_geometry, segment_lengths) match the
    model OpenSim scales (1e-9 m; body origins 13 mm off before), and the calibrated model is written (the
    write's own check refused it) with OpenSim's FK of the file equal to the calibration's."""
    from osimcal.calibration.geometry import linear_geometry, segment_length_jacobian, segment_lengths
    from osimcal.scaling.rules import scale_model
    from tests.scaling.helpers import opensim_scale

    path = tmp_path / "nested.osim"
    path.write_text(_joint_on_nested_rotated_frames())
    generic = load_model(path)
    k = np.array([[1.1, 0.9, 1.2], [0.95, 1.05, 1.15]])
    theirs = load_model(opensim_scale(osim, path, None, {"b1": k[0], "b2": k[1]}, tmp_path / "by_opensim.osim"))
    q = random_poses(generic, 6, seed=3)
    ours = scale_model(generic, {"b1": k[0], "b2": k[1]})
    calibrated = scaled_model(generic, k)
    for model in (ours, calibrated):
        np.testing.assert_allclose(model.body_transforms(q), theirs.body_transforms(q), rtol=0, atol=1e-9)
        np.testing.assert_allclose(model.marker_positions(q), theirs.marker_positions(q), rtol=0, atol=1e-9)
    d = np.random.default_rng(4).normal(0.0, 0.01, (len(generic.markers), 3))
    moved = scaled_model(generic, k, d)
    np.testing.assert_allclose(linear_geometry(generic, q).positions(k, d), moved.marker_positions(q), rtol=0, atol=1e-12)
    X = theirs.body_transforms(theirs.default_q[None])[0]  # b1 -> b2: proximal joint centre to distal, in b1
    distal = X[0, :3, :3].T @ (X[1, :3, :3] @ theirs.joints[1].X_B_M[:3, 3] + X[1, :3, 3] - X[0, :3, 3])
    true = np.linalg.norm(distal - theirs.joints[0].X_B_M[:3, 3])
    assert segment_lengths(generic, k)["b1->b2"] == pytest.approx(true, abs=1e-12)
    names, J = segment_length_jacobian(generic, k)
    step = np.zeros_like(k)
    step[0, 1] = 1e-6
    numeric = (segment_lengths(generic, k + step)["b1->b2"] - segment_lengths(generic, k - step)["b1->b2"]) / 2e-6
    assert J[names.index("b1->b2"), 0, 1] == pytest.approx(numeric, abs=1e-8)
    written = calibrated_document_model(SimpleNamespace(generic=generic, factors=k, model=moved))
    np.testing.assert_allclose(written.marker_positions(q), moved.marker_positions(q), rtol=0, atol=1e-12)
    write_model(written, tmp_path / "written.osim")
    assert opensim_fk_error(osim, tmp_path / "written.osim", moved) < 1e-9


def test_a_python_api_run_records_its_inputs_as_the_cli_does(shared, tmp_path):
    """`calibrate(model, paths...)` then `write_calibration(result, folder)`: calibration.json names the
    files, height and mass it ran on, setup_calibrate.xml reruns it, and the mass scales the
    written model (the API's folder is a CLI folder: once its inputs were lost, qa24 F5)."""
    import json
    import warnings

    from osimcal.calibration import CalibrationOptions, calibrate, read_setup, write_calibration

    case = lambda name: shared("gait2392", name)  # noqa: E731
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_model(case("gait2392_simbody.osim"), markers=case("gait2392_Scale_MarkerSet.xml"))  # as in the README
        result = calibrate(model, [case("subject01_walk1.trc")], static=case("subject01_static.trc"), height=1.80, mass=72.6,
                           options=CalibrationOptions(frames=6, polish_frames=10, holdout=False, max_iterations=1))
        write_calibration(result, tmp_path / "api")
    inputs = json.loads((tmp_path / "api" / "calibration.json").read_text())["inputs"]
    assert inputs["height_m"] == 1.80 and inputs["mass_kg"] == 72.6 and inputs["options"]["frames"] == 6
    assert inputs["trial_files"] == [str(case("subject01_walk1.trc"))] and inputs["static_file"] == str(case("subject01_static.trc"))
    setup = read_setup(tmp_path / "api" / "setup_calibrate.xml")
    assert setup.trial_files == (case("subject01_walk1.trc").resolve(),) and setup.height == 1.80 and setup.mass == 72.6
    assert setup.marker_set_file == case("gait2392_Scale_MarkerSet.xml").resolve()
    written = load_model(next((tmp_path / "api").glob("*_calibrated.osim")))
    assert sum(b.mass for b in written.bodies) == pytest.approx(72.6, rel=1e-9)


def test_write_calibration_says_why_it_writes_no_setup(shared, tmp_path):
    """qa27 F14: a result calibrated on {name: MarkerTrajectories} writes no setup_calibrate.xml
    (there is no trial file to rerun); write_calibration said nothing. It warns, naming why; a run
    on trial files writes the setup and no such warning (arm26, 8 frames)."""
    import warnings

    from osimcal.calibration import CalibrationOptions, calibrate, write_calibration
    from osimcal.errors import OsimcalWarning
    from osimcal.mocap import read_markers

    model, trial = shared("arm26", "arm26.osim"), shared("arm26", "arm26_elbow_flex.trc")
    options = CalibrationOptions(frames=8, polish_frames=10, holdout=False, max_iterations=1)
    for trials, folder in (({"elbow": read_markers(trial)}, tmp_path / "dict"), ([trial], tmp_path / "files")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = calibrate(model, trials, options=options)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", OsimcalWarning)
            written = write_calibration(result, folder)
        told = [str(w.message) for w in caught if "setup_calibrate.xml" in str(w.message)]
        if folder.name == "dict":
            assert told == [f"{folder}: no setup_calibrate.xml written: the trials were given as MarkerTrajectories or named "
                            "in a dict, not as a list of trial files, so there is no trial file a rerun (osimcal calibrate "
                            "--setup) could read; calibration.json records the run"], told
            assert not (folder / "setup_calibrate.xml").exists() and (folder / "calibration.json") in written
        else:
            assert told == [] and (folder / "setup_calibrate.xml") in written
