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
