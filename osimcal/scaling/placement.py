"""Marker placement on a (scaled) model from a static trial, as OpenSim's MarkerPlacer does it.

1. Average the marker positions over the time range (clipped to the trial): the IK target is
   the plain mean of the frames inside the range; the positions markers are moved to are
   OpenSim's MarkerData average (frames from the last at or before the start to the first at or
   after the end, missing samples left out).
2. One IK frame: the markers with an applied IKMarkerTask, at its weight (markers without one, or
   with apply=false, are not tracked: checked against OpenSim 4.6), and the IKCoordinateTasks
   (default_value, manual_value, from_file).
3. Move every ``fixed=false`` model marker the trial has onto its averaged position, expressed
   in the marker's frame at the solved pose.

Unlike OpenSim, model markers missing from the trial are kept (with a warning), not deleted.
Positions in metres, coordinates in rad / m.
"""

from __future__ import annotations

import copy
import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, OsimcalWarning
from ..ik import inverse_kinematics
from ..kinematics.forward import kinematic_state
from ..mocap import MarkerTrajectories
from ..mocap.trc import UNIT_SCALE
from ..model.parse import model_from_tree
from ..model.xmlutil import child, elements
from .measurements import frame_range
from .paths import model_element
from .rules import _set

__all__ = ["PlacementResult", "place_markers", "static_pose", "set_default_coordinates"]


@dataclass(frozen=True)
class PlacementResult:
    """The marker-placed model and the static pose.

    q : (n_coordinates,) solved pose; time : start of the averaged range (s);
    marker_names / errors / weights : tracked markers, their IK distances (m) before moving and
    their weights; moved / kept : markers moved, and model markers left where they were (fixed,
    or missing or gappy in the trial).
    objective : the static pose's IK objective (m^2 and rad^2, as OpenSim's IK minimises it): the
    weighted squared marker distances plus the weighted squared coordinate-task errors;
    task_objective : the coordinate tasks' share; placed_objective : the same objective at the
    same pose once the markers are moved.
    """

    model: object
    q: np.ndarray
    time: float
    marker_names: tuple
    errors: np.ndarray
    moved: tuple
    kept: tuple
    weights: np.ndarray = None
    objective: float = float("nan")
    task_objective: float = float("nan")
    placed_objective: float = float("nan")

    @property
    def marker_objective(self) -> float:
        """The weighted squared marker distances (m^2) of the static pose, before moving."""
        return self.objective - self.task_objective

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.errors**2))) if self.errors.size else float("nan")

    @property
    def max_error(self) -> tuple:
        """(largest marker error in m, that marker's name)."""
        k = int(np.argmax(self.errors))
        return float(self.errors[k]), self.marker_names[k]


