"""Calibration setup files, in the OpenSim style: an ``OpenSimDocument`` holding an
``OsimcalCalibrationTool`` element with every option (docs/setup.md describes each). Paths are
relative to the setup file's folder, as in OpenSim's setups. `write_setup` writes the filled-in
setup of a run, its paths relative to where it is written (files far from it keep absolute paths),
so that the run can be repeated, also after the folders holding the setup and its inputs have
moved together.
"""

from __future__ import annotations

import dataclasses
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from ..atomic import atomic_write
from ..errors import ConfigError, OsimParseError, did_you_mean
from ..ik.setup import task_weight
from ..model.parse import document_element
from ..model.xmlutil import check_known, child, describe, elements, float_of, range_of, text_of
from ..validate import check_distinct_files, check_options, check_subject
from .anthropometry import MODES
from .calibrate import CalibrationOptions
from .priors import as_spec
from .subsets import SUBSET_RULES

__all__ = ["CalibrationSetup", "read_setup", "write_setup", "setup_inputs", "template"]

TOOL = "OsimcalCalibrationTool"


@dataclass(frozen=True)
class CalibrationSetup:
    """Inputs of a calibration run: files, subject, preprocessing and the method's options."""

    model_file: Path | None = None
    marker_set_file: Path | None = None
    trial_files: tuple = ()
    static_file: Path | None = None
    static_time_range: tuple | None = None
    height: float | None = None  # m
    model_height: float | None = None  # m, instead of measuring the model
    geometry: tuple = ()  # mesh folders, to measure the model's height
    mass: float | None = None  # kg
    lab_axes: str | None = None  # 'zup', 'none' or 9 numbers
    filter_cutoff: float | None = None  # Hz
    results_directory: Path | None = None
    options: CalibrationOptions = field(default_factory=CalibrationOptions)
    # the setup file's line of each marker it names: {(element tag, marker name): line}
    marker_lines: dict = field(default_factory=dict, compare=False)


# (element, CalibrationOptions field, kind: a converter from text, a name of `_parse_value`, or the
# tuple of the allowed words, case-insensitive ("" allowed: the element may be empty), comment)
_OPTION_FIELDS = [
    ("frames", "frames", int, "Frames in each geometric stage (the paper: 30)."),
    ("subset", "subset", SUBSET_RULES, "How the frames are chosen: random | even | diverse (k-means on the marker clouds)."),
    ("seed", "seed", int, "Seed of every random choice (results are deterministic for a seed)."),
    ("bootstrap", "bootstrap", int, "Bootstrap resamples for the uncertainty of each length and offset (0: none)."),
    ("factor_bounds", "factor_bounds", "pair", "Bounds of each segment factor, relative to the uniformly scaled model."),
    ("max_displacement", "max_displacement", float, "Safety bound of an uncertain marker's displacement along each free axis (m); the prior holds offsets."),
    ("class_sigma", "class_sigma", "classes", "Prior SD (m) of marker offsets per class, e.g. 'landmark=0.005 tracking=0.03 unclassified=0.015'; empty: the defaults."),
    ("anthropometry", "anthropometry", tuple(MODES), "Prior on segment lengths given the height (de Leva 1996): off | weak | full."),
    ("sex", "sex", ("male", "female", ""), "Subject sex for the anthropometric prior: male | female; empty: both."),
    ("holdout", "holdout", "bool", "Measure the out-of-sample marker error (the last stage fitted on part of the data)."),
    ("tolerance", "tolerance", float, "Stop when the mean marker distance changes by less than this fraction."),
    ("max_iterations", "max_iterations", int, "At most this many iterations."),
    ("symmetric", "symmetric", "bool", "Left and right segments share one factor."),
    ("follow_parent", "follow_parent", "bool", "Segments without markers of their own follow their parent's factor."),
    ("static_frames", "static_frames", int, "Frames of the static trial used in each geometric stage."),
    ("static_use", "static_use", ("static", "dynamic", "both"), "Frames of the geometric stage from: static | dynamic | both."),
    ("tied_bodies", "tied", "names", "Bodies forced to follow their parent's factor (besides those in <model>_tied.json)."),
    ("polish_frames", "polish_frames", int, "After convergence, one last geometric stage, poses refined with it, on this many evenly spaced frames (0: none, the paper's loop alone)."),
    ("per_axis", "per_axis", "bool", "One factor per body axis (x, y, z, OpenSim's non-uniform scaling) instead of one per segment."),
    ("isotropy", "isotropy", float, "With per_axis: prior SD of each axis factor about its segment's mean (0: none)."),
]


