import warnings

import numpy as np
import pytest

from osimcal.errors import ConfigError, OsimcalWarning
from osimcal.mocap import read_markers
from osimcal.mocap.trajectories import MarkerTrajectories, check_vertical, lab_rotation, strip_subject_prefix


def _traj(n=5, names=("A", "B", "C")):
    pos = np.arange(n * len(names) * 3, dtype=float).reshape(n, len(names), 3)
    return MarkerTrajectories(np.arange(n) / 10.0, names, pos, 10.0, "trial.trc", {"first_frame": 1})


def test_arrays_are_read_only_and_validated():
    t = _traj()
    with pytest.raises(ValueError):
        t.positions[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        t.times[0] = 1.0
    with pytest.raises(ValueError, match="shape"):
        MarkerTrajectories(np.zeros(3), ("A",), np.zeros((3, 2, 3)), 10.0)
    with pytest.raises(ValueError, match="duplicate marker names: A"):
        MarkerTrajectories(np.zeros(2), ("A", "A"), np.zeros((2, 2, 3)), 10.0)
    with pytest.raises(ValueError, match="rate"):
        MarkerTrajectories(np.zeros(2), ("A",), np.zeros((2, 1, 3)), 0.0)
    assert (t.n_frames, t.n_markers) == (5, 3)


def test_index_select_keep_order_and_values():
    t = _traj()
    assert t.index("C") == 2
    with pytest.raises(KeyError, match="trial.trc: no marker 'Z'"):
        t.index("Z")
    s = t.select(["C", "A"])
    assert s.names == ("C", "A")
    np.testing.assert_array_equal(s.positions[:, 0], t.positions[:, 2])
    np.testing.assert_array_equal(s.positions[:, 1], t.positions[:, 0])


def test_between_is_inclusive_and_errors_name_the_range():
    t = _traj(n=11)
    w = t.between(0.2, 0.5)
    np.testing.assert_allclose(w.times, [0.2, 0.3, 0.4, 0.5])
    assert w.metadata["first_frame"] == 3
    with pytest.raises(ConfigError, match=r"trial.trc: no frame in the time range 2-3 s \(the trial spans 0-1 s\)"):
        t.between(2, 3)
    with pytest.raises(ConfigError, match=r"^start 0.5 is after end 0.2: the time range is reversed$"):
        t.between(0.5, 0.2)  # the frames exist: the range is reversed, not outside the trial


def test_rotated_zup_maps_x_y_z_to_x_z_minus_y_and_records_it():
    t = MarkerTrajectories([0.0], ("A",), [[[1.0, 2.0, 3.0]]], 100.0)
    r = t.rotated(lab_rotation("zup"))
    np.testing.assert_array_equal(r.positions[0, 0], [1.0, 3.0, -2.0])
    assert r.metadata["lab_rotation"] == [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    back = r.rotated(lab_rotation("zup").T)
    np.testing.assert_allclose(back.positions, t.positions)
    np.testing.assert_allclose(back.metadata["lab_rotation"], np.eye(3), atol=1e-15)


def test_lab_rotation_specs():
    zup = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=float)
    np.testing.assert_array_equal(lab_rotation("zup"), zup)
    np.testing.assert_array_equal(lab_rotation("Z"), zup)
    for spec in ("none", "yup", None):
        np.testing.assert_array_equal(lab_rotation(spec), np.eye(3))
    np.testing.assert_array_equal(lab_rotation("0,-1,0, 1,0,0, 0,0,1"), [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    with pytest.raises(ConfigError, match="not a proper rotation"):
        lab_rotation("1,0,0,0,1,0,0,0,-1")  # a reflection, det -1
    with pytest.raises(ConfigError, match="not a proper rotation"):
        lab_rotation("2,0,0,0,1,0,0,0,1")
    with pytest.raises(ConfigError, match="9 numbers, got 4"):
        lab_rotation("1,0,0,1")
    with pytest.raises(ConfigError, match="'sideways'"):
        lab_rotation("sideways")


def test_strip_subject_prefix():
    assert strip_subject_prefix("Subject01:LASI") == ("LASI", "Subject01")
    assert strip_subject_prefix("LASI") == ("LASI", "")


def test_check_vertical_silent_on_y_up_gait(shared):
    walk = read_markers(shared("gait2392", "subject01_walk1.trc"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_vertical(walk, 1.80) == []
        # leg39 has its lab origin at mid-height (markers from -1.07 to +0.68 m): still fine
        assert check_vertical(read_markers(shared("leg39", "leg39_swing_short.trc")), 1.80) == []


def test_check_vertical_flags_z_up_upside_down_and_units(shared):
    walk = read_markers(shared("gait2392", "subject01_walk1.trc"))
    in_zup_lab = walk.rotated(lab_rotation("zup").T)  # what a Z-up lab would have recorded
    with pytest.warns(OsimcalWarning, match="Z looks vertical"):
        check_vertical(in_zup_lab, 1.80)
    with pytest.warns(OsimcalWarning, match="upside down"):
        check_vertical(walk.rotated(np.diag([1.0, -1.0, -1.0])), 1.80)
    in_mm_as_m = MarkerTrajectories(walk.times, walk.names, walk.positions * 1000, walk.rate)
    with pytest.warns(OsimcalWarning, match="wrong units"):
        check_vertical(in_mm_as_m, 1.80)


def test_check_vertical_on_real_c3d(shared):
    c3d = shared("c3d", "ChgtDirection04.c3d")
    with pytest.warns(OsimcalWarning, match="Z looks vertical"):
        check_vertical(read_markers(c3d), 1.78)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_vertical(read_markers(c3d, rotate="zup"), 1.78) == []


def test_rotation_matrix_numbers_separated_by_commas_or_spaces():
    zup = lab_rotation("zup")
    for spec in ("1,0,0,0,0,1,0,-1,0", "1 0 0 0 0 1 0 -1 0", " 1, 0, 0,  0 0 1 ; 0 -1 0 "):
        np.testing.assert_array_equal(lab_rotation(spec), zup)
    with pytest.raises(ConfigError, match="commas or spaces"):
        lab_rotation("1 0 0 x 0 1 0 -1 0")
    with pytest.raises(ConfigError, match="9 numbers, got 8"):
        lab_rotation("1 0 0 0 0 1 0 -1")


def test_a_person_and_a_box_walking_along_x_in_a_z_up_lab(shared):
    """Vicon.c3d (Daphnee: and boite:, Z up) spreads more along X, the walking direction, than
    along the vertical: the floor at Z = 0 names Z; with --rotate zup nothing is said (qa21 1)."""
    path = shared("corpus", "c3d-vendors", "Vicon.c3d")
    with pytest.warns(OsimcalWarning):
        raw = read_markers(path)
    [message] = check_vertical(raw, 1.75)
    assert "Z looks vertical" in message and message.endswith("use --rotate zup")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rotated = read_markers(path, rotate="zup")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_vertical(rotated, 1.75) == []


def test_a_rotation_given_is_not_advised_again(shared):
    """A Y-up trial given --rotate zup: the advice is to drop it (qa21 8); an X-up lab's advice is
    its matrix, which then passes."""
    walk = read_markers(shared("gait2392", "subject01_walk1.trc"), rotate="zup")
    with pytest.warns(OsimcalWarning, match=r"the data were already Y up before --rotate zup: drop it$"):
        check_vertical(walk, 1.80)
    walk = read_markers(shared("gait2392", "subject01_walk1.trc"))
    recorded = walk.positions @ np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]).T  # lab X = model Y
    x_up = MarkerTrajectories(walk.times, walk.names, recorded, walk.rate)
    with pytest.warns(OsimcalWarning, match=r"X looks vertical.*: use --rotate (\S+)$") as info:
        check_vertical(x_up, 1.80)
    spec = str(info[0].message).rsplit(" ", 1)[1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_vertical(x_up.rotated(lab_rotation(spec)), 1.80) == []


def test_a_matrix_with_a_nan_is_refused_before_numpy_sees_it():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "invalid value encountered in det" leaked first (qa21 16)
        with pytest.raises(ConfigError, match="not finite"):
            lab_rotation("nan,0,0,0,1,0,0,0,1")
