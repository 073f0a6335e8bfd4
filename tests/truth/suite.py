"""One synthetic subject end to end: made by OpenSim, calibrated by osimcal, scaled by OpenSim's
ScaleTool + IK, both measured by OpenSim against the truth; and the table of the figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from osimcal.calibration.calibrate import PRIOR_SET_SHARE

from .cases import Case
from .figures import subject_figures
from .subject import make_subject
from .tools import OSIMCAL_BOOTSTRAP, run_opensim, run_osimcal

__all__ = ["subject_in", "run_subject", "format_rows", "pooled"]


def subject_in(case: Case, seed: int, root, *, noise: bool = True, frames: int | None = 60) -> tuple[Path, dict]:
    """(folder, truth) of the subject root/<case>_<seed>[_noiseless]/, made unless already there
    with the same settings."""
    folder = Path(root) / f"{case.name}_{seed}{'' if noise else '_noiseless'}"
    made = folder / "truth.json"
    if made.exists():
        truth = json.loads(made.read_text())
        if truth.get("requested_frames") == frames:
            return folder, truth
    truth = make_subject(case, seed, folder, noise=noise, frames=frames, cache=root)
    truth["requested_frames"] = frames
    made.write_text(json.dumps(truth, indent=1))
    return folder, truth


def run_subject(case: Case, seed: int, root, *, noise: bool = True, frames: int | None = 60,
                bootstrap: int = OSIMCAL_BOOTSTRAP, opensim: bool = True, extra=()) -> dict:
    """Make the subject in root/<case>_<seed>[_noiseless]/, run the tools, return its figures
    (also written there as figures.json)."""
    folder, truth = subject_in(case, seed, root, noise=noise, frames=frames)
    ours = run_osimcal(case, folder, truth, bootstrap=bootstrap, extra=extra)
    theirs = run_opensim(case, folder, truth) if opensim else None
    figures = subject_figures(case, folder, truth, ours, theirs)
    (folder / "figures.json").write_text(json.dumps(figures, indent=1, default=str))
    return figures


def _mm(value) -> str:
    return "-" if value is None else f"{value * 1e3:.2f}"


def format_rows(results: list) -> list[str]:
    """A markdown table, one row per subject: osimcal | OpenSim for each figure."""
    rows = ["| case | seed | noise | length RMS mm (osimcal / OpenSim) | coverage | unmeasured w/ interval | "
            "moved median mm (osimcal / OpenSim) | walk marker RMS mm (osimcal / OpenSim) | worst length mm | "
            "uniform start / true | out-of-sample / in-sample | exit |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        ours, theirs = r["osimcal"], r.get("opensim") or {}
        worst = max(abs(ours["length_errors_m"][n]) for n in r["measured"])
        by_data = [abs(ours["length_errors_m"][n]) for n in r["measured"]
                   if ours.get("prior_pulls", {}).get(n, (1.0,))[0] <= PRIOR_SET_SHARE]
        oos = ours.get("out_of_sample") or {}
        ratio = f"{oos['ratio']:.2f}" if oos.get("ratio") is not None else "-"
        start = f"{ours['uniform_factor']:.4f} / {r['true_uniform_factor']:.4f}" if ours.get("uniform_factor") else "-"
        rows.append(
            f"| {r['case']} | {r['seed']} | {'yes' if r['noise'] else 'no'} | {_mm(ours['length_rms_m'])} / {_mm(theirs.get('length_rms_m'))} | "
            f"{ours['coverage'] * 100:.0f} % ({sum(ours['inside_interval'].values())}/{len(r['measured'])}) | "
            f"{len(ours['unmeasured_with_interval'])}/{len(r['unmeasured'])} | "
            f"{_mm(ours['moved_median_m'])} / {_mm(theirs.get('moved_median_m'))} | "
            f"{_mm(ours['walk_marker_rms_m'])} / {_mm(theirs.get('walk_marker_rms_m'))} | {_mm(worst)} ({_mm(max(by_data, default=None))}) | {start} | {ratio} | "
            f"{ours['exit_code']} |")
    return rows


def pooled(results: list) -> dict:
    """Pooled figures over subjects: length RMS over every measured length, coverage over every
    measured length, median of every moved marker's error, mean walk marker RMS."""
    def tool(name):
        runs = [r for r in results if name in r]
        if not runs:
            return None
        errors = np.concatenate([[r[name]["length_errors_m"][n] for n in r["measured"]] for r in runs])
        moved = np.concatenate([list(r[name]["moved_marker_errors_m"].values()) for r in runs])
        out = {"length_rms_m": float(np.sqrt(np.mean(errors**2))), "moved_median_m": float(np.median(moved)),
               "walk_marker_rms_m": float(np.mean([r[name]["walk_marker_rms_m"] for r in runs]))}
        if name == "osimcal":
            inside = np.concatenate([list(r[name]["inside_interval"].values()) for r in runs])
            out["coverage"] = float(np.mean(inside))
        return out

    return {"subjects": len(results), "osimcal": tool("osimcal"), "opensim": tool("opensim")}
