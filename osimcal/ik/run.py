"""Inverse kinematics of a whole trial: the Python API and the files OpenSim users expect."""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import distinct_outputs, refuse_overwrite_input
from ..errors import ConfigError, OsimcalWarning, did_you_mean
from ..health import empty_frames_text, frame_runs, root_tilt, runs_text
from ..kinematics.motion import coordinates_from_motion, write_coordinates
from ..mocap import MarkerTrajectories, check_vertical, read_markers, read_motion, write_motion
from ..mocap.convert import NOMINAL_HEIGHT_M
from ..output_folder import API, check_new_files
from ..validate import check_trial_size
from .setup import CoordinateTask
from .solver import SETTINGS, IKProblem, marker_errors
from .continuity import JUMP_LIMIT
from .coverage import determined, marker_columns, tied
from .trial import solve_trial, solve_warm

__all__ = ["IKResult", "build_problem", "inverse_kinematics", "write_marker_errors", "MIN_MARKERS"]

MIN_MARKERS = 3
"""A frame with fewer tracked markers present is marked as failed (its pose is not determined)."""


@dataclass(frozen=True, eq=False)
class IKResult:
    """IK of one trial.

    times (N,) s; q (N, n_coordinates) rad / m (coupled coordinates filled); marker_names (K,)
    tracked markers; errors (N, K) model-to-measured distances in m (NaN where missing);
    weights (K,); failed (N,) frames with fewer than MIN_MARKERS markers; cost (N,) weighted
    objective; iterations (N,); notes on markers left out.

    Where OpenSim-level accuracy is not assured (see `osimcal.ik.trial`): unsettled (N,) frames
    whose solve did not settle or that a re-solve from a neighbouring frame still improved;
    jumps (N,) frames where a rotational coordinate moved more than JUMP_LIMIT from the frame
    before (they fit better than a re-solve from that frame).

    root_body, tilt_deg (N,): the model's root body and its tilt (deg) from its default-pose
    orientation (`osimcal.health.root_tilt`; the health's "upright" check).
    empty_frames (start, end): frames with no marker at all at the trial's start and end, left out
    (not failures of the IK; OpenSim's IK tool writes them with the pose of the frame before).
    undetermined {coordinate: (N,) bool}: the frames where a coordinate that the tracked markers
    move is moved by none with data (failed frames not counted): there it is held at its last
    determined value, or its default (`osimcal.ik.coverage.hold`), not measured.
    inputs: the files it was computed from (the trial's, a coordinate file), which `write_ik_outputs`
    never overwrites.
    at_origin (N, K) bool: samples exactly at the lab origin (0, 0, 0), as some exporters write a
    missing sample (read as data, as OpenSim reads them; the health check names them when off).
    """

    times: np.ndarray
    q: np.ndarray
    marker_names: tuple
    errors: np.ndarray
    weights: np.ndarray
    failed: np.ndarray
    cost: np.ndarray
    iterations: np.ndarray
    notes: tuple = field(default_factory=tuple)
    unsettled: np.ndarray | None = None
    jumps: np.ndarray | None = None
    root_body: str | None = None
    tilt_deg: np.ndarray | None = None
    empty_frames: tuple = (0, 0)
    undetermined: dict = field(default_factory=dict)
    inputs: tuple = ()
    at_origin: np.ndarray | None = None

    @property
    def health(self) -> dict:
        """The verdict on this result (`osimcal.health.ik_health`)."""
        from ..health import ik_health  # noqa: PLC0415

        return ik_health(self)

    @property
    def rms(self) -> np.ndarray:
        """Per-frame RMS marker error (N,) in m over the markers present (NaN if none)."""
        present = ~np.isnan(self.errors)
        total = np.where(present, self.errors, 0.0) ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(total.sum(axis=1) / present.sum(axis=1))

    @property
    def max_error(self) -> np.ndarray:
        """Per-frame largest marker error (N,) in m (NaN if no marker is present)."""
        worst = np.where(np.isnan(self.errors), -np.inf, self.errors).max(axis=1)
        return np.where(np.isfinite(worst), worst, np.nan)

    def summary(self) -> str:
        ok = ~self.failed
        seen = np.isfinite(self.errors[ok])
        with np.errstate(invalid="ignore", divide="ignore"):  # a marker seen only in failed frames: NaN
            per_marker = np.where(seen, self.errors[ok], 0.0).sum(axis=0) / seen.sum(axis=0)
        worst = int(np.nanargmax(per_marker)) if np.isfinite(per_marker).any() else 0
        head = f"IK: {len(self.times)} frames, {len(self.marker_names)} markers, {int(self.failed.sum())} failed frames"
        if any(self.empty_frames):
            head += f" ({empty_frames_text(self.empty_frames)})"
        if not ok.any():
            return "\n".join([head + " (every frame)"] + [f"  note: {n}" for n in self.notes])
        lines = [
            head,
            f"  marker RMS: mean {1000 * np.nanmean(self.rms[ok]):.2f} mm, worst frame {1000 * np.nanmax(self.rms[ok]):.2f} mm;"
            f" largest single error {1000 * np.nanmax(self.max_error[ok]):.2f} mm",
            f"  worst marker: {self.marker_names[worst]} (mean {1000 * per_marker[worst]:.2f} mm)",
        ] + self._continuity_lines() + self._undetermined_lines()
        return "\n".join(lines + [f"  note: {n}" for n in self.notes])

    def _continuity_lines(self) -> list[str]:
        limit = f"{np.degrees(JUMP_LIMIT):.0f} deg/frame"
        lines = []
        if self.unsettled is not None and self.unsettled.any():
            lines.append(f"  unsettled frames (the solve did not settle, or a start from a neighbouring frame still "
                         f"improved them): {_frame_list(self.times, self.unsettled)}")
        if self.jumps is not None and self.jumps.any():
            lines.append(f"  continuity: coordinates jump more than {limit} at {_frame_list(self.times, self.jumps)} "
                         f"(a re-solve from the frame before fits worse)")
        elif self.jumps is not None:
            lines.append(f"  continuity: no coordinate jumps more than {limit}")
        return lines


    def _undetermined_lines(self, limit: int = 8) -> list[str]:
        if not self.undetermined:
            return []
        n = len(self.times)
        counts = sorted(((int(m.sum()), c) for c, m in self.undetermined.items()), key=lambda t: -t[0])
        shown = ", ".join(f"{c} {k} of {n} frames ({_ranges(self.undetermined[c])})" for k, c in counts[:limit])
        more = f", and {len(counts) - limit} more" if len(counts) > limit else ""
        return [f"  not determined (no marker with data moves them; held at their last determined value or default): "
                f"{len(counts)} coordinate{'s' if len(counts) != 1 else ''}: {shown}{more}"]


