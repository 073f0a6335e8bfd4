"""Run an OpenSim ScaleTool setup: generic model -> scaled model -> marker-placed model, and files.

`run_scale_setup` does what OpenSim 4.6's ScaleTool does (GenericModelMaker, ModelScaler,
MarkerPlacer; see `measurements`, `rules`, `placement`), except that model markers missing from
the static trial are kept. Everything is computed before anything is written, so bad input
leaves no file behind. Outputs go where the setup names them (relative to the setup file), or
into `output_dir` (same relative names); inputs are never overwritten.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

from ..atomic import atomic_write, contained
from ..errors import ConfigError, OsimParseError
from ..kinematics.motion import write_coordinates
from ..mocap import read_markers
from ..model.parse import load_model, model_from_tree, strip_private_attributes
from ..model.write import write_model
from ..model.xmlutil import child
from ..validate import check_trial_size
from .measurements import setup_factors
from .paths import model_element
from .placement import place_markers
from .rules import scale_model
from .setup import ScaleSetup, read_scale_setup

__all__ = ["ScaleRun", "run_scale_setup", "output_files", "write_scale_set", "write_marker_set"]


@dataclass
class ScaleRun:
    """Result of a ScaleTool setup: factors {body: (3,)}, measurements, the generic, scaled and
    marker-placed models, the placement (static pose, marker errors) and the files written."""

    setup: ScaleSetup
    factors: dict
    measurements: list
    generic: object
    scaled: object
    placement: object = None
    written: list = field(default_factory=list)

    @property
    def model(self):
        """The final model: marker-placed when the MarkerPlacer ran, else scaled."""
        return self.placement.model if self.placement is not None else self.scaled

    def summary(self) -> str:
        lines = [f"scale setup {self.setup.path.name}: model '{self.generic.name}'"]
        for r in self.measurements:
            lines.append(f"  measurement {r.name}: factor {r.factor:.6f} ("
                         + "; ".join(f"{a}-{b}: model {1000 * m:.1f} mm, trial {1000 * e:.1f} mm" for a, b, m, e in r.pairs) + ")")
        lines.append("  factors (x y z):")
        lines += [f"    {name:<16s} {s[0]:.6f} {s[1]:.6f} {s[2]:.6f}" for name, s in self.factors.items()]
        if self.placement is not None:
            worst, name = self.placement.max_error
            p = self.placement
            lines.append(f"  static pose: {len(p.marker_names)} markers, RMS {1000 * p.rms:.2f} mm, "
                         f"max {1000 * worst:.2f} mm ({name}); {len(p.moved)} markers moved")
            lines.append(f"  static-pose objective (weighted squared marker distances + coordinate tasks, as OpenSim's IK): "
                         f"{p.objective:.6g} (markers {p.marker_objective:.6g}, tasks {p.task_objective:.6g}) before moving the "
                         f"markers, {p.placed_objective:.6g} after")
        lines += [f"  wrote {p}" for p in self.written]
        return "\n".join(lines)


def _xml_bytes(root) -> bytes:
    return etree.tostring(etree.ElementTree(root), xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_scale_set(path, factors: dict, *, inputs=()) -> Path:
    """An OpenSim ScaleSet file: one applied Scale (x y z) per body."""
    root = etree.Element("OpenSimDocument", Version="40000")
    objects = etree.SubElement(etree.SubElement(root, "ScaleSet", name="scaleset"), "objects")
    for name, s in factors.items():
        scale = etree.SubElement(objects, "Scale")
        etree.SubElement(scale, "scales").text = " ".join(repr(float(v)) for v in s)
        etree.SubElement(scale, "segment").text = name
        etree.SubElement(scale, "apply").text = "true"
    with atomic_write(path, "wb", inputs=inputs) as handle:
        handle.write(_xml_bytes(root))
    return Path(path)


def write_marker_set(path, model, *, inputs=()) -> Path:
    """The model's MarkerSet as an OpenSim marker-set file."""
    tree = copy.deepcopy(model.document)
    strip_private_attributes(tree)
    markers = child(model_element(tree), "MarkerSet")
    root = etree.Element("OpenSimDocument", Version=str(model.version))
    root.append(markers if markers is not None else etree.Element("MarkerSet", name="markerset"))
    with atomic_write(path, "wb", inputs=inputs) as handle:
        handle.write(_xml_bytes(root))
    return Path(path)


