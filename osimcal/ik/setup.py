"""OpenSim InverseKinematicsTool setup files and IK task sets.

Paths in a setup are relative to the setup file's folder; "Unassigned" and empty mean unset.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

from ..errors import OsimParseError, did_you_mean
from ..model.parse import document_element, document_version
from ..model.xmlutil import bool_of, check_known, child, describe, elements, float_of, range_of, text_of

__all__ = ["CoordinateTask", "TaskSet", "IKSetup", "read_task_set", "read_ik_setup", "setup_file", "setup_path", "task_weight", "tasks_from_element"]


@dataclass(frozen=True)
class CoordinateTask:
    """IKCoordinateTask: keep a coordinate near a value. value_type: default_value | manual_value | from_file."""

    name: str
    weight: float
    value_type: str = "default_value"
    value: float = 0.0
    where: str = field(default="", compare=False)  # "FILE:LINE" of the task, for errors ("" when not read from a file)


@dataclass(frozen=True)
class TaskSet:
    """Applied marker weights (name -> weight) and coordinate tasks of an IKTaskSet; marker_where:
    {name: "FILE:LINE"} of the applied marker tasks (for messages)."""

    marker_weights: dict = field(default_factory=dict)
    coordinate_tasks: tuple = ()
    disabled_markers: tuple = ()
    marker_where: dict = field(default_factory=dict, compare=False)

    def misnamed_markers(self, marker_names, model="") -> list:
        """'FILE:LINE: <IKMarkerTask name="X">: no marker of that name in the model MODEL (did you
        mean 'Y'?)' of each applied marker task naming a marker not in `marker_names`."""
        known, model = set(marker_names), f" {model}" if model else ""
        return [f"{self.marker_where.get(n, 'IKTaskSet')}: <IKMarkerTask name=\"{n}\">: no marker of that name in the "
                f"model{model}{did_you_mean(n, marker_names)}" for n in self.marker_weights if n not in known]


@dataclass(frozen=True)
class IKSetup:
    """The parts of an InverseKinematicsTool setup osimcal uses (paths resolved)."""

    path: Path
    model_file: Path | None
    marker_file: Path | None
    coordinate_file: Path | None
    output_motion_file: Path | None
    time_range: tuple | None
    tasks: TaskSet
    accuracy: float = 1e-5
    constraint_weight: float = np.inf
    # outputs, as OpenSim's InverseKinematicsTool writes them (relative paths: from the setup's folder)
    name: str = ""  # the tool's name attribute: errors go to <results_directory>/<name>_ik_marker_errors.sto
    report_errors: bool = True  # OpenSim's default
    results_directory: Path | None = None  # OpenSim's default: the setup's folder
    report_marker_locations: bool = False  # read so that it can be said that osimcal does not write them

    def errors_file(self) -> Path | None:
        """Where OpenSim writes the marker errors of this setup (None when report_errors is false)."""
        if not self.report_errors:
            return None
        return (self.results_directory or self.path.parent) / f"{self.name}_ik_marker_errors.sto"


def setup_path(base: Path, value: str | None) -> Path | None:
    """A path named in a setup, relative to the setup's folder; None for empty / Unassigned."""
    if value is None or value.strip() in ("", "Unassigned"):
        return None
    p = Path(value.strip())
    return p if p.is_absolute() else base / p


def task_weight(task, path, apply: bool = True) -> float:
    """The <weight> of an IK task element (default 1); OsimParseError naming its line when the task
    is applied and the weight negative (OpenSim 4.6 stops on it: "Illegal marker weight -5",
    "Illegal assembly goal weight"; an unapplied task's weight is not used)."""
    weight = float_of(task, "weight", 1.0, path)
    if apply and weight < 0:
        line = getattr(child(task, "weight"), "sourceline", task.sourceline)
        raise OsimParseError(path, f"{describe(task)} has a negative <weight> {weight:g} (OpenSim refuses it too): "
                                   "give 0 or more, or <apply>false</apply> to leave the task out", line)
    return weight


def tasks_from_element(element, path) -> TaskSet:
    """The TaskSet of an <IKTaskSet> element (applied marker weights, coordinate tasks)."""
    weights, coords, disabled, where = {}, [], [], {}
    for task in elements(child(element, "objects")):
        name = task.get("name")
        apply = bool_of(task, "apply", True, path)
        weight = task_weight(task, path, apply)
        if task.tag == "IKMarkerTask":
            if apply and weight > 0:
                weights[name] = weight
                where[name] = f"{path}:{task.sourceline}"
            else:
                disabled.append(name)
        elif task.tag == "IKCoordinateTask":
            if apply and weight > 0:
                value_type = text_of(task, "value_type", "default_value")
                if value_type not in ("default_value", "manual_value", "from_file"):
                    raise OsimParseError(path, f"{describe(task)} has an unknown value_type '{value_type}'", task.sourceline)
                coords.append(CoordinateTask(name, weight, value_type, float_of(task, "value", 0.0, path),
                                             f"{path}:{task.sourceline}"))
        else:
            raise OsimParseError(path, f"unknown IK task type {describe(task)}", task.sourceline)
    return TaskSet(weights, tuple(coords), tuple(disabled), where)


