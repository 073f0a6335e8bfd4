"""The figures of issue #14 for one synthetic subject: the two tools' outputs measured by OpenSim
against the truth.

Measured lengths: 'P->C' lengths whose parent body P carries a marker of the trials and has its
own factor in the subject (not one shared with another body, see `Case.shared_factors`).
Unmeasured lengths: those whose parent carries no marker (the data cannot see them; osimcal must
give them no interval of its own).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .cases import Case
from .measure import joint_lengths, marker_locations, marker_rms
from .paths import resolve

__all__ = ["length_classes", "intervals", "prior_pulls", "subject_figures", "true_uniform_factor"]


def length_classes(case: Case, truth: dict, names) -> tuple[list, list]:
    """(measured, unmeasured) length names (see module docstring)."""
    carrying = set(truth["marker_bodies"].values())
    parent = {n: n.split("->")[0] for n in names}
    measured = [n for n in names if parent[n] in carrying and parent[n] not in case.shared_factors]
    unmeasured = [n for n in names if parent[n] not in carrying]
    return measured, unmeasured


def intervals(calibration: dict) -> dict:
    """{length: (low, high) m} of the 95 % intervals osimcal gives (none for lengths marked not
    measured)."""
    table = calibration.get("lengths") or {}
    out = {}
    for name, stats in (calibration.get("uncertainty") or {}).get("lengths_m", {}).items():
        if "ci95" in stats:
            out[name] = tuple(stats["ci95"])
    for name, entry in table.items() if isinstance(table, dict) else ():
        if not isinstance(entry, dict):
            continue
        if entry.get("measured") is False:
            out.pop(name, None)
        elif entry.get("ci95_m") or entry.get("ci95"):
            out[name] = tuple(entry.get("ci95_m") or entry.get("ci95"))
    return out


def prior_pulls(calibration: dict) -> dict:
    """{length: (the priors' share of its posterior variance, 1.96 x the priors' part of its SD m)}
    of the lengths osimcal measured: how far the priors alone can pull a length (`prior_share`)."""
    out = {}
    for name, entry in (calibration.get("lengths") or {}).items():
        if entry.get("measured") and "prior_share" in entry:
            out[name] = (entry["prior_share"], 1.96 * np.sqrt(entry["prior_share"]) * entry["sd_m"])
    return out


def true_uniform_factor(true_lengths: dict, generic_lengths: dict, names) -> float:
    """The one factor that best scales the generic lengths to the true ones (least squares)."""
    t = np.array([true_lengths[n] for n in names])
    g = np.array([generic_lengths[n] for n in names])
    return float(t @ g / (g @ g))


def _location_errors(truth_locations: dict, locations: dict, names) -> dict:
    return {n: float(np.linalg.norm(locations[n][1] - truth_locations[n][1])) for n in names if n in locations}


def _tool_figures(tool: dict, truth_lengths, truth_locations, measured, moved, walk) -> dict:
    lengths = joint_lengths(tool["model"])
    errors = {n: lengths[n] - truth_lengths[n] for n in truth_lengths}
    moved_errors = _location_errors(truth_locations, marker_locations(tool["model"]), moved)
    return {
        "lengths_m": lengths,
        "length_errors_m": errors,
        "length_rms_m": float(np.sqrt(np.mean([errors[n] ** 2 for n in measured]))),
        "moved_marker_errors_m": moved_errors,
        "moved_median_m": float(np.median(list(moved_errors.values()))),
        "walk_marker_rms_m": marker_rms(tool["model"], tool["motion"], walk),
        "seconds": tool["seconds"],
    }


def subject_figures(case: Case, folder, truth: dict, osimcal_run: dict, opensim_run: dict | None = None) -> dict:
    """Every figure of one subject, for osimcal and (when run) OpenSim; lengths in m."""
    folder = Path(folder)
    truth_lengths = joint_lengths(folder / "truth.osim")
    generic_lengths = joint_lengths(resolve(case.model))
    truth_locations = marker_locations(folder / "truth.osim")
    measured, unmeasured = length_classes(case, truth, truth_lengths)
    moved = list(truth["moved_markers"])
    walk = folder / "walk.trc"
    calibration = json.loads(Path(osimcal_run["calibration"]).read_text()) if Path(osimcal_run["calibration"]).exists() else {}
    ours = _tool_figures(osimcal_run, truth_lengths, truth_locations, measured, moved, walk)
    given = intervals(calibration)
    inside = {n: bool(n in given and given[n][0] <= truth_lengths[n] <= given[n][1]) for n in measured}
    ours.update({
        "exit_code": osimcal_run["exit_code"],
        "intervals_m": given,
        "inside_interval": inside,
        "coverage": float(np.mean(list(inside.values()))),
        "unmeasured_with_interval": [n for n in unmeasured if n in given],
        "prior_pulls": prior_pulls(calibration),
        "warnings": calibration.get("warnings", []),
        "uniform_factor": calibration.get("uniform_factor"),
        "out_of_sample": calibration.get("out_of_sample"),
    })
    out = {
        "case": case.name, "seed": truth["seed"], "noise": truth["noise"],
        "measured": measured, "unmeasured": unmeasured,
        "true_lengths_m": truth_lengths, "generic_lengths_m": generic_lengths,
        "true_uniform_factor": true_uniform_factor(truth_lengths, generic_lengths, measured),
        "osimcal": ours,
    }
    if opensim_run is not None:
        out["opensim"] = _tool_figures(opensim_run, truth_lengths, truth_locations, measured, moved, walk)
    return out
