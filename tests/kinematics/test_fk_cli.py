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
    # the same radians under an OpenSim 4.x header without an inDegrees line (STOFileAdapter's for a
    # table without that metadata): radians, as OpenSim reads it (qa27r R1: read as degrees, 526 mm off)
    text = (tmp_path / "walk_rad.mot").read_text()
    rows = text[text.index("endheader\n") + len("endheader\n"):]
    (tmp_path / "walk_rad_4x.sto").write_text("version=3\nOpenSimVersion=4.6\nDataType=double\nendheader\n" + rows)
    assert main(["fk", str(shared(*LAI)), str(tmp_path / "walk_rad_4x.sto"), "-o", str(tmp_path / "rad4x.trc")]) == 0
    np.testing.assert_allclose(read_trc(tmp_path / "rad4x.trc").positions, read_trc(tmp_path / "rad.trc").positions,
                               atol=1e-9)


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


def test_locked_coordinates_are_held_as_opensim_holds_them(osim, shared, tmp_path, capsys):
    """ThoracoscapularShoulderModel locks the thorax's translations, elbow flexion and pronation. A
    motion that moves every coordinate: OpenSim's Coordinate.setValue refuses the locked ones, so
    its markers stay where the locked values put them; fk holds them too, and says so (it posed
    them, up to 5 m from OpenSim's markers, without a word: qa24 F4)."""
    from osimcal.model import load_model

    path = shared("corpus", "opensim-core", "formats", "ThoracoscapularShoulderModel.osim")
    model = load_model(path)
    locked = [c.name for c in model.coordinates if c.locked]
    assert {"elbow_flexion", "pro_sup"} <= set(locked)
    rng = np.random.default_rng(4)
    lo, hi = np.array([c.range for c in model.coordinates]).T
    q = lo + (hi - lo) * rng.uniform(0.2, 0.8, size=(4, len(model.coordinates)))
    q[:, [model.coordinate_names.index(n) for n in locked]] += 0.3  # away from the locked values
    motion = tmp_path / "all.mot"
    header = f"all\nversion=1\nnRows={len(q)}\nnColumns={q.shape[1] + 1}\ninDegrees=no\nendheader\n"
    rows = "\n".join("\t".join(f"{v:.10f}" for v in (0.01 * k, *row)) for k, row in enumerate(q))
    motion.write_text(header + "time\t" + "\t".join(model.coordinate_names) + "\n" + rows + "\n")
    out = tmp_path / "m.trc"
    assert main(["fk", str(path), str(motion), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "sets locked coordinates" in err and all(n in err for n in locked)
    trc = read_trc(out)
    theirs = osim.Model(str(path))
    state = theirs.initSystem()
    coordinates = theirs.getCoordinateSet()
    for k, row in enumerate(q):
        for i, name in enumerate(model.coordinate_names):
            coordinates.get(name).setValue(state, float(row[i]), False)  # refused for a locked one
        theirs.realizePosition(state)
        where = np.array([[theirs.getMarkerSet().get(n).getLocationInGround(state).get(j) for j in range(3)] for n in trc.names])
        np.testing.assert_allclose(trc.positions[k], where, atol=2e-6)  # the .trc's precision