def _ranges(mask, limit: int = 4) -> str:
    """'50-99, 120' for the frames in mask (at most `limit` runs, then '...')."""
    return runs_text(frame_runs(mask), limit)


def _frame_list(times, mask, limit: int = 8) -> str:
    """'N frames: 12 (0.200 s), ...' for the frames in mask, at most `limit` listed."""
    frames = np.flatnonzero(mask)
    shown = ", ".join(f"{f} ({times[f]:.3f} s)" for f in frames[:limit])
    more = f", and {frames.size - limit} more" if frames.size > limit else ""
    return f"{frames.size} frame{'s' if frames.size != 1 else ''}: {shown}{more}"


def _tracked_markers(model, trial: MarkerTrajectories, weights):
    model_names = set(model.marker_names)
    trial_names = set(trial.names)
    notes = []
    if weights is None:
        tracked = {n: 1.0 for n in model.marker_names if n in trial_names}
        absent_model = sorted(trial_names - model_names)
        if absent_model:
            notes.append(f"trial markers not in the model, ignored: {', '.join(absent_model)}")
    else:
        tracked = {}
        for name, w in weights.items():
            if not np.isfinite(w) or w < 0:
                raise ConfigError(f"weights: marker '{name}' has weight {w}: a weight is a number >= 0 (0 leaves the marker out)")
            if w == 0:
                continue
            if name not in model_names:
                notes.append(f"weighted marker '{name}' is not in the model, ignored")
            elif name not in trial_names:
                notes.append(f"weighted marker '{name}' is not in the trial, ignored")
            else:
                tracked[name] = float(w)
    absent_trial = [n for n in model.marker_names if n not in trial_names]
    if absent_trial:
        notes.append(f"model markers without data, ignored: {', '.join(absent_trial)}")
    if not tracked:
        raise ConfigError(f"{trial.source or 'trial'}: no marker of the trial matches a model marker "
                          f"(model has {', '.join(model.marker_names[:8])}...; trial has {', '.join(trial.names[:8])}...)"
                          + ("" if weights is None else _weights_text(weights, model_names, trial_names)))
    return tracked, notes


