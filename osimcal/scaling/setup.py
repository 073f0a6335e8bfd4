"""OpenSim ScaleTool setup files (versions 20302, 30000, 40000+), read into plain records.

Paths are relative to the setup file's folder; ``Unassigned`` and empty values mean "not set";
numbers may be padded and elements may carry ``name=""``. Sets may live in their own files
(``<MeasurementSet file="...">``, ``<ScaleSet file=...>``, ``<IKTaskSet file=...>``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError, OsimParseError
from ..ik.setup import TaskSet, tasks_from_element
from ..ik.setup import setup_path as _file
from ..model.parse import document_element, document_version
from ..model.xmlutil import bool_of, check_known, child, describe, elements, float_of, floats_of, range_of, text_of
from ..validate import check_mass

__all__ = ["Measurement", "ScaleSetup", "read_scale_setup", "AXES"]

AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Measurement:
    """A ModelScaler measurement: marker pairs and the (body, axes) it scales."""

    name: str
    pairs: tuple  # ((marker a, marker b), ...)
    bodies: tuple  # ((body name, (axis indices)), ...)
    apply: bool = True


@dataclass(frozen=True)
class ScaleSetup:
    """What an OpenSim ScaleTool setup asks for (paths resolved, None when unset).

    mass : subject mass in kg (None: keep the model's; OpenSim's -1). scaling_order : steps
    'measurements' / 'manualScale' in order. manual_scales : {body: (3,)} applied manual Scales.
    *_time_range : (start, end) s. tasks : the MarkerPlacer's IK task set.
    """

    path: Path
    name: str = ""
    mass: float | None = None
    height: float | None = None
    model_file: Path | None = None
    marker_set_file: Path | None = None
    scaler_apply: bool = True
    scaling_order: tuple = ("measurements",)
    measurements: tuple = ()
    manual_scales: dict = field(default_factory=dict)
    scaler_marker_file: Path | None = None
    scaler_time_range: tuple | None = None
    preserve_mass_distribution: bool = False
    output_model_file: Path | None = None
    output_scale_file: Path | None = None
    placer_apply: bool = True
    tasks: TaskSet = field(default_factory=TaskSet)
    placer_marker_file: Path | None = None
    coordinate_file: Path | None = None
    placer_time_range: tuple | None = None
    output_motion_file: Path | None = None
    placed_model_file: Path | None = None
    output_marker_file: Path | None = None
    max_marker_movement: float = -1.0
    inputs: tuple = ()

    @property
    def input_files(self) -> list:
        """Every file the setup reads (never to be overwritten)."""
        files = [self.path, self.model_file, self.marker_set_file, self.scaler_marker_file, self.placer_marker_file,
                 self.coordinate_file, *self.inputs]
        return [p for p in files if p is not None]


def _set_element(el, tag: str, base: Path, path):
    """The <tag> child, or the root set of the file it names with a ``file`` attribute."""
    node = child(el, tag)
    external = _file(base, node.get("file")) if node is not None and node.get("file") else None
    if external is None:
        return node, path
    return document_element(external, tag, f"not the set {path} names"), external


def _measurements(el, path) -> tuple:
    out = []
    for m in elements(child(el, "objects")):
        if m.tag != "Measurement":
            continue
        pairs = []
        for pair in elements(child(child(m, "MarkerPairSet"), "objects")):
            names = (text_of(pair, "markers", "") or "").split()
            if len(names) != 2:
                raise OsimParseError(path, f"measurement '{m.get('name')}': a MarkerPair needs two marker names, has "
                                           f"'{' '.join(names)}'", pair.sourceline)
            pairs.append((names[0], names[1]))
        bodies = []
        for bs in elements(child(child(m, "BodyScaleSet"), "objects")):
            axes = []
            for a in (text_of(bs, "axes", "X Y Z") or "").split():
                if a.lower() not in AXES:
                    raise OsimParseError(path, f"measurement '{m.get('name')}' BodyScale '{bs.get('name')}': unknown axis '{a}'",
                                         bs.sourceline)
                axes.append(AXES[a.lower()])
            bodies.append((bs.get("name", ""), tuple(axes)))
        out.append(Measurement(m.get("name", ""), tuple(pairs), tuple(bodies), bool_of(m, "apply", True, path)))
    return tuple(out)


def _manual(el, path) -> dict:
    out = {}
    for s in elements(child(el, "objects")):
        if s.tag != "Scale" or not bool_of(s, "apply", True, path):
            continue
        segment = text_of(s, "segment")
        if segment is None:
            raise OsimParseError(path, f"{describe(s)} has no <segment>", s.sourceline)
        out[segment] = floats_of(s, "scales", 3, None, path)
    return out


ELEMENTS = {
    "ScaleTool": ("mass", "height", "age", "notes", "GenericModelMaker", "ModelScaler", "MarkerPlacer"),
    "GenericModelMaker": ("model_file", "marker_set_file"),
    "ModelScaler": ("apply", "scaling_order", "MeasurementSet", "ScaleSet", "marker_file", "time_range",
                    "preserve_mass_distribution", "output_model_file", "output_scale_file"),
    "MarkerPlacer": ("apply", "IKTaskSet", "marker_file", "coordinate_file", "time_range", "output_motion_file",
                     "output_model_file", "output_marker_file", "max_marker_movement", "optimizer_algorithm"),
}
"""The elements OpenSim 4.6's ScaleTool and its parts read (their properties); a 2.x-3.x
MarkerPlacer's optimizer_algorithm, which 4.6 ignores."""


