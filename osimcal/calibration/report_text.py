"""The summary a calibration run prints on stdout: the outcome in one line, errors per trial,
factors and lengths (generic, uniformly scaled, calibrated, with intervals and the truth when
known). The iterations and warnings are not repeated here: they were shown as they happened
(stderr) and are kept in calibration.json and the report."""

from __future__ import annotations

import numpy as np

from ..health import final_errors, loop_iterations
from .geometry import segment_lengths

__all__ = ["format_result", "print_result"]


def _outcome(result) -> str:
    loop = [h for h in result.history if h["iteration"] != "polish"]
    polish = [h for h in result.history if h["iteration"] == "polish"]
    n = loop_iterations(result.history)
    verdict = (f"converged after {n} iteration{'s' if n != 1 else ''}" if result.converged
               else f"not converged after {n} iterations")
    text = (f"calibration: {verdict}; mean marker distance {1000 * loop[0]['mean_error_m']:.2f} mm with the uniformly "
            f"scaled model -> {1000 * loop[-1]['mean_error_m']:.2f} mm (calibration frames)")
    errors = final_errors(_ik_entries(result), result.history)
    after = f", after the polish on {polish[-1]['frames']} frames" if polish else ""
    if errors["static"] and errors["motion_trials"] and errors["motion_m"] is not None:
        text += f" -> {1000 * errors['motion_m']:.2f} mm (every frame of the motion trials{after})"
        if errors["static_m"] is not None:
            text += f"; static trial {errors['static']}: {1000 * errors['static_m']:.2f} mm"
    elif errors["motion_m"] is not None:
        text += f" -> {1000 * errors['motion_m']:.2f} mm (every frame{after})"
    return text


def _ik_entries(result) -> dict:
    """calibration.json's "ik" entries, as much of them as `final_errors` reads."""
    return {name: {"frames": len(r.times), "failed_frames": int(r.failed.sum()), "static": name == result.static,
                   "mean_marker_distance_m": float(np.nanmean(r.errors[~r.failed])) if (~r.failed).any() else None}
            for name, r in result.ik.items()}


def format_result(result, truth_lengths: dict | None = None) -> str:
    """Readable summary of a `CalibrationResult`; with `truth_lengths` (m), their differences."""
    lines = [_outcome(result)]
    for name, r in result.ik.items():
        ok = ~r.failed
        lines.append(f"  {name}: {len(r.times)} frames, mean marker distance {1000 * np.nanmean(r.errors[ok]):.2f} mm, "
                     f"mean RMS {1000 * np.nanmean(r.rms[ok]):.2f} mm" + (f", {int(r.failed.sum())} failed frames" if r.failed.any() else ""))
    lines.append("segment factors (relative to the generic model):")
    for i, b in enumerate(result.generic.bodies):
        value = np.atleast_1d(result.factors[i])
        lines.append(f"  {b.name:<20} " + " ".join(f"{v:.4f}" for v in value))
    intervals = result.uncertainty.get("lengths_m", {})
    generic = segment_lengths(result.generic)
    lines.append(f"segment lengths, joint centre to joint centre (generic: the model as given; uniform: scaled by "
                 f"{result.uniform_factor:.4f}, the start; 95 % intervals "
                 + f"from {result.uncertainty.get('method', 'the posterior')}"
                 + ("" if result.uncertainty.get("resamples") else "; to add resampling, run with --bootstrap 20 (setup files: <bootstrap>)")
                 + "):")
    for name, value in result.lengths.items():
        text = (f"  {name:<26} {1000 * value:7.1f} mm  (generic {1000 * generic[name]:.1f}, "
                f"uniform {1000 * result.generic_lengths[name]:.1f})")
        if name in intervals:
            lo, hi = intervals[name]["ci95"]
            text += f"  95% [{1000 * lo:.1f}, {1000 * hi:.1f}]"
        elif not result.length_table.get(name, {"measured": True})["measured"]:
            text += f"  not measured: follows {result.length_table[name]['follows'] or 'the uniform factor'}"
        if truth_lengths and name in truth_lengths:
            text += f"  truth {1000 * truth_lengths[name]:.1f} (error {1000 * (value - truth_lengths[name]):+.1f})"
        lines.append(text)
    if result.warnings:
        lines.append(f"{len(result.warnings)} warning(s): shown above as they happened, and kept in calibration.json and the report")
    return "\n".join(lines)


def print_result(result, setup=None, truth_lengths=None) -> None:
    print(format_result(result, truth_lengths))
