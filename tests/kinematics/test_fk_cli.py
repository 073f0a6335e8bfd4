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