def _parse_value(kind, text: str, path, element):
    if isinstance(kind, tuple):  # one of these words
        if text.lower() not in kind:
            words = " | ".join(w for w in kind if w) + (" (or empty)" if "" in kind else "")
            raise OsimParseError(path, f"{describe(element)} must be one of {words}, got '{text}'", element.sourceline)
        return text.lower() or None
    try:
        if kind == "pair":
            lo, hi = (float(v) for v in text.split())
            return (lo, hi)
        if kind == "bool":
            if text.lower() not in ("true", "false"):
                raise ValueError
            return text.lower() == "true"
        if kind == "names":
            return tuple(text.split())
        if kind == "classes":
            pairs = [item.split("=") for item in text.split()]
            return {name: float(value) for name, value in pairs}
        return kind(text)
    except (ValueError, TypeError):
        raise OsimParseError(path, f"{describe(element)}: bad value '{text}'", element.sourceline) from None


def _path(base: Path, text: str | None) -> Path | None:
    if text is None or text in ("", "Unassigned"):
        return None
    p = Path(text)
    return p if p.is_absolute() else (base / p)


def _paths_text(paths) -> str:
    """Paths separated by spaces; a path holding white space in double quotes."""
    return " ".join(f'"{p}"' if re.search(r"\s", str(p)) else str(p) for p in paths)


def _split_paths(text: str | None) -> list[str]:
    """The paths of a `_paths_text` list (unquoted space-separated lists as older setups wrote them)."""
    return [quoted or bare for quoted, bare in re.findall(r'"([^"]*)"|(\S+)', text or "") if quoted or bare]


_ELEMENTS = ("model_file", "marker_set_file", "trial_files", "static_file", "static_time_range", "height", "model_height",
             "geometry", "mass", "lab_axes", "filter_cutoff", "results_directory", "UncertainMarkerSet", "MarkerPriorSet",
             "IKTaskSet", *(tag for tag, *_ in _OPTION_FIELDS))
RETIRED = ("regularisation",)
"""Elements older versions wrote that are no longer used: read with a warning."""


def read_setup(path) -> CalibrationSetup:
    """Read a calibration setup file (paths relative to its folder)."""
    path = Path(path)
    tool = document_element(path, TOOL, "not an osimcal calibration setup")
    check_known(tool, _ELEMENTS, path, retired=RETIRED, where="docs/setup.md lists the elements")
    base = path.parent
    values = {}
    for tag, name, kind, _ in _OPTION_FIELDS:
        el = child(tool, tag)
        if el is not None and el.text and el.text.strip():
            values[name] = _parse_value(kind, el.text.strip(), path, el)
    uncertain, lines = {}, {}
    for m in elements(child(child(tool, "UncertainMarkerSet"), "objects")):
        axes = "".join((text_of(m, "free_axes", "x y z") or "").split()).lower()
        if not m.get("name") or not axes or set(axes) - set("xyz"):
            raise OsimParseError(path, f"{describe(m)} needs a marker name and free axes of 'xyz', has "
                                       f"name={m.get('name')!r} free_axes={axes!r}", m.sourceline)
        uncertain[m.get("name")] = axes
        lines[(m.tag, m.get("name"))] = m.sourceline
    if uncertain:
        values["uncertain"] = uncertain
    priors = {}
    for m in elements(child(child(tool, "MarkerPriorSet"), "objects")):
        spec = {}
        if text_of(m, "class"):
            spec["class"] = text_of(m, "class").strip()
        if text_of(m, "sigma"):
            try:
                spec["sigma_m"] = float(text_of(m, "sigma"))
            except ValueError:
                raise OsimParseError(path, f"{describe(m)}: bad sigma '{text_of(m, 'sigma')}'", m.sourceline) from None
        priors[m.get("name")] = spec
        lines[(m.tag, m.get("name"))] = m.sourceline
    if priors:
        values["marker_priors"] = (("setup", priors, f"{path}: MarkerPriorSet"),)
    weights = {}
    for task in elements(child(child(tool, "IKTaskSet"), "objects")):
        if task.tag == "IKMarkerTask" and (text_of(task, "apply", "true") or "").lower() == "true":
            weights[task.get("name")] = task_weight(task, path)
            lines[(task.tag, task.get("name"))] = task.sourceline
    if weights:
        values["weights"] = weights
    number = lambda tag: None if text_of(tool, tag) in (None, "-1") else float_of(tool, tag, None, path)  # noqa: E731
    try:
        options = CalibrationOptions(**values)
        check_options(options)
        check_subject(number("height"), number("mass"), number("filter_cutoff"))
    except TypeError as exc:
        raise OsimParseError(path, f"bad calibration option: {exc}") from None
    except ConfigError as exc:
        raise OsimParseError(path, str(exc)) from None
    return CalibrationSetup(
        model_file=_path(base, text_of(tool, "model_file")),
        marker_set_file=_path(base, text_of(tool, "marker_set_file")),
        trial_files=tuple(_path(base, t) for t in _split_paths(text_of(tool, "trial_files"))),
        static_file=_path(base, text_of(tool, "static_file")),
        static_time_range=range_of(tool, "static_time_range", path),
        height=number("height"),
        model_height=number("model_height"),
        geometry=tuple(_path(base, g) for g in _split_paths(text_of(tool, "geometry"))),
        mass=number("mass"),
        lab_axes=text_of(tool, "lab_axes"),
        filter_cutoff=number("filter_cutoff"),
        results_directory=_path(base, text_of(tool, "results_directory")),
        options=options,
        marker_lines=lines,
    )


