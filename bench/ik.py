"""IK speed and accuracy: osimcal against OpenSim's InverseKinematicsTool in one process.

gait2392 walk1 with OpenSim's scaled model and subject01_Setup_IK.xml (and arm26, leg39): both
tools solve the same trial; prints frames/s, the ratio, the mean marker RMS of each, and how
our cost per frame changes when the trial is tiled 1x, 3x and 10x. Then the shipped whole-body
model, calibrated by osimcal on the seed lab's SideStep .c3d (not timed), and both tools' IK of
that trial (40 markers, weight 1, OpenSim's default accuracy).
Run: python bench/ik.py
"""

from __future__ import annotations

import dataclasses
import tempfile
import warnings
from pathlib import Path

import numpy as np
from _common import REPO, best_of, quiet_opensim, report, require_data, silenced_stdout

from osimcal.errors import OsimcalWarning
from osimcal.ik import inverse_kinematics, read_ik_setup
from osimcal.mocap import read_markers, read_motion
from osimcal.model import load_model

CASES = [
    ("gait2392", "OutputReference/subject01_simbody.osim", "subject01_Setup_IK.xml"),
    ("arm26", "arm26.osim", "arm26_Setup_InverseKinematics.xml"),
    ("leg39", "leg39.osim", "leg39_swing_short_IK_Setup.xml"),
]


def opensim_ik(osim, setup, model_path, out_dir):
    tool = osim.InverseKinematicsTool(str(setup.path))
    tool.set_model_file(str(model_path))
    tool.set_marker_file(str(setup.marker_file))
    tool.set_output_motion_file(str(Path(out_dir) / "os.mot"))
    tool.set_results_directory(str(out_dir))
    tool.run()
    return read_motion(Path(out_dir) / "os.mot")


def main() -> None:
    osim = quiet_opensim()
    warnings.simplefilter("ignore", OsimcalWarning)
    for case, model_name, setup_name in CASES:
        setup = read_ik_setup(require_data(case, setup_name))
        model_path = require_data(case, model_name)
        model = load_model(model_path)
        trial = read_markers(setup.marker_file)
        start, end = setup.time_range or (None, None)
        run = lambda t=trial: inverse_kinematics(model, t, setup.tasks.marker_weights, start=start, end=end,  # noqa: E731
                                                 coordinate_tasks=setup.tasks.coordinate_tasks)
        ours_t, result = best_of(run)
        with tempfile.TemporaryDirectory() as tmp, silenced_stdout():
            theirs_t, table = best_of(lambda: opensim_ik(osim, setup, model_path, tmp))
        n = len(result.times)
        print(f"\n{case}: {n} frames, {len(result.marker_names)} markers; osimcal mean marker RMS {1000 * np.nanmean(result.rms):.3f} mm "
              f"(OpenSim's result: {table.n_rows} frames)")
        report("IK (whole tool run)", n, ours_t, theirs_t)
        if case == "gait2392":
            window = trial.between(start, end)
            per_frame = []
            for tiles in (1, 3, 10):
                pos = np.concatenate([window.positions] * tiles)
                tiled = dataclasses.replace(window, positions=pos, times=np.arange(pos.shape[0]) / window.rate)
                t, _ = best_of(lambda tt=tiled: inverse_kinematics(model, tt, setup.tasks.marker_weights,
                                                                   coordinate_tasks=setup.tasks.coordinate_tasks), repeats=2)
                per_frame.append(t / pos.shape[0])
                print(f"  tiled {tiles:2d}x: {pos.shape[0]:5d} frames, {1e3 * t / pos.shape[0]:.3f} ms/frame "
                      f"({pos.shape[0] / t:.0f} frames/s; OpenSim ~{theirs_t / n * 1e3:.2f} ms/frame)")
            print(f"  cost per frame 10x / 1x: {per_frame[-1] / per_frame[0]:.2f}")

    wholebody_sidestep(osim)


def wholebody_sidestep(osim) -> None:
    from osimcal.calibration import calibrate, write_calibration
    from osimcal.mocap import write_trc

    trial = read_markers(require_data("c3d", "ChgtDirection04.c3d"), rotate="zup")
    generic = REPO / "models" / "osim" / "wholebody.osim"
    calibrated = calibrate(generic, {"sidestep": trial}, height=1.78, mass=80.0)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_calibration(calibrated, folder, mass=80.0)
        model_path = folder / "wholebody_calibrated.osim"
        model = load_model(model_path)
        names = [n for n in model.marker_names if n in trial.names]
        trc = folder / "sidestep.trc"
        write_trc(trc, trial.select(names))

        def opensim_run():
            tool = osim.InverseKinematicsTool()
            tool.set_model_file(str(model_path))
            tool.set_marker_file(str(trc))
            tool.set_output_motion_file(str(folder / "os.mot"))
            tool.set_results_directory(str(folder))
            tool.setStartTime(float(trial.times[0]))
            tool.setEndTime(float(trial.times[-1]))
            tasks = tool.getIKTaskSet()
            for name in names:
                task = osim.IKMarkerTask()
                task.setName(name)
                task.setWeight(1.0)
                task.setApply(True)
                tasks.cloneAndAppend(task)
            tool.run()
            return read_motion(folder / "os.mot")

        ours_t, result = best_of(lambda: inverse_kinematics(model, trial, {n: 1.0 for n in names}))
        with silenced_stdout():
            theirs_t, table = best_of(opensim_run)
        n = len(result.times)
        from osimcal.kinematics.motion import coordinates_from_motion

        q = coordinates_from_motion(model, table)  # OpenSim's angles through our FK, which equals OpenSim's
        theirs = model.marker_positions(q)[:, [model.marker_index(m) for m in names]] - trial.select(names).positions
        print(f"\nwhole-body model on SideStep: {n} frames, {len(names)} markers, {len(model.coordinates)} coordinates; mean marker "
              f"distance: osimcal {1000 * np.nanmean(result.errors):.2f} mm, OpenSim {1000 * np.nanmean(np.linalg.norm(theirs, axis=2)):.2f} mm")
        report("IK (whole tool run)", n, ours_t, theirs_t)


if __name__ == "__main__":
    main()
