"""Files of a calibration: the calibrated .osim, a copy in Geometry/ of the meshes it uses (those
that can be found), per-trial IK .mot and marker-error .sto, and calibration.json (inputs, seed,
frames used, every iteration, factors, lengths, offsets with their intervals, warnings).
Everything is written to temporary files, then renamed; a half-finished run leaves no partial
file in the output folder.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from ..errors import OsimcalWarning
from ..health import calibration_health, final_errors, median_tilt, off_markers_and_frames, undetermined_counts
from ..ik import write_ik_outputs
from ..mesh.lookup import copy_model_meshes
from ..model.parse import model_element, model_from_tree
from ..model.xmlutil import child, elements
from ..model.write import write_model
from ..output_folder import API, claim_output_folder
from ..validate import check_trial_names
from .calibrate import PRIOR_SET_SHARE, CalibrationResult
from .geometry import location_in_frame, segment_lengths
from .setup import setup_inputs, write_setup

__all__ = ["calibrated_document_model", "write_calibration", "write_calibration_files", "result_summary"]


def _factor(value):
    """A body's factor as JSON/scale_model want it: a number, or [x, y, z] per axis."""
    value = np.asarray(value, dtype=float)
    return float(value) if value.ndim == 0 else [float(v) for v in value]


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def calibrated_document_model(result: CalibrationResult, *, mass=None, preserve_mass_distribution: bool = True):
    """The calibrated model with its XML document: the generic model scaled by OpenSim's rules
    with each segment's factor on its three axes, then the markers moved to their calibrated
    locations in their bodies, written in their frames as OpenSim's rules scaled those (an offset
    frame on a rotated offset frame is scaled in its parent's axes, not the body's). Its kinematics
    are checked against the calibration's own (1e-9 m)."""
    from ..scaling.rules import scale_model

    generic = result.generic
    factors = {b.name: _factor(result.factors[i]) for i, b in enumerate(generic.bodies)}
    scaled = scale_model(generic, factors, mass=mass, preserve_mass_distribution=preserve_mass_distribution)
    tree = scaled.document
    model_el = model_element(tree)
    locations = {m.name: location_in_frame(scaled.frames[m.frame].X_B_F, m.location_in_body) for m in result.model.markers}
    for marker in elements(child(child(model_el, "MarkerSet"), "objects")):
        name = marker.get("name")
        if name in locations:
            loc = child(marker, "location")
            loc.text = _fmt(locations[name])
    calibrated = model_from_tree(tree, generic.path)
    q = np.array([generic.default_q])
    gap = np.abs(calibrated.marker_positions(q) - result.model.marker_positions(q)).max() if generic.markers else 0.0
    if gap > 1e-9:
        raise AssertionError(f"internal: the written model's markers differ from the calibrated kinematics by {gap:.2e} m")
    return calibrated


def result_summary(result: CalibrationResult, *, inputs: dict | None = None) -> dict:
    """calibration.json content (plain data)."""
    model = result.generic
    ik = {name: {"frames": int(len(r.times)), "failed_frames": int(r.failed.sum()),
                 "mean_marker_distance_m": float(np.nanmean(r.errors[~r.failed])) if (~r.failed).any() else None,
                 "mean_rms_m": float(np.nanmean(r.rms[~r.failed])) if (~r.failed).any() else None,
                 "root_body": r.root_body, "root_tilt_deg": median_tilt(r), "empty_frames": list(r.empty_frames),
                 "undetermined": undetermined_counts(r), "off": off_markers_and_frames(r), "static": name == result.static}
          for name, r in result.ik.items()}
    offsets = {}
    for i, m in enumerate(model.markers):
        if np.any(result.displacements[i]):
            offsets[m.name] = {"body": model.bodies[m.body].name if m.body >= 0 else "ground",
                               "displacement_m": [float(v) for v in result.displacements[i]],
                               "location_m": [float(v) for v in result.model.markers[i].location]}
    markers = {m.name: result.markers[m.name].summary(result.displacements[i]) for i, m in enumerate(model.markers)
               if m.name in result.markers}
    lengths = {}
    intervals = result.uncertainty.get("lengths_m", {})
    for name, entry in result.length_table.items():
        row = {"length_m": entry["length_m"], "uniform_m": result.generic_lengths[name], "measured": entry["measured"],
               "reason": entry["reason"]}
        if entry["measured"] and name in intervals:
            share = intervals[name]["prior_share"]
            row.update(sd_m=intervals[name]["std"], ci95=intervals[name]["ci95"], prior_share=share,
                       measured_by="the priors" if share > PRIOR_SET_SHARE else "the data")
        elif not entry["measured"]:
            row["follows"] = entry["follows"]
        lengths[name] = row
    summary = {
        "inputs": inputs or {},
        "uniform_factor": result.uniform_factor,
        "start": result.start,
        "converged": result.converged,
        "iterations": result.history,
        "frames_used": [{"trial": t, "frame": f, "time_s": s} for t, f, s in result.frames_used],
        "factors": {b.name: _factor(result.factors[i]) for i, b in enumerate(model.bodies)},
        "segment_lengths_m": result.lengths,
        "generic_segment_lengths_m": segment_lengths(model),  # the model as given
        "uniform_segment_lengths_m": result.generic_lengths,  # the uniformly scaled start
        "lengths": lengths,
        "marker_offsets": offsets,
        "markers": markers,
        "noise_sd_m": result.noise_sd,
        "out_of_sample": result.out_of_sample,
        "anthropometry": result.anthropometry,
        "uncertainty": result.uncertainty,
        "undetermined": result.undetermined,
        "ik": ik,
        "final_error": final_errors(ik, result.history),
        "stage_frames": result.stage_frames,
        "warnings": list(result.warnings),
    }
    return {"health": calibration_health(summary), **summary}


