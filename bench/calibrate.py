"""The whole gait2392 job: osimcal's calibration against OpenSim's Scale + IK, in one process.

OpenSim: ScaleTool with subject01_Setup_Scale.xml (measurement-based factors, marker placement on
the static trial), then InverseKinematicsTool with subject01_Setup_IK.xml on the walk.
osimcal: `calibrate` on the static and walk trials from the generic model, outputs written, then
IK of the walk with the same IK setup. Each runs three times, alternating; prints the fastest wall
times, the ratio, the time of the whole `osimcal calibrate` command as a user runs it (IK of every
trial, every output and the report, which OpenSim's tools do not make), and the walk's mean marker RMS of each (OpenSim placing its own model at each
tool's coordinates is what the test suite checks; here our forward kinematics, equal to
OpenSim's, measures both).
Run: python bench/calibrate.py
"""

from __future__ import annotations

import contextlib
import io
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from _common import quiet_opensim, require_data, silenced_stdout

from osimcal.calibration import calibrate, write_calibration
from osimcal.errors import OsimcalWarning
from osimcal.ik import inverse_kinematics, read_ik_setup
from osimcal.mocap import read_motion
from osimcal.kinematics.motion import coordinates_from_motion
from osimcal.model import load_model

FILES = ["gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml", "subject01_Setup_Scale.xml", "subject01_Setup_IK.xml",
         "subject01_static.trc", "subject01_walk1.trc"]


def opensim_scale_and_ik(osim, folder: Path) -> float:
    start = time.perf_counter()
    with silenced_stdout():
        osim.ScaleTool(str(folder / "subject01_Setup_Scale.xml")).run()
        tool = osim.InverseKinematicsTool(str(folder / "subject01_Setup_IK.xml"))
        tool.set_model_file(str(folder / "subject01_simbody.osim"))
        tool.set_output_motion_file(str(folder / "opensim_walk_ik.mot"))
        tool.set_results_directory(str(folder))
        tool.run()
    return time.perf_counter() - start


def walk_rms(model_path, motion_path, setup) -> float:
    model = load_model(model_path)
    table = read_motion(motion_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        q = coordinates_from_motion(model, table)
    from osimcal.mocap import read_markers

    trial = read_markers(setup.marker_file)
    names = [n for n in setup.tasks.marker_weights if n in model.marker_names and n in trial.names]
    rows = [int(np.argmin(np.abs(trial.times - t))) for t in table.times]
    x = model.marker_positions(q)[:, [model.marker_index(n) for n in names]]
    e = trial.select(names).positions[rows]
    return float(np.mean(np.sqrt(np.nanmean(np.sum((x - e) ** 2, axis=2), axis=1))))


def osimcal_calibrate_and_ik(folder: Path, setup):
    """The whole osimcal job; returns (seconds, seconds in calibrate, result, the walk IK)."""
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        result = calibrate(folder / "gait2392_simbody.osim", [folder / "subject01_walk1.trc"], static=folder / "subject01_static.trc",
                           static_time_range=(1.0, 2.0), markers=folder / "gait2392_Scale_MarkerSet.xml", mass=72.6)
        calibrating = time.perf_counter() - start
        out = folder / "out"
        if out.exists():
            shutil.rmtree(out)
        write_calibration(result, out, mass=72.6)
        ik = inverse_kinematics(result.model, setup.marker_file, setup.tasks.marker_weights, start=0.5, end=2.5,
                                coordinate_tasks=setup.tasks.coordinate_tasks, quiet=True)
    return time.perf_counter() - start, calibrating, result, ik


def osimcal_command(folder: Path) -> float:
    """Seconds of `osimcal calibrate` on the same files, every output and the report included."""
    from osimcal.cli import main as cli  # noqa: PLC0415

    args = ["calibrate", str(folder / "gait2392_simbody.osim"), str(folder / "subject01_walk1.trc"), "--static",
            str(folder / "subject01_static.trc"), "--static-range", "1.0", "2.0", "--markers",
            str(folder / "gait2392_Scale_MarkerSet.xml"), "--mass", "72.6", "-q", "--overwrite", "-o", str(folder / "command")]
    start = time.perf_counter()
    with warnings.catch_warnings(), silenced_stdout(), contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore", OsimcalWarning)
        cli(args)
    return time.perf_counter() - start


def main(repeat: int = 3) -> None:
    osim = quiet_opensim()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name in FILES:
            shutil.copy(require_data("gait2392", name), folder / name)
        setup = read_ik_setup(folder / "subject01_Setup_IK.xml")
        # Alternating runs, the fastest of each kept: this 2-core machine's timings vary by ~30 %.
        theirs, ours, calibrating, command = [], [], [], []
        for _ in range(repeat):
            theirs.append(opensim_scale_and_ik(osim, folder))
            total, cal, result, ik = osimcal_calibrate_and_ik(folder, setup)
            ours.append(total)
            calibrating.append(cal)
            command.append(osimcal_command(folder))
        theirs_rms = walk_rms(folder / "subject01_simbody.osim", folder / "opensim_walk_ik.mot", setup)
        ours_rms = float(np.mean(ik.rms))
    print(f"gait2392 subject01: generic model -> fitted model -> IK of the walk (0.5-2.5 s); fastest of {repeat} runs each")
    print(f"  OpenSim Scale + IK : {min(theirs):6.2f} s (slowest {max(theirs):.2f}), walk marker RMS {1000 * theirs_rms:.2f} mm")
    print(f"  osimcal calibrate  : {min(ours):6.2f} s (slowest {max(ours):.2f}; calibration {min(calibrating):.2f} s,"
          f" {len(result.history) - 1} iterations + polish), walk marker RMS {1000 * ours_rms:.2f} mm")
    print(f"  time ratio osimcal / OpenSim: {min(ours) / min(theirs):.2f}; error ratio: {ours_rms / theirs_rms:.2f}")
    print(f"  the whole osimcal calibrate command (IK of both trials, all outputs, the report): {min(command):.2f} s,"
          f" {min(command) / min(theirs):.2f} x OpenSim's Scale + IK")


if __name__ == "__main__":
    main()