def _weights_text(weights: dict, model_names: set, trial_names: set) -> str:
    """What of `weights` left no marker to track: '; weights were given for N marker(s), and only
    those are tracked: not in the model: R.ASISS (did you mean 'R.ASIS'?); ...'."""
    unknown = [f"{n}{did_you_mean(n, model_names)}" for n in weights if n not in model_names]
    no_data = [n for n in weights if n in model_names and n not in trial_names]
    zero = [n for n, w in weights.items() if w == 0 and n in model_names and n in trial_names]
    parts = [f"not in the model: {', '.join(unknown)}" if unknown else "", f"not in the trial: {', '.join(no_data)}" if no_data else "",
             f"weight 0: {', '.join(zero)}" if zero else ""]
    return (f"; weights were given for {len(weights)} marker(s), and only those are tracked: "
            + "; ".join(p for p in parts if p))


def _coverage(model, problem: IKProblem, intended) -> tuple[np.ndarray, list]:
    """(expected (F,): the free columns some intended marker (tracked, with data or not) moves,
    or a task or constraint determines; names of the free coordinates not expected: the marker
    set does not see them, they stay at their defaults)."""
    free = np.flatnonzero(problem.free)
    bodies = [model.markers[model.marker_index(n)].body for n in intended]
    expected = marker_columns(model, bodies, free).any(axis=0) | tied(problem)
    return expected, [model.coordinates[model.independent[c]].name for c, e in zip(free, expected) if not e]


def build_problem(model, trial: MarkerTrajectories, weights=None, coordinate_tasks=(), coordinate_values=None,
                  constraint_weight: float = np.inf) -> tuple[IKProblem, list]:
    """The IK problem of a trial (see `IKProblem`) and notes on markers left out.

    weights : {marker name: weight} (only these are tracked) or None (all common markers, 1).
    coordinate_tasks : `CoordinateTask`s; from_file tasks take `coordinate_values` (N, n_coordinates).
    """
    problem, notes, _ = _build_problem(model, trial, weights, coordinate_tasks, coordinate_values, constraint_weight)
    return problem, notes


def _build_problem(model, trial, weights, coordinate_tasks, coordinate_values, constraint_weight):
    """`build_problem`, and the free columns the tracked markers would determine with data in
    every frame (`_coverage`)."""
    tracked, notes = _tracked_markers(model, trial, weights)
    intended = [n for n in model.marker_names if n in tracked]
    with_data = set(trial.names_with_data())
    names, empty = [n for n in intended if n in with_data], [n for n in intended if n not in with_data]
    if empty:
        notes.append(f"marker{'s' if len(empty) > 1 else ''} {', '.join(empty)}: no data in any frame (not tracked)")
    if not names:
        raise ConfigError(f"{trial.source or 'trial'}: none of the {len(intended)} markers the model and the trial "
                          "share has data in any frame")
    markers = np.array([model.marker_index(n) for n in names], dtype=int)
    targets = trial.select(names).positions
    ind = list(model.independent)
    coords = [model.coordinates[i] for i in ind]
    free = np.array([not c.locked for c in coords])
    lower = np.array([c.range[0] if c.clamped else -np.inf for c in coords])
    upper = np.array([c.range[1] if c.clamped else np.inf for c in coords])
    index, values, task_w = [], [], []
    for task in coordinate_tasks:
        if task.name not in model.coordinate_names:
            notes.append(f"coordinate task '{task.name}' names no model coordinate, ignored")
            continue
        full_i = model.coordinate_index(task.name)
        if full_i not in ind:
            notes.append(f"coordinate task '{task.name}' is on a coupled coordinate, ignored")
            continue
        c = model.coordinates[full_i]
        if task.value_type == "from_file":
            if coordinate_values is None:
                raise ConfigError(f"{task.where + ': ' if task.where else ''}coordinate task '{task.name}' takes its value "
                                  "from a coordinate file, but none was given")
            v = coordinate_values[:, full_i]
        else:
            v = np.full(trial.n_frames, c.default_value if task.value_type == "default_value" else task.value)
        index.append(ind.index(full_i))
        values.append(v)
        task_w.append(task.weight)
    problem = IKProblem(
        model=model,
        markers=markers,
        targets=np.ascontiguousarray(targets),
        weights=np.array([tracked[n] for n in names]),
        free=free,
        lower=lower,
        upper=upper,
        base=model.default_q,
        task_index=np.array(index, dtype=int),
        task_values=np.array(values).T.reshape(trial.n_frames, len(index)),
        task_weights=np.array(task_w, dtype=float),
        constraint_weight=float(constraint_weight),
    )
    expected, blind = _coverage(model, problem, intended)
    if blind:
        notes.append(f"coordinates no tracked marker moves (held at their default values): {', '.join(blind)}")
    return problem, notes, expected