def _destination(setup: ScaleSetup, path, output_dir):
    """Where an output the setup names goes: as named (inside the setup's folder), or at the
    same place relative to `output_dir`; ConfigError when that leaves the folder."""
    if path is None:
        return None
    folder = setup.path.parent if output_dir is None else Path(output_dir)
    if output_dir is not None:
        try:
            path = folder / Path(path).relative_to(setup.path.parent)
        except ValueError:
            path = folder / Path(path).name
    return contained(path, [folder], f"{setup.path}: output {Path(path).name}")


def _read_trial(setup: ScaleSetup, path, owner: str):
    """The marker file a setup names (None when it names none); a missing one names the setup."""
    if path is None:
        return None
    if not Path(path).is_file():
        raise OsimParseError(setup.path, f"the {owner}'s <marker_file> names a file that does not exist: {path}")
    return read_markers(path)


def _generic(setup: ScaleSetup):
    if setup.model_file is None:
        raise ConfigError(f"{setup.path}: the GenericModelMaker names no <model_file> (it is Unassigned or empty): give the "
                          f"model on the command line (osimcal scale MODEL.osim --setup {setup.path.name}) or in the setup")
    for tag, p in (("model_file", setup.model_file), ("marker_set_file", setup.marker_set_file)):
        if p is not None and not Path(p).is_file():
            raise OsimParseError(setup.path, f"the GenericModelMaker's <{tag}> names a file that does not exist: {p}")
    model = load_model(setup.model_file, markers=setup.marker_set_file)
    if setup.name:  # OpenSim names the subject's model after the ScaleTool
        tree = copy.deepcopy(model.document)
        model_element(tree).set("name", setup.name)
        model = model_from_tree(tree, model.path)
    if model.length_units.strip().lower() not in ("meters", "meter", "m"):
        raise ConfigError(f"{setup.model_file}: length_units '{model.length_units}' are not supported (metres only)")
    return model


def run_scale_setup(setup, *, output_dir=None, set_defaults: bool = False, write: bool = True) -> ScaleRun:
    """Run an OpenSim ScaleTool setup (a path or a `ScaleSetup`).

    Parameters
    ----------
    output_dir : write the outputs here (relative names kept) instead of beside the setup.
    set_defaults : write the static pose as the placed model's coordinate default values.
    write : False computes everything and writes nothing.

    Returns a `ScaleRun`. Raises ConfigError / OsimParseError / MocapFormatError before any file
    is written when an input is wrong.
    """
    if not isinstance(setup, ScaleSetup):
        setup = read_scale_setup(setup)
    if write and output_dir is None and not _named_outputs(setup):
        raise ConfigError(f"{setup.path}: nothing would be written: {_why_nothing(setup)}; give an output folder "
                          "(osimcal scale --setup ... -o DIR, or output_dir= in Python: the scaled model is written "
                          f"there as {default_output_name(setup)}) or name an <output_model_file> in the ModelScaler")
    generic = _generic(setup)
    factors = {b.name: np.ones(3) for b in generic.bodies}
    results, scaled = [], generic
    if setup.scaler_apply:
        trial = _read_trial(setup, setup.scaler_marker_file, "ModelScaler")
        if trial is not None:
            check_trial_size(generic, trial)
        factors, results = setup_factors(generic, setup, trial)
        scaled = scale_model(generic, factors, mass=setup.mass, preserve_mass_distribution=setup.preserve_mass_distribution)
    placement = None
    if setup.placer_apply:
        if setup.placer_marker_file is None:
            raise ConfigError(f"{setup.path}: the MarkerPlacer is applied but names no <marker_file>")
        static = _read_trial(setup, setup.placer_marker_file, "MarkerPlacer")
        placement = place_markers(scaled, static, setup.tasks, setup.placer_time_range, coordinate_file=setup.coordinate_file,
                                  max_marker_movement=setup.max_marker_movement, set_defaults=set_defaults)
    run = ScaleRun(setup, factors, results, generic, scaled, placement)
    if write:
        _write_outputs(run, output_dir)
    return run


