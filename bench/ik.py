"""IK speed, whole CLI against OpenSim's IK tool, side by side, on every case with a trial.

For every corpus case (whole trials; tests/ik/corpus.py), the shared gait2392 walk1 with its IK
setup, the same walk tiled 10 times, arm26 and leg39: one setup file, run by `osimcal ik --setup`
as a user runs it (a fresh process, bytecode cached as an installed package has it) and by
OpenSim 4.6's InverseKinematicsTool.run() in this process (its model loading included, Python's
and OpenSim's start-up not), the two alternating. Prints the best of 5 wall and CPU times of
each (of 2 when OpenSim takes over 5 s), the ratios, and the mean weighted marker RMS of each
result (osimcal's forward kinematics, which equals OpenSim's, measuring both). The machine is
shared: compare ratios, CPU ones when it is loaded.
--wholebody also runs the shipped whole-body model on SideStep (calibrated first, not timed).
Run: python bench/ik.py [case ...] [--wholebody]
"""

from __future__ import annotations

import dataclasses
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from _common import DATA, REPO, quiet_opensim, require_data, silenced_stdout

from osimcal.errors import OsimcalWarning
from osimcal.ik import read_ik_setup
from osimcal.ik.run import build_problem
from osimcal.ik.solver import evaluate, weighted_rms
from osimcal.kinematics.motion import coordinates_from_motion
from osimcal.mocap import read_markers, read_motion, write_trc
from osimcal.model import load_model
from tests.ik.corpus import CASES, Case, unit_weight_tool, write_setup

REPEATS, LONG_REPEATS, LONG = 5, 2, 5.0


def _shared_cases(folder: Path) -> list[tuple[str, Path]]:
    """(name, setup) of the shared cases: gait2392 walk1, the walk tiled 10x, arm26, leg39."""
    out = []
    for case, model, setup in (("gait2392", "OutputReference/subject01_simbody.osim", "subject01_Setup_IK.xml"),
                               ("arm26", "arm26.osim", "arm26_Setup_InverseKinematics.xml"),
                               ("leg39", "leg39.osim", "leg39_swing_short_IK_Setup.xml")):
        source = read_ik_setup(require_data(case, setup))
        start, end = source.time_range or (-np.inf, np.inf)
        trial = read_markers(source.marker_file)
        start, end = max(start, trial.times[0]), min(end, trial.times[-1])
        shared = Case(case, str(require_data(case, model)), str(source.marker_file), setup=str(source.path), window=(start, end))
        out.append((case, write_setup(shared, Path("/"), _subfolder(folder, case), shared.window)))
        if case == "gait2392":
            window = trial.between(start, end)
            tiled = np.concatenate([window.positions] * 10)
            trc = folder / "walk1_x10.trc"
            write_trc(trc, dataclasses.replace(window, positions=tiled, times=np.arange(tiled.shape[0]) / window.rate, source=""))
            ten = Case("gait2392 x10", shared.model, str(trc), setup=str(source.path), window=(0.0, (tiled.shape[0] - 1) / window.rate))
            out.append(("gait2392 x10", write_setup(ten, Path("/"), _subfolder(folder, "x10"), ten.window)))
    return out


def _subfolder(folder: Path, name: str) -> Path:
    path = folder / name.replace(" ", "_")
    path.mkdir(parents=True, exist_ok=True)
    return path