def static_pose(trial: MarkerTrajectories, time_range, max_marker_movement: float = -1.0):
    """(IK target: 1-frame MarkerTrajectories at the range start, positions (M, 3) to move markers to).

    max_marker_movement > 0 (in the trial file's units, as OpenSim reads it): warn for markers
    whose x, y or z spans more than that within the range.
    """
    times = trial.times
    start = times[0] if time_range is None else max(time_range[0], times[0])
    end = times[-1] if time_range is None else min(time_range[1], times[-1])
    if time_range is not None and (time_range[0] > times[-1] or time_range[1] < times[0]):
        raise ConfigError(f"{trial.source or 'static trial'}: no frame in the marker placer's time range "
                          f"{time_range[0]:g}-{time_range[1]:g} s (the trial spans {times[0]:g}-{times[-1]:g} s)")
    window = trial.between(start, end)
    mean = window.positions.mean(axis=0)
    target = dataclasses.replace(window, times=np.array([start]), positions=mean[None])
    first, last = frame_range(times, start, end, trial.source or "static trial")
    frames = trial.positions[first:last + 1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        moved_to = np.nanmean(frames, axis=0)
        span = np.nanmax(frames, axis=0) - np.nanmin(frames, axis=0)
    if max_marker_movement > 0:
        limit = max_marker_movement * UNIT_SCALE.get(str(trial.metadata.get("units", "m")).lower(), 1.0)
        moving = [n for n, s in zip(trial.names, span) if np.nanmax(s) > limit]
        if moving:
            warnings.warn(f"markers moving more than max_marker_movement ({max_marker_movement:g}) in the static range: "
                          f"{', '.join(moving)}", OsimcalWarning, stacklevel=2)
    return target, moved_to


def _weights(model, trial, tasks) -> dict:
    return {n: tasks.marker_weights[n] for n in model.marker_names if n in trial.names and n in tasks.marker_weights}


def set_default_coordinates(tree, model, q) -> None:
    """Write q (n_coordinates,) into the Coordinate ``default_value``s of a model tree (in place)."""
    index = {c.name: i for i, c in enumerate(model.coordinates)}
    for c in model_element(tree).iter("Coordinate"):
        if c.get("name") in index:
            _set(c, "default_value", q[index[c.get("name")]])


def place_markers(model, trial: MarkerTrajectories, tasks, time_range=None, *, coordinate_file=None,
                  max_marker_movement: float = -1.0, set_defaults: bool = False) -> PlacementResult:
    """Solve the static pose and move the model's free markers onto the trial (module docstring).

    Parameters
    ----------
    model : `Model` (usually scaled); not modified.
    trial : static trial (m). tasks : `osimcal.ik.setup.TaskSet` (marker weights, coordinate tasks).
    time_range : (start, end) s or None for the whole trial.
    coordinate_file : .mot/.sto for from_file coordinate tasks.
    set_defaults : also write the static pose as the coordinates' default values.
    """
    target, moved_to = static_pose(trial, time_range, max_marker_movement)
    for text in tasks.misnamed_markers(model.marker_names):  # OpenSim 4.6's ScaleTool ignores such a task silently
        warnings.warn(f"{text}: ignored, as OpenSim's ScaleTool ignores it (a model marker without an applied task is "
                      "not tracked)", OsimcalWarning, stacklevel=2)
    weights = _weights(model, target, tasks)
    if not weights:
        raise ConfigError(f"{trial.source or 'static trial'}: no marker of the trial matches a model marker of '{model.name}'")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)  # notes on untracked markers: reported below
        ik = inverse_kinematics(model, target, weights, coordinate_tasks=tasks.coordinate_tasks, coordinate_file=coordinate_file)
    q = ik.q[0]
    state = kinematic_state(model, q[None])
    tree = copy.deepcopy(model.document)
    by_name = {m.get("name"): m for m in elements(child(child(model_element(tree), "MarkerSet"), "objects"))}
    moved, kept = [], []
    for m in model.markers:
        k = trial.names.index(m.name) if m.name in trial.names else -1
        if m.fixed or k < 0 or np.isnan(moved_to[k]).any():
            kept.append(m.name)
            continue
        frame = model.frames[m.frame]
        R_GF = state.R[0, frame.body] @ frame.X_B_F[:3, :3]
        o_GF = state.R[0, frame.body] @ frame.X_B_F[:3, 3] + state.p[0, frame.body]
        _set(by_name[m.name], "location", R_GF.T @ (moved_to[k] - o_GF))
        moved.append(m.name)
    missing = [m.name for m in model.markers if m.name not in trial.names]
    if missing:
        warnings.warn(f"model markers not in {trial.source or 'the static trial'} are kept where they were (OpenSim would "
                      f"delete them): {', '.join(missing)}", OsimcalWarning, stacklevel=2)
    if set_defaults:
        set_default_coordinates(tree, model, q)
    placed = model_from_tree(tree, model.path)
    errors = np.asarray(ik.errors[0])
    marker_term = float(np.nansum(ik.weights * errors**2))
    task_term = float(ik.cost[0]) - marker_term
    after = placed.marker_positions(q[None])[0][[placed.marker_index(n) for n in ik.marker_names]] - target.select(ik.marker_names).positions[0]
    placed_term = float(np.nansum(ik.weights * np.sum(after**2, axis=1))) + task_term
    return PlacementResult(placed, q, float(target.times[0]), tuple(ik.marker_names), errors, tuple(moved), tuple(kept),
                           np.asarray(ik.weights), float(ik.cost[0]), task_term, placed_term)
