"""A motion of another model: `fk` and `convert --motion` with a motion sharing none of the model's
coordinates are bad input (exit 2) naming the motion file and a few coordinates of each, instead of
a motionless output; a motion with some of them keeps its warning and default values."""

from __future__ import annotations

import numpy as np
import pytest

from osimcal.cli import main
from osimcal.kinematics.motion import coordinates_from_motion
from osimcal.mocap import read_motion, write_motion
from osimcal.model import load_model


def test_a_motion_with_none_of_the_model_coordinates_is_refused(shared, tmp_path, capsys):
    arm, walk = shared("arm26", "arm26.osim"), shared("gait2392", "OutputReference", "subject01_walk1_ik.mot")
    runs = {"fk": ["fk", str(arm), str(walk), "-o", str(tmp_path / "fk.trc")],
            "convert": ["convert", str(arm), "-o", str(tmp_path / "arm.glb"), "--motion", str(walk)]}
    for command, argv in runs.items():
        assert main(argv) == 2, command
        err = capsys.readouterr().err
        assert f"{walk} has none of the model's coordinates" in err, command
        assert "r_shoulder_elev, r_elbow_flex" in err and "pelvis_tx, pelvis_ty" in err, command
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_motion_with_some_of_them_keeps_the_defaults_with_a_warning(shared, tmp_path):
    model = load_model(shared("arm26", "arm26.osim"))
    path = tmp_path / "elbow.mot"
    write_motion(path, np.array([0.0, 0.1]), ["r_elbow_flex", "other"], np.array([[30.0, 1.0], [60.0, 2.0]]),
                 in_degrees=True, name="elbow")
    with pytest.warns(Warning, match="lacks coordinates r_shoulder_elev: default values used"):
        q = coordinates_from_motion(model, read_motion(path))
    elbow, shoulder = model.coordinate_names.index("r_elbow_flex"), model.coordinate_names.index("r_shoulder_elev")
    assert np.allclose(q[:, elbow], np.radians([30.0, 60.0]))
    assert np.allclose(q[:, shoulder], model.coordinates[shoulder].default_value)
    assert main(["fk", str(shared("arm26", "arm26.osim")), str(path), "-o", str(tmp_path / "fk.trc")]) == 0