def _cli_env(cache: Path) -> dict:
    """The environment of a user's run: bytecode written and reused (in `cache`), one thread."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(PYTHONPYCACHEPREFIX=str(cache), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               PYTHONPATH=str(REPO))
    return env


def run_osimcal(setup: Path, out: Path, env: dict) -> tuple[float, float]:
    """(wall s, CPU s) of one `osimcal ik --setup` in a fresh process."""
    out.unlink(missing_ok=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "osimcal", "-q", "ik", "--setup", str(setup), "-o", str(out),
                           "--overwrite"], env=env, capture_output=True, text=True)  # the errors file of the last run
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode not in (0, 3):
        raise SystemExit(f"osimcal ik failed on {setup}:\n{done.stderr}")
    return wall, after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime


def run_opensim(osim, setup: Path, out: Path) -> tuple[float, float]:
    """(wall s, CPU s) of one InverseKinematicsTool(setup).run() in this process."""
    tool = osim.InverseKinematicsTool(str(setup))
    tool.set_output_motion_file(str(out))
    wall, cpu = time.perf_counter(), time.process_time()
    with silenced_stdout():
        tool.run()
    return time.perf_counter() - wall, time.process_time() - cpu


def startup_cpu(code: str, env: dict) -> float:
    """Best CPU s of 3 fresh `python -c code` processes."""
    best = np.inf
    for _ in range(3):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, check=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        best = min(best, after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return best


def side_by_side(osim, setup: Path, ours_out: Path, theirs_out: Path, env: dict):
    """Best (wall, CPU) of each tool over REPEATS runs (LONG_REPEATS when OpenSim takes more
    than LONG s), the two alternating so that both see the same load on a shared machine."""
    ours, theirs = [], []
    while len(ours) < (REPEATS if not theirs or theirs[0][0] < LONG else LONG_REPEATS):
        ours.append(run_osimcal(setup, ours_out, env))
        theirs.append(run_opensim(osim, setup, theirs_out))
    return tuple(np.min(ours, axis=0)), tuple(np.min(theirs, axis=0))


def mean_rms(setup: Path, motion: Path) -> float:
    """Mean weighted marker RMS (m) of a .mot on its setup's trial, by osimcal's kinematics."""
    s = read_ik_setup(setup)
    model = load_model(s.model_file)
    trial = read_markers(s.marker_file).between(*s.time_range)
    problem, _ = build_problem(model, trial, s.tasks.marker_weights, s.tasks.coordinate_tasks, constraint_weight=s.constraint_weight)
    table = read_motion(motion)
    q = coordinates_from_motion(model, table)[:problem.n_frames]
    frames = np.arange(q.shape[0])
    cost = evaluate(problem, q[:, model.independent], frames, jacobian=False)[0]
    return float(np.mean(weighted_rms(problem, cost, frames)))


def main(names, wholebody: bool) -> None:
    osim = quiet_opensim()
    warnings.simplefilter("ignore", OsimcalWarning)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        env = _cli_env(folder / "pycache")
        cases = [(c.name, write_setup(c, DATA / "corpus", _subfolder(folder, c.name), None)) for c in CASES]
        cases += _shared_cases(folder)
        print(f"start-up CPU s, fresh Python: `import numpy` {startup_cpu('import numpy', env):.2f} (in osimcal's times), "
              f"`import opensim` {startup_cpu('import opensim', env):.2f} (not in OpenSim's)")
        print(f"{'case':16s} {'frames':>6s} | {'osimcal CLI wall / cpu s':>24s} | {'OpenSim run() wall / cpu s':>26s} | "
              f"{'ratio wall':>10s} {'cpu':>5s} | mean weighted RMS mm: osimcal, OpenSim")
        for name, setup in cases:
            if names and name not in names:
                continue
            ours_out, theirs_out = setup.parent / "osimcal.mot", setup.parent / "opensim.mot"
            ours, theirs = side_by_side(osim, setup, ours_out, theirs_out, env)
            frames = read_motion(ours_out).n_rows
            print(f"{name:16s} {frames:6d} | {ours[0]:11.2f} / {ours[1]:10.2f} | {theirs[0]:12.2f} / {theirs[1]:11.2f} | "
                  f"{theirs[0] / ours[0]:9.1f}x {theirs[1] / ours[1]:4.1f}x | "
                  f"{1000 * mean_rms(setup, ours_out):.3f}, {1000 * mean_rms(setup, theirs_out):.3f}", flush=True)
    if wholebody:
        wholebody_sidestep(osim)


def wholebody_sidestep(osim) -> None:
    """The shipped whole-body model calibrated by osimcal on SideStep (not timed), then both
    tools' IK of the trial (40 markers, weight 1, OpenSim's default accuracy), in process."""
    from osimcal.calibration import calibrate, write_calibration
    from osimcal.ik import inverse_kinematics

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
        tool = unit_weight_tool(osim, model_path, trc, folder / "os.mot", names, trial.times[0], trial.times[-1])
        start = time.perf_counter()
        result = inverse_kinematics(model, trial, {n: 1.0 for n in names})
        ours = time.perf_counter() - start
        start = time.perf_counter()
        with silenced_stdout():
            tool.run()
        theirs = time.perf_counter() - start
        q = coordinates_from_motion(model, read_motion(folder / "os.mot"))
        error = model.marker_positions(q)[:, [model.marker_index(m) for m in names]] - trial.select(names).positions
        print(f"\nwhole-body model on SideStep: {len(result.times)} frames, {len(names)} markers; IK in process {ours:.2f} s, "
              f"OpenSim {theirs:.2f} s ({theirs / ours:.1f}x); mean marker distance osimcal "
              f"{1000 * np.nanmean(result.errors):.2f} mm, OpenSim {1000 * np.nanmean(np.linalg.norm(error, axis=2)):.2f} mm")


if __name__ == "__main__":
    args = sys.argv[1:]
    main([a for a in args if not a.startswith("--")], "--wholebody" in args)
