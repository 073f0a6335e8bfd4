"""End to end: our scaled, marker-placed gait2392 and our IK .mot through OpenSim's inverse
dynamics tool (the downstream step users run on osimcal's outputs), against OpenSim's own
Scale + IK outputs through the same tool."""

from __future__ import annotations

import warnings

import numpy as np

from osimcal.cli import main
from osimcal.errors import OsimcalWarning
from osimcal.mocap import read_motion
from osimcal.scaling import run_scale_setup


def _inverse_dynamics(osim, model, motion, folder, name):
    tool = osim.InverseDynamicsTool()
    tool.setModelFileName(str(model))
    tool.setCoordinatesFileName(str(motion))
    tool.setLowpassCutoffFrequency(6.0)
    tool.setStartTime(0.5)
    tool.setEndTime(2.5)
    excluded = osim.ArrayStr()
    excluded.append("Muscles")  # no activations: joint moments from the motion alone
    tool.setExcludedForces(excluded)
    tool.setResultsDir(str(folder))
    tool.setOutputGenForceFileName(name)
    assert tool.run()
    return read_motion(folder / name)


def test_opensim_inverse_dynamics_runs_on_our_model_and_motion(osim, shared, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        run = run_scale_setup(shared("gait2392", "subject01_Setup_Scale.xml"), output_dir=tmp_path)
    placed = max((p for p in run.written if str(p).endswith(".osim")), key=lambda p: p.stat().st_mtime)
    mot = tmp_path / "walk_ik.mot"
    assert main(["-q", "ik", str(placed), "--setup", str(shared("gait2392", "subject01_Setup_IK.xml")), "-o", str(mot)]) == 0
    ours = _inverse_dynamics(osim, placed, mot, tmp_path, "ours.sto")
    theirs = _inverse_dynamics(osim, shared("gait2392", "OutputReference", "subject01_simbody.osim"),
                               shared("gait2392", "OutputReference", "subject01_walk1_ik.mot"), tmp_path, "theirs.sto")
    assert ours.n_rows > 100 and np.isfinite(ours.values).all()
    assert ours.columns == theirs.columns
    n = min(ours.n_rows, theirs.n_rows)
    for column in ("knee_angle_r_moment", "hip_flexion_r_moment", "ankle_angle_l_moment"):
        a, b = ours.column(column)[:n], theirs.column(column)[:n]
        assert np.corrcoef(a, b)[0, 1] > 0.95, column
        assert 0.7 < np.abs(a).max() / np.abs(b).max() < 1.4, column
