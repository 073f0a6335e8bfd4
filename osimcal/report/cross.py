"""Cross-trial calibration (the paper's Table 2): calibrate on each trial in turn, then
reconstruct every other trial with each calibrated model.

Layout written into OUTDIR: ``<trial>/`` holds the calibration on that trial (everything
`osimcal.calibration.run_setup` writes, its own IK included), and ``<trial>/cross/`` the IK of
each other trial with that calibrated model (``<other>_ik.mot``, ``<other>_marker_errors.sto``).
A calibration that fails leaves ``<trial>/calibration_failed.txt`` with the reason, and the
others go on. The IK uses the calibrated .osim as written (it is what a user would load).
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

from ..atomic import atomic_write
from ..calibration.run import prepare_trial, run_setup, trial_names
from ..errors import ConfigError, OsimcalError, OsimcalWarning
from ..ik import inverse_kinematics, write_ik_outputs
from ..model import load_model
from ..progress import as_progress
from .results import CROSS, FAILED

__all__ = ["run_cross"]


def run_cross(setup, outdir=None, progress=None) -> list[Path]:
    """Run the cross-trial calibration of a `CalibrationSetup` with two or more trials; returns
    the paths written. Raises ConfigError when fewer than two trials are given or none calibrates."""
    report = as_progress(progress)
    say = report.event
    trials = list(setup.trial_files)
    names = trial_names(trials)
    if len(trials) < 2:
        raise ConfigError(f"--cross needs at least two trials, got {len(trials)}")
    outdir = Path(outdir or setup.results_directory or "calibration_out")
    written, models = [], {}
    for trial, name in zip(trials, names):
        folder = outdir / name
        say(f"cross: calibration on {name} ({names.index(name) + 1}/{len(names)})")
        one = dataclasses.replace(setup, trial_files=(trial,), results_directory=folder)
        try:
            _, files = run_setup(one, folder, progress=progress, claimed=True)
        except OsimcalError as exc:
            warnings.warn(f"calibration on {name} failed: {exc}", OsimcalWarning, stacklevel=2)
            with atomic_write(folder / FAILED) as handle:
                handle.write(f"{exc}\n")
            written.append(folder / FAILED)
            continue
        (folder / FAILED).unlink(missing_ok=True)
        written += files
        models[name] = next(p for p in files if str(p).endswith("_calibrated.osim"))
    if not models:
        raise ConfigError(f"no trial could be calibrated (see {FAILED} in {outdir}/<trial>/)")
    prepared = {}
    for name, model_file in models.items():
        model = load_model(model_file)
        for trial, motion in zip(trials, names):
            if motion == name:
                continue  # the calibration's own IK is in <name>/
            say(f"cross: IK of {motion} with the model calibrated on {name}")
            if motion not in prepared:
                prepared[motion] = prepare_trial(trial, rotate=setup.lab_axes, filter_hz=setup.filter_cutoff)
            try:
                result = inverse_kinematics(model, prepared[motion], setup.options.weights, quiet=True,
                                            progress=lambda done, total: report.step(f"IK of {motion}", done, total))
            except OsimcalError as exc:
                warnings.warn(f"IK of {motion} with the model calibrated on {name} failed: {exc}", OsimcalWarning, stacklevel=2)
                continue
            cross = outdir / name / CROSS
            written += write_ik_outputs(model, result, cross / f"{motion}_ik.mot", cross / f"{motion}_marker_errors.sto",
                                        inputs=[trial, model_file])
    return written
