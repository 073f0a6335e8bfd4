"""The calibrated model's document (osimcal.calibration.output): OpenSim's scaling rules, then the
markers where the calibration put them."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from osimcal.calibration.geometry import scaled_model
from osimcal.calibration.output import calibrated_document_model
from osimcal.model import load_model
from osimcal.model.write import write_model
from tests.builders import random_poses, two_body_model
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
