import numpy as np
import pytest

import osimcal.mocap as mocap
from osimcal.errors import MocapFormatError


def test_public_names_are_exported():
    for name in ["MarkerTrajectories", "read_markers", "read_trc", "write_trc", "read_c3d", "MotionTable",
                 "read_motion", "write_motion", "lowpass", "fill_gaps", "match_markers", "lab_rotation",
                 "convert_trial"]:
        assert name in mocap.__all__ and callable(getattr(mocap, name))


def test_read_markers_dispatches_on_suffix_and_rotates(shared, tmp_path):
    trc = mocap.read_markers(shared("gait2392", "subject01_walk1.trc"))
    assert trc.n_markers == 41 and trc.metadata["units"] == "mm"
    c3d = mocap.read_markers(shared("c3d", "ChgtDirection04.c3d"), rotate="zup")
    raw = mocap.read_c3d(shared("c3d", "ChgtDirection04.c3d"))
    np.testing.assert_array_equal(c3d.positions[..., 1], raw.positions[..., 2])
    np.testing.assert_array_equal(c3d.positions[..., 2], -raw.positions[..., 1])
    upper = tmp_path / "TRIAL.TRC"
    upper.write_bytes(shared("arm26", "arm26_elbow_flex.trc").read_bytes())
    assert mocap.read_markers(upper).n_markers == 3


def test_read_markers_unknown_suffix(tmp_path):
    with pytest.raises(MocapFormatError, match=r"unknown marker file type '.csv' \(supported: .trc, .c3d\)") as info:
        mocap.read_markers(tmp_path / "trial.csv")
    assert str(info.value).startswith(str(tmp_path / "trial.csv"))


def test_read_markers_strips_trc_prefixes(tmp_path):
    from .helpers import trc_text

    path = tmp_path / "nexus.trc"
    path.write_text(trc_text(["Sub:LASI", "Sub:RASI"], ["1\t0\t1\t2\t3\t4\t5\t6"]))
    t = mocap.read_markers(path)
    assert t.names == ("LASI", "RASI") and t.metadata["prefixes"] == ["Sub"]
    assert mocap.read_markers(path, strip_prefix=False).names == ("Sub:LASI", "Sub:RASI")