def inverse_kinematics(model, trial, weights=None, *, start=None, end=None, coordinate_tasks=(),
                       coordinate_file=None, rotate=None, progress=None, stride=None, initial=None,
                       quiet: bool = False, tolerance: float = 1e-6, max_iterations: int = 100,
                       constraint_weight: float = np.inf) -> IKResult:
    """Inverse kinematics of a trial.

    Parameters
    ----------
    model : `Model`.
    trial : `MarkerTrajectories` or a .trc/.c3d path.
    weights : {marker name: weight >= 0}: only these markers are tracked; None tracks every model
        marker the trial has, weight 1. (The CLI's --weight M=W changes one marker's weight and
        keeps the others': {**dict.fromkeys(model.marker_names, 1.0), "M": W} here.)
    start, end : time window in s (inclusive); None for the trial's ends.
    coordinate_tasks : IK coordinate tasks (`osimcal.ik.setup.CoordinateTask`).
    coordinate_file : .mot/.sto giving the from_file task values.
    rotate : lab-to-model rotation spec for a path `trial` (see `osimcal.mocap.lab_rotation`);
        ValueError with a `MarkerTrajectories` (read it rotated instead).
    progress : callable(done, total) for progress display.
    stride : coarse-pass frame stride (default: about 0.1 s of frames).
    initial : (N, n_coordinates) starting coordinates for every frame (a previous solution);
        then all frames are solved at once from there, without the coarse-to-fine passes.
    quiet : collect the notes in the result without warning.
    tolerance, max_iterations : a frame's solve stops when its Gauss-Newton step is below
        `tolerance` (rad or m) or would gain less than `LeastSquares.rms_tolerance`, or after
        `max_iterations` steps (see `osimcal.ik.solver.LeastSquares`).
    constraint_weight : weight of the model's point constraints (an IK setup's
        <constraint_weight>); infinite: enforced. Coordinate couplers are always enforced.

    Returns
    -------
    IKResult
    """
    if not isinstance(trial, MarkerTrajectories):
        trial = read_markers(trial, rotate=rotate)
    elif rotate is not None:
        raise ValueError(ROTATE_IN_MEMORY)
    inputs = _input_files(trial, coordinate_file)
    if not quiet:
        check_trial_size(model, trial)
        check_vertical(trial, NOMINAL_HEIGHT_M)  # a Z-up trial not rotated: said before the run
    trial = trial.between(start, end)
    lead, trail = trial.empty_ends()
    if initial is not None and (lead or trail) and len(initial) == trial.n_frames:
        initial = np.asarray(initial)[lead:trial.n_frames - trail]
    trial = trial.without_empty_ends()
    empty = tuple(trial.metadata.get("empty_frames", (0, 0)))
    if any(empty) and not quiet:
        warnings.warn(f"{trial.source or 'trial'}: {empty_frames_text(empty)}", OsimcalWarning, stacklevel=2)
    coordinate_values = None
    if coordinate_file is not None:
        table = read_motion(coordinate_file)
        q_file = coordinates_from_motion(model, table)
        coordinate_values = np.stack([np.interp(trial.times, table.times, q_file[:, i]) for i in range(q_file.shape[1])], axis=1)
    tasks = [t if isinstance(t, CoordinateTask) else CoordinateTask(*t) for t in coordinate_tasks]
    problem, notes, expected = _build_problem(model, trial, weights, tasks, coordinate_values, constraint_weight)
    for note in () if quiet else notes:
        warnings.warn(note, OsimcalWarning, stacklevel=2)
    settings = dataclasses.replace(SETTINGS, tolerance=tolerance, max_iterations=max_iterations)
    if initial is not None:
        initial = np.asarray(initial, dtype=float)
        if initial.shape != (trial.n_frames, len(model.coordinates)):
            raise ConfigError(f"initial coordinates must have shape ({trial.n_frames}, {len(model.coordinates)}), got {initial.shape}")
        solution = solve_warm(problem, initial[:, model.independent], progress=progress, settings=settings)
    else:
        if stride is None:
            stride = max(1, int(round(0.1 * trial.rate))) if trial.rate > 0 else 8
        solution = solve_trial(problem, problem.base[model.independent], stride=stride, progress=progress, settings=settings)
    u = solution.u
    errors = marker_errors(problem, u)
    present = (~np.isnan(problem.targets[..., 0])).sum(axis=1)
    failed = present < MIN_MARKERS
    if failed.any() and not quiet:
        warnings.warn(f"{int(failed.sum())} frames have fewer than {MIN_MARKERS} tracked markers and are marked as failed", OsimcalWarning, stacklevel=2)
    q = problem.full(u)
    blank = ~determined(problem) & expected & ~failed[:, None]
    free = np.asarray(model.independent)[problem.free]
    undetermined = {model.coordinates[c].name: blank[:, f] for f, c in enumerate(free) if blank[:, f].any()}
    root, tilt = root_tilt(model, q)
    return IKResult(trial.times.copy(), q, tuple(model.marker_names[k] for k in problem.markers), errors,
                    problem.weights, failed, solution.cost, solution.iterations, tuple(notes),
                    solution.unsettled & ~failed, solution.jumps & ~failed, root, tilt, empty, undetermined, inputs,
                    (problem.targets == 0.0).all(axis=2))