def _element(parent, tag, text, comment=None):
    if comment:
        parent.append(etree.Comment(f" {comment} "))
    el = etree.SubElement(parent, tag)
    el.text = "" if text is None else str(text)
    return el


def _text(kind, value) -> str:
    if kind == "pair":
        return f"{value[0]} {value[1]}"
    if kind == "bool":
        return "true" if value else "false"
    if kind == "names":
        return " ".join(value)
    if kind == "classes":
        return " ".join(f"{k}={v}" for k, v in (value or {}).items())
    if isinstance(kind, tuple):
        return "" if value is None else str(value)
    return str(value)


def to_xml(setup: CalibrationSetup, name: str = "subject") -> bytes:
    """The setup as an OpenSim-style XML document (commented)."""
    doc = etree.Element("OpenSimDocument", Version="40600")
    tool = etree.SubElement(doc, TOOL, name=name)
    p = lambda v: "" if v is None else str(v)  # noqa: E731
    _element(tool, "model_file", p(setup.model_file), "Generic OpenSim model (.osim) to calibrate.")
    _element(tool, "marker_set_file", p(setup.marker_set_file), "Optional OpenSim MarkerSet .xml attached to the model first.")
    _element(tool, "trial_files", _paths_text(setup.trial_files), "Motion trials (.trc or .c3d), separated by spaces; "
             'a path with spaces in double quotes ("my data/walk 1.trc").')
    _element(tool, "static_file", p(setup.static_file), "Optional static trial.")
    rng = setup.static_time_range
    _element(tool, "static_time_range", "" if not rng else f"{rng[0]} {rng[1]}", "Time range of the static trial to use (s); empty: all.")
    _element(tool, "height", p(setup.height) or "-1", "Subject height (m): cross-checks the starting scale (fitted to the data) "
             "and conditions the anthropometric prior; -1: none.")
    _element(tool, "model_height", p(setup.model_height) or "-1", "The generic model's height (m); -1: measured from its meshes.")
    _element(tool, "geometry", _paths_text(setup.geometry), "Folders of the model's meshes (to measure its height), "
             "separated by spaces (a path with spaces in double quotes).")
    _element(tool, "mass", p(setup.mass) or "-1", "Subject mass (kg); -1 keeps the model's masses.")
    _element(tool, "lab_axes", p(setup.lab_axes) or "none", "Lab axes to OpenSim's Y-up frame: zup | none | 9 numbers (row-major).")
    _element(tool, "filter_cutoff", p(setup.filter_cutoff) or "-1", "Low-pass cut-off of the markers (Hz, 4th-order zero-lag Butterworth); -1: no filter.")
    for tag, fname, kind, comment in _OPTION_FIELDS:
        _element(tool, tag, _text(kind, getattr(setup.options, fname)), comment)
    tool.append(etree.Comment(" Uncertain markers and their free local axes; empty: every marker whose <fixed> is false, axes x y z. "))
    us = etree.SubElement(tool, "UncertainMarkerSet")
    objects = etree.SubElement(us, "objects")
    for marker, axes in (setup.options.uncertain or {}).items():
        m = etree.SubElement(objects, "UncertainMarker", name=marker)
        etree.SubElement(m, "free_axes").text = " ".join(axes)
    tool.append(etree.Comment(" Marker classes and prior SDs (m) overriding the name rules and the model's sidecar; "
                              "class: landmark | tracking | unclassified. "))
    ps = etree.SubElement(tool, "MarkerPriorSet")
    objects = etree.SubElement(ps, "objects")
    for source, table, *_ in setup.options.marker_priors:
        if source not in ("setup", "cli"):
            continue
        for marker, spec in table.items():
            spec = as_spec(spec)  # a class name, a sigma (m, as --marker-prior M=0.01 gives) or both
            m = etree.SubElement(objects, "MarkerPrior", name=marker)
            if "class" in spec:
                etree.SubElement(m, "class").text = spec["class"]
            if "sigma_m" in spec:
                etree.SubElement(m, "sigma").text = repr(float(spec["sigma_m"]))
    tool.append(etree.Comment(" Marker weights (IK and geometric stage); empty: weight 1 for every marker. "))
    ts = etree.SubElement(tool, "IKTaskSet")
    objects = etree.SubElement(ts, "objects")
    for marker, weight in (setup.options.weights or {}).items():
        t = etree.SubElement(objects, "IKMarkerTask", name=marker)
        etree.SubElement(t, "apply").text = "true"
        etree.SubElement(t, "weight").text = str(weight)
    _element(tool, "results_directory", p(setup.results_directory), "Output folder.")
    return etree.tostring(doc, pretty_print=True, xml_declaration=True, encoding="UTF-8")