def output_files(setup: ScaleSetup, output_dir=None) -> list:
    """The files `run_scale_setup(setup, output_dir=...)` writes (paths): those the setup names, or
    when it names none, the scaled model under its default name in `output_dir`."""
    if not _named_outputs(setup):
        return [Path(output_dir) / default_output_name(setup)] if output_dir is not None else []
    dest = lambda p: _destination(setup, p, output_dir)  # noqa: E731
    return [dest(p) for p in _named_outputs(setup)]


def _named_outputs(setup: ScaleSetup) -> list:
    """The outputs the setup names for the stages it applies (an unapplied stage's are ignored, as OpenSim does)."""
    scaler = [setup.output_model_file, setup.output_scale_file] if setup.scaler_apply else []
    placer = [setup.output_motion_file, setup.placed_model_file, setup.output_marker_file] if setup.placer_apply else []
    return [p for p in scaler + placer if p is not None]


def _why_nothing(setup: ScaleSetup) -> str:
    scaler = ("the ModelScaler's <output_model_file> and <output_scale_file> are Unassigned" if setup.scaler_apply
              else "the ModelScaler is off (<apply>false</apply>)")
    placer = ("the MarkerPlacer names no output" if setup.placer_apply else
              "the MarkerPlacer is off (<apply>false</apply>: its output files are ignored, as OpenSim ignores them)")
    return f"{scaler} and {placer}"


def default_output_name(setup: ScaleSetup) -> str:
    """The scaled model's file name in an output folder when the setup names no output: the
    ScaleTool's name (the generic model's stem without one) + '_scaled.osim'."""
    stem = setup.name or (Path(setup.model_file).stem if setup.model_file else "model")
    return f"{stem if stem.endswith('_scaled') else stem + '_scaled'}.osim"


def _write_outputs(run: ScaleRun, output_dir) -> None:
    setup = run.setup
    inputs = setup.input_files
    if not _named_outputs(setup):  # with an output folder (else refused before any work): the final model there
        final = run.placement.model if run.placement is not None else run.scaled
        path = contained(Path(output_dir) / default_output_name(setup), [Path(output_dir)], f"{setup.path}: output")
        run.written.append(write_model(final, path, inputs=inputs))
        return
    dest = lambda p: _destination(setup, p, output_dir)  # noqa: E731
    targets = output_files(setup, output_dir)
    if len({Path(p).resolve() for p in targets}) != len(targets):
        raise ConfigError(f"{setup.path}: two outputs have the same file name: {', '.join(str(p) for p in targets)}")
    if setup.scaler_apply:
        if setup.output_model_file is not None:
            run.written.append(write_model(run.scaled, dest(setup.output_model_file), inputs=inputs))
        if setup.output_scale_file is not None:
            run.written.append(write_scale_set(dest(setup.output_scale_file), run.factors, inputs=inputs))
    if run.placement is not None:
        p = run.placement
        if setup.output_motion_file is not None:
            write_coordinates(dest(setup.output_motion_file), p.model, np.array([p.time]), p.q[None], inputs=inputs, name="static pose")
            run.written.append(dest(setup.output_motion_file))
        if setup.placed_model_file is not None:
            run.written.append(write_model(p.model, dest(setup.placed_model_file), inputs=inputs))
        if setup.output_marker_file is not None:
            run.written.append(write_marker_set(dest(setup.output_marker_file), p.model, inputs=inputs))
