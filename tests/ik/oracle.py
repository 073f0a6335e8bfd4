"""OpenSim's own IK tool and marker placement, for comparing IK results frame by frame."""

from __future__ import annotations

import numpy as np

from osimcal.mocap import read_markers, read_motion
from tests.builders import OpenSimOracle


def run_opensim_ik(osim, setup, model_path, out_dir, time_range=None):
    """Run OpenSim's InverseKinematicsTool on a setup with the model overridden; the .mot path."""
    tool = osim.InverseKinematicsTool(str(setup.path))
    tool.set_model_file(str(model_path))
    tool.set_marker_file(str(setup.marker_file))
    out = out_dir / "opensim_ik.mot"
    tool.set_output_motion_file(str(out))
    tool.set_results_directory(str(out_dir))
    if time_range is not None:
        tool.set_time_range(0, float(time_range[0]))
        tool.set_time_range(1, float(time_range[1]))
    tool.run()
    return out


def weighted_rms_by_opensim(osim, model_path, motion_path, trial_path, weights):
    """Per-frame weighted marker RMS (m), OpenSim placing its model at the .mot coordinates."""
    oracle = OpenSimOracle(osim, model_path)
    table = read_motion(motion_path)
    trial = read_markers(trial_path)
    names = [n for n in weights if n in oracle.marker_names and n in trial.names]
    w = np.array([weights[n] for n in names])
    coords = oracle.coordinate_names
    columns = [c.split("/")[-2] if c.startswith("/") else c for c in table.columns]
    rotational = {c.getName(): int(c.getMotionType()) == 1 for c in oracle.coordinates}
    rms = []
    for k, t in enumerate(table.times):
        q = {}
        for name in coords:
            v = table.values[k, columns.index(name)]
            q[name] = np.radians(v) if (table.in_degrees and rotational[name]) else v
        oracle.pose(q)
        model_x = oracle.marker_positions(names)
        frame = int(np.argmin(np.abs(trial.times - t)))
        data = trial.select(names).positions[frame]
        ok = ~np.isnan(data[:, 0])
        e2 = ((model_x - data) ** 2).sum(axis=1)
        rms.append(np.sqrt((w[ok] * e2[ok]).sum() / w[ok].sum()))
    return table.times, np.array(rms)
