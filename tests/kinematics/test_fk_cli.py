"""`osimcal fk`: marker trajectories of a motion, checked against OpenSim placing its model."""

from __future__ import annotations

import numpy as np

from osimcal.cli import main
from osimcal.mocap import read_motion, read_trc
from tests.builders import OpenSimOracle


def test_fk_writes_the_markers_opensim_computes(osim, shared, tmp_path, capsys):
    model_path = shared("gait2392", "gait2392_simbody.osim")
    markers = shared("gait2392", "gait2392_Scale_MarkerSet.xml")
    motion = shared("gait2392", "OutputReference", "subject01_walk1_ik.mot")
    out = tmp_path / "markers.trc"
    assert main(["fk", str(model_path), str(motion), "--markers", str(markers), "-o", str(out)]) == 0
    trc = read_trc(out)
    table = read_motion(motion)
    assert trc.n_frames == table.n_rows and trc.n_markers == 39
    assert abs(trc.rate - 60.0) < 0.5
    oracle = OpenSimOracle(osim, model_path, markers)
    coordinate_columns = [c for c in table.columns if c in oracle.coordinate_names]
    rotational = {c.getName(): int(c.getMotionType()) == 1 for c in oracle.coordinates}
    for k in (0, 50, 120):
        q = {c: (np.radians(table.column(c)[k]) if rotational[c] else table.column(c)[k]) for c in coordinate_columns}
        oracle.pose(q)
        np.testing.assert_allclose(trc.positions[k], oracle.marker_positions(list(trc.names)), atol=1e-6)  # file precision


def test_fk_without_markers_is_an_error(shared, tmp_path, capsys):
    code = main(["fk", str(shared("gait2392", "gait2392_simbody.osim")), str(shared("gait2392", "OutputReference", "subject01_walk1_ik.mot")),
                 "-o", str(tmp_path / "x.trc")])
    assert code == 2 and "no markers" in capsys.readouterr().err
    assert not (tmp_path / "x.trc").exists()


LAI = ("corpus", "opencap", "LaiArnoldModified2017_contacts.osim")
WALK = ("corpus", "opencap", "walking1_videoAndMocap.mot")


def _column_line(text: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), start=1) if line.startswith("time"))


def test_a_coordinate_with_two_columns_is_bad_input(shared, tmp_path, capsys):
    """knee_angle_l's column renamed knee_angle_r (or to its /jointset/.../value form): refused naming the
    file, the column line and both columns (1-based, time 1), not posed from the first with the left knee
    held at its default; nothing written."""
    text = shared(*WALK).read_text()
    names = text.splitlines()[_column_line(text) - 1].split("\t")
    first, second = names.index("knee_angle_r") + 1, names.index("knee_angle_l") + 1
    for twin in ("knee_angle_r", "/jointset/knee_l/knee_angle_r/value"):
        motion = tmp_path / "walk_dup.mot"
        motion.write_text(text.replace("\tknee_angle_l\t", f"\t{twin}\t", 1))
        out = tmp_path / "dup.trc"
        assert main(["fk", str(shared(*LAI)), str(motion), "-o", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"walk_dup.mot:{_column_line(text)}: coordinate 'knee_angle_r' has two columns" in err
        assert f"(columns {first} and {second}, time being 1)" in err and not out.exists()


def test_opensim_keeps_both_twin_columns_and_uses_the_first(osim, shared, tmp_path):
    """What the refusal above departs from: OpenSim 4.6 reads the twin columns and finds the first."""
    text = shared(*WALK).read_text()
    motion = tmp_path / "walk_dup.mot"
    motion.write_text(text.replace("\tknee_angle_l\t", "\tknee_angle_r\t", 1))
    table = osim.TimeSeriesTable(str(motion))
    labels = list(table.getColumnLabels())
    assert labels.count("knee_angle_r") == 2 and table.getColumnIndex("knee_angle_r") == labels.index("knee_angle_r")


def test_degrees_labelled_radians_are_refused_not_posed_km_away(shared, tmp_path, capsys):
    """walking1 (degrees) with inDegrees=no: refused naming the file and a coordinate far outside its
    range, with the inDegrees hint; nothing written. The same motion in radians, labelled so, poses."""
    text = shared(*WALK).read_text()
    assert "inDegrees=yes" in text
    motion = tmp_path / "walk_mislabel.mot"
    motion.write_text(text.replace("inDegrees=yes", "inDegrees=no"))
    out = tmp_path / "mis.trc"
    assert main(["fk", str(shared(*LAI)), str(motion), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "walk_mislabel.mot: coordinate '" in err and "far outside its range" in err
    assert "Write inDegrees=yes in the header" in err and not out.exists()
    from osimcal.mocap import write_motion
    from osimcal.model import load_model
    table, model = read_motion(shared(*WALK)), load_model(shared(*LAI))
    rotational = [model.coordinates[model.coordinate_names.index(c)].motion_type == "rotational"
                  if c in model.coordinate_names else False for c in table.columns]
    radians = np.where(rotational, np.radians(table.values), table.values)
    write_motion(tmp_path / "walk_rad.mot", table.times, table.columns, radians, in_degrees=False)
    assert main(["fk", str(shared(*LAI)), str(tmp_path / "walk_rad.mot"), "-o", str(tmp_path / "rad.trc")]) == 0
    np.testing.assert_allclose(read_trc(tmp_path / "rad.trc").positions[:, :5],
                               _fk_positions(shared(*LAI), shared(*WALK), tmp_path)[:, :5], atol=1e-6)


def _fk_positions(model, motion, tmp_path):
    assert main(["fk", str(model), str(motion), "-o", str(tmp_path / "deg.trc")]) == 0
    return read_trc(tmp_path / "deg.trc").positions


def test_a_coordinate_spanning_a_turn_may_reach_two_turns_not_more(tmp_path):
    """The shipped model's pelvis_rotation spans [-pi, pi]: 3 pi rad (a subject turning round) is taken,
    5 pi rad (beyond 4 pi) is no angle and is refused naming it."""
    import pytest

    from osimcal.errors import MocapFormatError
    from osimcal.kinematics.motion import coordinates_from_motion
    from osimcal.mocap.motion import MotionTable
    from osimcal.model import load_model
    from tests.conftest import REPO

    model = load_model(REPO / "models" / "osim" / "wholebody.osim")

    def table(turn):
        return MotionTable(np.array([0.0, 0.01]), ("pelvis_rotation",), np.array([[0.0], [turn]]), False, source="turn.mot")
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        q = coordinates_from_motion(model, table(3 * np.pi))
        assert q[1, model.coordinate_names.index("pelvis_rotation")] == pytest.approx(3 * np.pi)
        with pytest.raises(MocapFormatError, match=r"turn.mot: coordinate 'pelvis_rotation' reaches 15.71 rad .* at 0.01 s"):
            coordinates_from_motion(model, table(5 * np.pi))