def write_calibration(result: CalibrationResult, outdir, *, inputs: dict | None = None, input_files=(), mass=None,
                      model_name: str | None = None, overwrite: bool = False) -> list[Path]:
    """Write every output of a calibration into `outdir` as the CLI's `calibrate -o` does (Python
    API); returns the paths written. `outdir` must be new or empty: one holding a previous run is
    replaced (that whole run; files it did not write are kept) only with `overwrite`, and any
    other non-empty folder is refused (ConfigError, before anything is written). The result's input
    files (model, trials, static: `result.setup`, the trials' IK) and `input_files` are never
    overwritten. A result whose inputs were files records them in calibration.json and
    setup_calibrate.xml (so a rerun or a report finds them), and its mass scales the model, unless
    `inputs` / `mass` are given; any other result writes no setup_calibrate.xml, and a warning says why."""
    outdir = Path(outdir)
    check_trial_names(result.ik)  # before the folder is made
    protected = _input_files(result, input_files)
    with claim_output_folder(outdir, overwrite=overwrite, inputs=protected, words=API) as staging:
        written = write_calibration_files(result, staging, inputs=inputs, input_files=input_files, mass=mass,
                                          model_name=model_name)
    if result.setup is None:
        why = ("the model was built in memory" if result.generic.path is None
               else "the trials were given as MarkerTrajectories or named in a dict, not as a list of trial files")
        warnings.warn(f"{outdir}: no setup_calibrate.xml written: {why}, so there is no trial file a rerun "
                      "(osimcal calibrate --setup) could read; calibration.json records the run", OsimcalWarning, stacklevel=2)
    return [outdir / Path(p).relative_to(staging) for p in written]


def _input_files(result: CalibrationResult, input_files=()) -> list:
    """The files a calibration's outputs must never replace: `input_files`, the setup's files, the
    generic model's, and those its trials' IK were computed from."""
    files = [*input_files, *(setup_inputs(result.setup)[1] if result.setup is not None else ()), result.generic.path]
    return [p for p in files + [f for r in result.ik.values() for f in r.inputs] if p is not None]


def write_calibration_files(result: CalibrationResult, outdir, *, inputs: dict | None = None, input_files=(), mass=None,
                            model_name: str | None = None) -> list[Path]:
    """`write_calibration` into a folder already taken for this run (`claim_output_folder`: the
    CLI's staging folder), with no check of what is there; the trials' names are checked
    (`check_trial_names`), so that no file lands outside `outdir`."""
    outdir = Path(outdir)
    check_trial_names(result.ik)
    outdir.mkdir(parents=True, exist_ok=True)
    setup = result.setup
    if setup is not None:
        recorded = setup_inputs(setup)[0]
        inputs = recorded if inputs is None else inputs
        mass = setup.mass if mass is None else mass
    input_files = _input_files(result, input_files)
    stem = model_name or (Path(result.generic.path).stem if result.generic.path else "model")
    written = []
    calibrated = calibrated_document_model(result, mass=mass)
    written.append(write_model(calibrated, outdir / f"{stem}_calibrated.osim", inputs=input_files))
    written += copy_model_meshes(result.generic, outdir)  # the calibrated model renders from outdir
    for name, r in result.ik.items():
        written += write_ik_outputs(result.model, r, outdir / f"{name}_ik.mot", outdir / f"{name}_marker_errors.sto",
                                    inputs=input_files)
    summary = result_summary(result, inputs=inputs)
    path = outdir / "calibration.json"
    with atomic_write(path, inputs=input_files) as handle:
        json.dump(summary, handle, indent=2)
    written.append(path)
    if setup is not None:
        written.append(write_setup(dataclasses.replace(setup, results_directory=outdir), outdir / "setup_calibrate.xml",
                                   inputs=input_files))
    return written