def read_task_set(path) -> TaskSet:
    """An IKTaskSet file (``<OpenSimDocument><IKTaskSet>``)."""
    path = Path(path)
    return tasks_from_element(document_element(path, "IKTaskSet", "not an OpenSim IK task set"), path)


def _converted(tool):
    """The tool element as OpenSim 4.6 converts a version <= 20201 one (see the module docstring):
    a copy with the first IKTrial's settings, then the defaults of the time, appended."""
    trials = child(child(tool, "IKTrialSet"), "objects")
    trial = child(trials, "IKTrial")
    if document_version(tool) > 20201 or trial is None:
        return tool
    merged = etree.Element(tool.tag, tool.attrib)
    bare = tool.getparent() is None
    for source in (elements(tool), elements(trial)):
        merged.extend(copy.deepcopy(e) for e in source if e.tag != "IKTrialSet")
    for tag, value in (("constraint_weight", "20.0"), ("accuracy", "1e-5" if bare else "1e-4")):
        etree.SubElement(merged, tag).text = value
    return merged


ELEMENTS = ("results_directory", "model_file", "constraint_weight", "accuracy", "time_range", "output_motion_file",
            "report_errors", "IKTaskSet", "marker_file", "coordinate_file", "report_marker_locations", "input_directory")
"""The elements OpenSim 4.6's InverseKinematicsTool reads (its properties), and 3.x's input_directory."""


def read_ik_setup(path) -> IKSetup:
    """Read an OpenSim ``InverseKinematicsTool`` setup file (an unknown element, such as a misspelt
    <time_range>, is an OsimParseError naming its line: OpenSim would ignore it silently)."""
    path = Path(path)
    tool = document_element(path, "InverseKinematicsTool", "not an IK setup file", old_tags=("IKTool",))
    if document_version(tool) > 20201:  # older tools (AbstractTools with IKTrials) had other elements
        check_known(tool, ELEMENTS, path)
    tool = _converted(tool)
    base = path.parent
    ts = child(tool, "IKTaskSet")
    if ts is not None and ts.get("file"):
        tasks = read_task_set(setup_path(base, ts.get("file")))
    else:
        tasks = tasks_from_element(ts, path) if ts is not None else TaskSet()
    time_range = range_of(tool, "time_range", path)
    setup = IKSetup(
        path=path,
        model_file=setup_path(base, text_of(tool, "model_file")),
        marker_file=setup_path(base, text_of(tool, "marker_file")),
        coordinate_file=setup_path(base, text_of(tool, "coordinate_file")),
        output_motion_file=setup_path(base, text_of(tool, "output_motion_file")),
        time_range=time_range,
        tasks=tasks,
        accuracy=float_of(tool, "accuracy", 1e-5, path),
        constraint_weight=float_of(tool, "constraint_weight", np.inf, path, allow_inf=True),
        name=tool.get("name") or "",
        report_errors=bool_of(tool, "report_errors", True, path),
        results_directory=setup_path(base, text_of(tool, "results_directory")),
        report_marker_locations=bool_of(tool, "report_marker_locations", False, path),
    )
    _check_from_file(setup)
    return setup


def _check_from_file(setup: IKSetup) -> None:
    """OsimParseError naming the task's line when a from_file coordinate task has no <coordinate_file>."""
    task = next((t for t in setup.tasks.coordinate_tasks if t.value_type == "from_file"), None)
    if task is None or setup.coordinate_file is not None:
        return
    file, _, line = task.where.rpartition(":")
    here = file == str(setup.path)
    raise OsimParseError(setup.path, f"coordinate task '{task.name}'{'' if here else f' ({task.where})'} takes its value "
                                     "from the coordinate file (<value_type>from_file</value_type>), but the setup names no "
                                     "<coordinate_file>: name one, or use default_value or manual_value",
                         int(line) if here and line.isdigit() else None)


def setup_file(setup, label: str):
    """The path a setup names under `label`, checked to exist (error naming the setup file)."""
    p = getattr(setup, label)
    if p is not None and not Path(p).exists():
        raise OsimParseError(setup.path, f"<{label}> names a file that does not exist: {p}")
    return p