ROTATE_IN_MEMORY = ("rotate applies to a trial read from a path: rotate a MarkerTrajectories when reading it "
                    "(osimcal.mocap.read_markers(path, rotate=...))")
"""The ValueError of a rotation asked for a trial given in memory (`inverse_kinematics`, `calibrate`)."""


def _input_files(trial: MarkerTrajectories, coordinate_file) -> tuple:
    """The files an IK reads: the trial's (its source, when that is a file) and the coordinate file."""
    files = [Path(trial.source)] if trial.source and Path(trial.source).is_file() else []
    return tuple(files + ([Path(coordinate_file)] if coordinate_file is not None else []))


def write_marker_errors(path, result: IKResult, *, inputs=()) -> None:
    """Marker errors as an OpenSim .sto: per frame total squared error, RMS, max (m), failed
    flag, then each marker's distance (m). A failed frame's pose is not determined: its total,
    RMS and max are NaN (written "nan", as OpenSim's STOFileAdapter does), never a perfect 0."""
    refuse_overwrite_input(path, inputs)
    e = result.errors
    with np.errstate(invalid="ignore"):
        total = np.nansum(e**2, axis=1)
    summary = np.column_stack([total, result.rms, result.max_error])
    summary[result.failed] = np.nan
    columns = ["total_squared_error", "marker_error_RMS", "marker_error_max", "failed", *result.marker_names]
    values = np.column_stack([summary, result.failed.astype(float), e])
    write_motion(path, result.times, columns, values, in_degrees=False, name="Marker errors")


def write_ik_outputs(model, result: IKResult, motion_path, errors_path=None, *, inputs=(),
                     overwrite: bool = False) -> list[Path]:
    """Write an IK result as the CLI's `ik` does (`osimcal.write_ik`): the coordinates as an
    OpenSim .mot at `motion_path` (rotational in degrees, every model coordinate) and, when
    `errors_path` is given, the marker errors .sto (`write_marker_errors`). Never onto the model's
    file, the result's inputs (its trial) or `inputs`; an existing output is replaced only with
    `overwrite` (ConfigError naming it otherwise, before anything is written). Returns the paths written."""
    inputs = [*inputs, *result.inputs, getattr(model, "path", None)]
    distinct_outputs({"the motion": motion_path, "the marker errors": errors_path})
    check_new_files([motion_path, errors_path], overwrite=overwrite, inputs=inputs, words=API)
    write_coordinates(motion_path, model, result.times, result.q, inputs=inputs)
    written = [Path(motion_path)]
    if errors_path is not None:
        write_marker_errors(errors_path, result, inputs=inputs)
        written.append(Path(errors_path))
    return written
