"""What a report reads: the calibrations found in an output folder and their marker errors,
re-read from the files (``calibration.json``, ``<trial>_marker_errors.sto``,
``cross/<trial>_marker_errors.sto``), never from a run's memory.

Layouts: a single calibration (``OUTDIR/calibration.json``), and/or one calibration per
sub-folder (``OUTDIR/<name>/calibration.json``, as ``osimcal calibrate --cross`` writes them,
each with ``cross/`` holding the IK of the other trials with that calibration's model).
A trial's marker error is the distance of each model marker to its measured position, over
the frames whose IK did not fail (NaN samples left out).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import OsimcalError
from ..mocap import read_motion

__all__ = ["TrialErrors", "Calibration", "Results", "read_results", "read_errors", "load_quietly", "CROSS", "FAILED"]

CROSS = "cross"
FAILED = "calibration_failed.txt"  # left by a cross-trial calibration that failed
_FIXED_COLUMNS = ("total_squared_error", "marker_error_RMS", "marker_error_max", "failed")


@dataclass(frozen=True)
class TrialErrors:
    """Marker errors of one IK run: times (N,), errors (N, K) m (NaN missing), failed (N,)."""

    trial: str
    path: Path
    times: np.ndarray
    marker_names: tuple
    errors: np.ndarray
    failed: np.ndarray

    @property
    def samples(self) -> np.ndarray:
        """Every finite distance (m) of the frames that did not fail."""
        e = self.errors[~self.failed].ravel()
        return e[np.isfinite(e)]

    @property
    def usable(self) -> bool:
        return self.samples.size > 0

    def stats(self) -> dict:
        """mean, sd (ddof=1), rms, max (m) over `samples`; None where there is no sample."""
        e = self.samples
        if e.size == 0:
            return {"mean": None, "sd": None, "rms": None, "max": None}
        return {"mean": float(e.mean()), "sd": float(e.std(ddof=1)) if e.size > 1 else 0.0,
                "rms": float(np.sqrt(np.mean(e**2))), "max": float(e.max())}

    def per_frame_mean(self) -> np.ndarray:
        """(N,) mean over markers of each frame (NaN where failed or no marker)."""
        out = np.full(len(self.times), np.nan)
        ok = ~self.failed & np.isfinite(self.errors).any(axis=1)
        out[ok] = np.nanmean(self.errors[ok], axis=1)
        return out


@dataclass
class Calibration:
    """One calibration's folder: its summary and the marker errors of its own and cross IK."""

    name: str
    folder: Path
    summary: dict
    model_file: Path | None
    trials: dict = field(default_factory=dict)  # trial -> TrialErrors | None (None: missing/failed)
    cross: dict = field(default_factory=dict)  # motion trial -> TrialErrors | None
    problems: list = field(default_factory=list)
    motions: dict = field(default_factory=dict)  # trial -> its IK motion file (<trial>_ik.mot) when present
    _model: list = field(default_factory=list, repr=False)  # [model or None] once loaded
    _angles: dict = field(default_factory=dict, repr=False)  # trial -> (times, q) or the error, once read

    def calibrated_model(self, problems: list):
        """The calibrated model, loaded once (None when there is none or it cannot be read: the
        reason, naming the file, goes to `problems` once)."""
        if not self._model:
            self._model.append(load_quietly(self.model_file, problems, f"calibration {self.name}: the calibrated model"))
        return self._model[0]

    def ik_motion(self, trial: str, problems: list) -> tuple[np.ndarray, np.ndarray]:
        """(times (N,) s, coordinates (N, C) in the calibrated model's order) of `trial`'s IK motion,
        read once. Raises what reading it raised (OsimcalError, OSError or ValueError) each time it
        is asked, and OsimcalError when there is no calibrated model."""
        if trial not in self._angles:
            from ..kinematics.motion import coordinates_from_motion

            model = self.calibrated_model(problems)
            try:
                if model is None:
                    raise OsimcalError(f"calibration {self.name}: no calibrated model to read {trial}'s motion with")
                table = read_motion(self.motions[trial])
                self._angles[trial] = (np.asarray(table.times), coordinates_from_motion(model, table))
            except (OsimcalError, OSError, ValueError) as exc:
                self._angles[trial] = exc
        found = self._angles[trial]
        if isinstance(found, Exception):
            raise found
        return found

    @property
    def health(self) -> dict | None:
        """calibration.json's health verdict ({"trustworthy", "problems", "checks"}), or None."""
        health = self.summary.get("health")
        return health if isinstance(health, dict) else None

    def errors_of(self, trial: str):
        """The errors of `trial` with this calibration's model: cross/ first, then its own IK."""
        if trial in self.cross:
            return self.cross[trial]
        return self.trials.get(trial)


@dataclass
class Results:
    outdir: Path
    calibrations: list
    problems: list = field(default_factory=list)

    @property
    def has_cross(self) -> bool:
        return any(c.cross for c in self.calibrations)

    def motion_trials(self) -> list:
        """Columns of the cross-trial matrix: calibration names that are trials, then other cross trials."""
        names = []
        for c in self.calibrations:
            for t in [c.name, *c.cross]:
                if t not in names and any(t in d.trials or t in d.cross for d in self.calibrations):
                    names.append(t)
        return names


