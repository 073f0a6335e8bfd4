"""The text a calibration run prints: iterations, errors, factors, lengths (with intervals)."""

from __future__ import annotations

import numpy as np

__all__ = ["format_result", "print_result"]


def format_result(result, truth_lengths: dict | None = None) -> str:
    """Readable summary of a `CalibrationResult`; with `truth_lengths` (m), their differences."""
    lines = ["calibration:"]
    for h in result.history:
        change = "" if h["criterion"] is None else f"  (change {100 * h['criterion']:.1f} %)"
        label = f"iteration {h['iteration']}" if h["iteration"] != "polish" else f"polish ({h['frames']} frames)"
        lines.append(f"  {label}: mean marker distance {1000 * h['mean_error_m']:.2f} mm{change}")
    lines.append("  converged (change < tolerance)" if result.converged else "  not converged")
    for name, r in result.ik.items():
        ok = ~r.failed
        lines.append(f"  {name}: {len(r.times)} frames, mean marker distance {1000 * np.nanmean(r.errors[ok]):.2f} mm, "
                     f"mean RMS {1000 * np.nanmean(r.rms[ok]):.2f} mm" + (f", {int(r.failed.sum())} failed frames" if r.failed.any() else ""))
    lines.append("segment factors (relative to the generic model):")
    for i, b in enumerate(result.generic.bodies):
        value = np.atleast_1d(result.factors[i])
        lines.append(f"  {b.name:<20} " + " ".join(f"{v:.4f}" for v in value))
    intervals = result.uncertainty.get("lengths_m", {})
    lines.append("segment lengths (joint centre to joint centre)"
                 + (":" if intervals else "; for 95 % intervals, run with --bootstrap 20 (setup files: <bootstrap>):"))
    for name, value in result.lengths.items():
        text = f"  {name:<34} {1000 * value:8.1f} mm (generic {1000 * result.generic_lengths[name]:.1f})"
        if name in intervals:
            lo, hi = intervals[name]["ci95"]
            text += f"  95% [{1000 * lo:.1f}, {1000 * hi:.1f}]"
        if truth_lengths and name in truth_lengths:
            text += f"  truth {1000 * truth_lengths[name]:.1f} (error {1000 * (value - truth_lengths[name]):+.1f})"
        lines.append(text)
    for w in result.warnings:
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def print_result(result, setup=None, truth_lengths=None) -> None:
    print(format_result(result, truth_lengths))