def _check_elements(tool, path) -> None:
    """OsimParseError naming the line of an element the ScaleTool or one of its parts does not read."""
    for el in (tool, *(child(tool, tag) for tag in ELEMENTS if tag != "ScaleTool")):
        if el is not None:
            check_known(el, ELEMENTS[el.tag], path)


def read_scale_setup(path) -> ScaleSetup:
    """Read an OpenSim ScaleTool setup file (OsimParseError naming file and line when malformed, or
    when an element is unknown, such as a misspelt <marker_file>: OpenSim would ignore it)."""
    path = Path(path)
    tool = document_element(path, "ScaleTool", "not an OpenSim scale setup file")
    if document_version(tool) > 20201:
        _check_elements(tool, path)
    base = path.parent
    mass = float_of(tool, "mass", -1.0, path)
    if not np.isfinite(mass) or (mass <= 0 and mass != -1.0):
        raise OsimParseError(path, f"<mass> must be > 0 kg (or -1 to keep the model's), got {mass}", child(tool, "mass").sourceline)
    try:
        check_mass(mass if mass > 0 else None)
    except ConfigError as exc:
        raise OsimParseError(path, f"<mass>: {exc}", child(tool, "mass").sourceline) from None
    maker, scaler, placer = child(tool, "GenericModelMaker"), child(tool, "ModelScaler"), child(tool, "MarkerPlacer")
    values = dict(path=path, name=tool.get("name", "") or "", mass=mass if mass > 0 else None,
                  height=float_of(tool, "height", -1.0, path))
    inputs = []
    if maker is not None:
        values.update(model_file=_file(base, text_of(maker, "model_file")), marker_set_file=_file(base, text_of(maker, "marker_set_file")))
    if scaler is not None:
        order = tuple((text_of(scaler, "scaling_order", "measurements") or "").split())
        for step in order:
            if step not in ("measurements", "manualScale"):
                raise OsimParseError(path, f"<scaling_order> has '{step}'; expected 'measurements' and/or 'manualScale'",
                                     child(scaler, "scaling_order").sourceline)
        mset, mpath = _set_element(scaler, "MeasurementSet", base, path)
        sset, spath = _set_element(scaler, "ScaleSet", base, path)
        inputs += [p for p in (mpath, spath) if p != path]
        values.update(
            scaler_apply=bool_of(scaler, "apply", True, path), scaling_order=order,
            measurements=_measurements(mset, mpath) if mset is not None else (),
            manual_scales=_manual(sset, spath) if sset is not None else {},
            scaler_marker_file=_file(base, text_of(scaler, "marker_file")),
            scaler_time_range=range_of(scaler, "time_range", path),
            preserve_mass_distribution=bool_of(scaler, "preserve_mass_distribution", False, path),
            output_model_file=_file(base, text_of(scaler, "output_model_file")),
            output_scale_file=_file(base, text_of(scaler, "output_scale_file")))
    else:
        values.update(scaler_apply=False)
    if placer is not None:
        tset, tpath = _set_element(placer, "IKTaskSet", base, path)
        inputs += [tpath] if tpath != path else []
        values.update(
            placer_apply=bool_of(placer, "apply", True, path),
            tasks=tasks_from_element(tset, tpath) if tset is not None else TaskSet(),
            placer_marker_file=_file(base, text_of(placer, "marker_file")),
            coordinate_file=_file(base, text_of(placer, "coordinate_file")),
            placer_time_range=range_of(placer, "time_range", path),
            output_motion_file=_file(base, text_of(placer, "output_motion_file")),
            placed_model_file=_file(base, text_of(placer, "output_model_file")),
            output_marker_file=_file(base, text_of(placer, "output_marker_file")),
            max_marker_movement=float_of(placer, "max_marker_movement", -1.0, path))
    else:
        values.update(placer_apply=False)
    return ScaleSetup(inputs=tuple(inputs), **values)