def load_quietly(path, problems: list, what: str):
    """The model at `path` (its warnings kept quiet: a report reads finished outputs), or None when
    it is missing or unreadable (then `what`, the file and the reason go to `problems`)."""
    import warnings

    from ..errors import OsimcalWarning
    from ..model import load_model

    if path is None or not Path(path).is_file():
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OsimcalWarning)
            return load_model(path)
    except (OsimcalError, OSError, ValueError) as exc:
        problems.append(f"{what}: cannot read {path}: {exc}")
        return None


def read_errors(path, trial: str) -> TrialErrors:
    """Read a marker-error .sto written by osimcal (`osimcal.ik.write_marker_errors`)."""
    table = read_motion(path)
    if "failed" not in table.columns:
        raise OsimcalError(f"{path}: not an osimcal marker-error file (no 'failed' column)")
    markers = tuple(c for c in table.columns if c not in _FIXED_COLUMNS)
    errors = np.column_stack([table.column(m) for m in markers]) if markers else np.zeros((table.n_rows, 0))
    return TrialErrors(trial, Path(path), np.array(table.times), markers, errors, table.column("failed") > 0.5)


def _located(path: Path, message: str) -> str:
    """'PATH, line N: what' from a reader's 'PATH:N: what' (or 'PATH: what'), the path said once."""
    rest = message[len(str(path)):] if message.startswith(str(path)) else ": " + message
    line, sep, what = rest.lstrip(":").partition(":")
    if sep and line.strip().isdigit():
        return f"{path}, line {line.strip()}: {what.strip()}"
    return f"{path}: {rest.lstrip(':').strip()}"


def _load(path: Path, trial: str, label: str, problems: list):
    if not path.is_file():
        problems.append(f"{label}: trial {trial}: no marker errors ({path.name} is missing): IK failed or was not run")
        return None
    try:
        errors = read_errors(path, trial)
    except (OsimcalError, OSError, ValueError) as exc:
        problems.append(f"{label}: trial {trial}: cannot read {_located(path, str(exc))}")
        return None
    if not errors.usable:
        problems.append(f"{label}: trial {trial}: IK failed on every frame ({len(errors.times)} frames): no error to report")
    elif errors.failed.any():
        problems.append(f"{label}: trial {trial}: IK failed on {int(errors.failed.sum())} of {len(errors.times)} frames "
                        "(left out of the statistics)")
    return errors


def _read_calibration(folder: Path, name: str, problems: list) -> Calibration | None:
    path = folder / "calibration.json"
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(summary, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as exc:
        problems.append(f"{path}: cannot read the calibration summary: {exc}")
        return None
    models = sorted(folder.glob("*_calibrated.osim"))
    cal = Calibration(name, folder, summary, models[0] if models else None)
    if cal.model_file is None:
        cal.problems.append(f"calibration {name}: no calibrated model (*_calibrated.osim) in {folder}")
    for trial in summary.get("ik", {}) or {}:
        cal.trials[trial] = _load(folder / f"{trial}_marker_errors.sto", trial, f"calibration {name}", cal.problems)
        if (folder / f"{trial}_ik.mot").is_file():
            cal.motions[trial] = folder / f"{trial}_ik.mot"
    cross = folder / CROSS
    if cross.is_dir():
        for sto in sorted(cross.glob("*_marker_errors.sto")):
            trial = sto.name[: -len("_marker_errors.sto")]
            cal.cross[trial] = _load(sto, trial, f"calibration {name} (cross)", cal.problems)
        for mot in sorted(cross.glob("*_ik.mot")):
            trial = mot.name[: -len("_ik.mot")]
            if trial not in cal.cross:
                cal.cross[trial] = _load(cross / f"{trial}_marker_errors.sto", trial, f"calibration {name} (cross)", cal.problems)
    return cal


def _label(folder: Path, summary_trials) -> str:
    trials = [t for t in summary_trials]
    return "+".join(trials) if 0 < len(trials) <= 3 else folder.resolve().name


def read_results(outdir) -> Results:
    """Every calibration in `outdir` (itself and its direct sub-folders), in name order."""
    outdir = Path(outdir)
    if not outdir.is_dir():
        raise OsimcalError(f"{outdir}: no such folder")
    problems: list = []
    calibrations = []
    if (outdir / "calibration.json").is_file():
        cal = _read_calibration(outdir, outdir.name, problems)
        if cal is not None:
            cal.name = _label(outdir, [Path(t).stem for t in cal.summary.get("inputs", {}).get("trial_files", [])])
            calibrations.append(cal)
    for folder in sorted(p for p in outdir.iterdir() if p.is_dir()):
        if (folder / FAILED).is_file():  # the last run failed there (older files are stale)
            reason = (folder / FAILED).read_text(encoding="utf-8", errors="replace").strip()
            problems.append(f"calibration {folder.name} failed: {reason}")
        elif (folder / "calibration.json").is_file():
            cal = _read_calibration(folder, folder.name, problems)
            if cal is not None:
                calibrations.append(cal)
    results = Results(outdir, calibrations, problems)
    if results.has_cross:
        for cal in calibrations:
            missing = [t for t in results.motion_trials() if cal.errors_of(t) is None and t not in cal.cross and t not in cal.trials]
            if missing:
                cal.problems.append(f"calibration {cal.name}: no cross-trial IK of {', '.join(missing)} (in {CROSS}/)")
    if not calibrations:
        problems.append(f"no calibration results in {outdir} (no calibration.json there or in its sub-folders): "
                        "run 'osimcal calibrate ... -o OUTDIR' first")
    return results
