"""The public writer of an IK result (qa21 #15): `osimcal.write_ik` writes what the CLI's `ik`
writes, a .mot in degrees that reads back to the result's coordinates, and the marker errors."""

from __future__ import annotations

import numpy as np

import osimcal
from osimcal.kinematics.motion import coordinates_from_motion
from osimcal.mocap import read_motion
from tests.conftest import shared_path


def test_write_ik_is_public_and_reads_back(tmp_path):
    case = lambda name: shared_path("gait2392", name)  # noqa: E731
    model = osimcal.load_model(case("gait2392_simbody.osim"), markers=case("gait2392_Scale_MarkerSet.xml"))
    result = osimcal.inverse_kinematics(model, case("subject01_walk1.trc"), start=0.6, end=0.8, quiet=True)
    assert "write_ik" in osimcal.__all__
    written = osimcal.write_ik(model, result, tmp_path / "walk_ik.mot", tmp_path / "errors.sto")
    assert written == [tmp_path / "walk_ik.mot", tmp_path / "errors.sto"]
    motion = read_motion(tmp_path / "walk_ik.mot")
    assert motion.in_degrees and list(motion.columns) == list(model.coordinate_names)
    np.testing.assert_allclose(motion.times, result.times, atol=1e-9)
    np.testing.assert_allclose(coordinates_from_motion(model, motion), result.q, atol=1e-7)
    knee = model.coordinate_index("knee_angle_r")
    np.testing.assert_allclose(motion.values[:, knee], np.degrees(result.q[:, knee]), atol=1e-6)
    errors = read_motion(tmp_path / "errors.sto")
    np.testing.assert_allclose(errors.values[:, errors.columns.index("marker_error_RMS")], result.rms, rtol=1e-6)