MAX_UP = 2
"""A written setup names a file relative to its folder when the relative path climbs at most this
many folders (the output folder and the folder holding it: a project keeps its data beside its
outputs, and --cross writes one folder deeper), absolute otherwise (an installed package's
models, files elsewhere on the machine): moved together, the project's folders still agree."""


def _relative(path, base: Path) -> Path | None:
    """`path` for a setup written in the folder `base` (see MAX_UP)."""
    if path is None:
        return None
    absolute = Path(path).resolve()
    try:
        relative = Path(os.path.relpath(absolute, base))
    except ValueError:  # another drive
        return absolute
    ups = len(relative.parts) - len([p for p in relative.parts if p != ".."])
    return relative if ups <= MAX_UP else absolute


def setup_inputs(setup: CalibrationSetup) -> tuple[dict, list]:
    """(calibration.json's "inputs" of a setup, the input files an output must never replace)."""
    files = [p for p in (setup.model_file, setup.marker_set_file, setup.static_file, *setup.trial_files) if p]
    recorded = {"model_file": str(setup.model_file), "marker_set_file": str(setup.marker_set_file or ""),
                "trial_files": [str(t) for t in setup.trial_files], "static_file": str(setup.static_file or ""),
                "height_m": setup.height, "model_height_m": setup.model_height, "mass_kg": setup.mass, "lab_axes": setup.lab_axes,
                "filter_cutoff_hz": setup.filter_cutoff, "options": dataclasses.asdict(setup.options)}
    return recorded, files


def write_setup(setup: CalibrationSetup, path, *, inputs=()) -> Path:
    """Write the filled-in setup atomically, its paths relative to the folder it is written to
    (absolute for files far from it, see MAX_UP)."""
    base = Path(path).resolve().parent
    relative = dataclasses.replace(
        setup,
        model_file=_relative(setup.model_file, base),
        marker_set_file=_relative(setup.marker_set_file, base),
        trial_files=tuple(_relative(t, base) for t in setup.trial_files),
        static_file=_relative(setup.static_file, base),
        results_directory=_relative(setup.results_directory, base),
        geometry=tuple(_relative(g, base) for g in setup.geometry),
    )
    with atomic_write(path, "wb", inputs=inputs) as handle:
        handle.write(to_xml(relative))
    return Path(path)


def template() -> str:
    """A commented setup with the default options, for `osimcal calibrate --print-setup`."""
    return to_xml(CalibrationSetup(model_file=Path("generic.osim"), trial_files=(Path("trial1.c3d"),), height=1.80, mass=75.0,
                                   results_directory=Path("calibration_out"))).decode()


def check_setup(setup: CalibrationSetup, source=None) -> None:
    """Errors for a setup that cannot run (naming the missing piece, and `source`, the setup file
    the values come from, when given); a marker the setup names that the model lacks, naming the
    setup's line."""
    try:
        _check_setup(setup)
    except ConfigError as exc:
        if source is None:
            raise
        raise ConfigError(f"{source}: {exc}") from None
    if source is not None and setup.marker_lines:
        _check_marker_names(setup, source)


def _check_marker_names(setup: CalibrationSetup, source) -> None:
    """OsimParseError naming the line of the first marker of the setup's marker sets that the model
    (with the setup's marker set) does not have."""
    from ..model import load_model

    names = load_model(setup.model_file, markers=setup.marker_set_file).marker_names
    for (tag, name), line in setup.marker_lines.items():
        if name not in names:
            raise OsimParseError(source, f"<{tag} name=\"{name}\">: no marker of that name in the model "
                                         f"{setup.model_file}{did_you_mean(name, names)}", line)


def _check_setup(setup: CalibrationSetup) -> None:
    if setup.model_file is None:
        raise ConfigError("calibration needs a model (MODEL or <model_file>)")
    if not setup.trial_files and setup.static_file is None:
        raise ConfigError("calibration needs at least one trial (TRIAL... or <trial_files>) or a static trial")
    for p in (setup.model_file, setup.marker_set_file, setup.static_file, *setup.trial_files):
        if p is not None and not Path(p).exists():
            raise ConfigError(f"file not found: {p}")
    check_distinct_files(setup.trial_files)
    check_subject(setup.height, setup.mass, setup.filter_cutoff)
    check_options(setup.options)
