"""`write_report(outdir)`: read an output folder's files and write report.md, report.html
(self-contained, with its 3D view), report_<table>.csv, report_<plot>.png and the record of its
inputs (report_inputs.json) into it (each atomically; the files of an earlier report that this
one does not write are removed)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from ..atomic import atomic_write
from ..errors import ConfigError, OsimcalError
from ..health import calibration_health, final_errors, loop_iterations, outliers
from . import plots
from .inputs import INPUTS_FILE, inputs_text, recorded_inputs
from .lengths import gather_lengths, read_compare, reference_lengths
from .render import Section, html_page, markdown
from .results import read_results
from .scene import scene_data
from .tables import (Column, Table, bootstrap_table, convergence_table, cross_table, csv_text, factors_table, lengths_table,
                     marker_table, offsets_table, start_table, trial_table)

__all__ = ["write_report", "Report", "PLOT_FILES"]

TABLE_KEYS = ("bootstrap", "calibrations", "convergence", "cross_matrix", "factors", "lengths", "markers", "offsets",
              "start", "trial_errors")
"""The tables a report writes, each as report_<key>.csv."""

PLOT_FILES = {"lengths": "report_lengths.png", "cross": "report_cross_matrix.png", "trials": "report_trial_errors.png",
              "time": "report_error_time.png", "convergence": "report_convergence.png", "markers": "report_markers.png"}


@dataclass
class Report:
    """What `write_report` wrote, and what it found wrong."""

    outdir: Path
    written: list = field(default_factory=list)
    problems: list = field(default_factory=list)
    verdict: dict | None = None  # {"trustworthy": bool, "lines": [why not, cautions]} of the calibrations' health
    reused: list = field(default_factory=list)  # the inputs taken from the previous report's record ("--reference truth=...")


def _overview(results, judged: dict) -> Table:
    columns = [Column("calibration", "calibration"), Column("trials", "trials"), Column("iterations", "loop iterations", "{:d}"),
               Column("converged", "converged"), Column("trustworthy", "trustworthy"),
               Column("final_error_mm", "final mean error, motion trials (mm)", "{:.2f}"),
               Column("static_error_mm", "static trial (mm)", "{:.2f}"),
               Column("uniform_factor", "uniform factor", "{:.4f}"), Column("height_m", "height (m)", "{:.3f}"),
               Column("mass_kg", "mass (kg)", "{:.1f}")]
    rows = []
    for cal in results.calibrations:
        s, inputs = cal.summary, cal.summary.get("inputs") or {}
        history = s.get("iterations") or []
        errors = s.get("final_error") or final_errors(s.get("ik") or {}, history)
        final = errors["motion_m"] if errors.get("motion_m") is not None else (history[-1].get("mean_error_m") if history else None)
        health = judged.get(cal.name)
        rows.append([cal.name, ", ".join(s.get("ik") or {}), loop_iterations(history), "yes" if s.get("converged") else "no",
                     None if health is None else ("yes" if health.get("trustworthy", True) else "NO"),
                     None if final is None else 1000 * final,
                     None if errors.get("static_m") is None else 1000 * errors["static_m"], s.get("uniform_factor"), inputs.get("height_m"),
                     inputs.get("mass_kg")])
    return Table("calibrations", "Calibrations", columns, rows, "From each calibration.json; trials: every trial it ran IK on; iterations: of the loop, "
                 "as the run counts them (the uniform start and the polish are not iterations).")


def verdicts(results) -> dict:
    """{calibration: health verdict}: calibration.json's "health", or judged now for older files."""
    return {c.name: c.summary.get("health") or calibration_health(c.summary) for c in results.calibrations}


def _verdict_section(judged: dict, left_out: dict) -> Section:
    """The report's first section: whether each result can be trusted, and why not."""
    bad = {n: v for n, v in judged.items() if not v.get("trustworthy", True)}
    bullets = [f"{n}: {p}" for n, v in bad.items() for p in v.get("problems") or ["(no reason given)"]]
    bullets += [f"{n}: caution: {c}" for n, v in judged.items() for c in v.get("cautions") or []]
    bullets += [f"{n}: left out of the means across calibrations: {'; '.join(r for r in why if not r.startswith('not trustworthy'))}"
                for n, why in left_out.items() if any(not r.startswith("not trustworthy") for r in why)]
    passed = (f"All {len(judged)} calibration(s) pass the health checks (mean marker distance, change from the "
              "uniform start, segment factors, failed frames).")
    if not bad and not bullets:
        return Section("Verdict", paragraphs=[passed], verdict=True)
    head = (f"NOT TRUSTWORTHY: {len(bad)} of {len(judged)} calibration(s) fail the health checks; "
            "do not use their lengths or motions without checking the reasons below.") if bad else \
        passed + " Remarks:"
    return Section("Verdict", paragraphs=[head], bullets=bullets, verdict=not bad)


def _check_compare(compare: dict, path, lengths) -> None:
    """Every name of a --compare CSV must be a length of the calibrations (the error names the file)."""
    known = {n for label, key in lengths.rows for n in (label, key) if n}
    unknown = sorted(set(compare) - known)
    if unknown:
        raise ConfigError(f"{path}: lengths that no calibration here has: {', '.join(unknown)} (known: {', '.join(sorted(known))})")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "x"


def _unique(name: str, taken: set) -> str:
    """`name` (a file name), suffixed _2, _3 ... before its extension when `taken` has it already
    (compared case-blind, as some file systems do); added to `taken`."""
    stem, dot, ext = name.rpartition(".")
    out, n = name, 1
    while out.lower() in taken:
        n += 1
        out = f"{stem}_{n}{dot}{ext}"
    taken.add(out.lower())
    return out


def _trial_figures(results, problems) -> tuple[dict, dict, dict]:
    """({file: png} joint angles, {file: png} marker-error heat maps, {file: caption}) of each
    calibration's own trials. File names are ASCII slugs of the trial names made unique (trials
    'marche_ü' and 'marche_é' both slug to 'marche'); captions carry the real names."""
    angles, heat, captions, taken = {}, {}, {}, set()
    several = len(results.calibrations) > 1
    heatmaps = plots.ErrorHeatmaps()
    for cal in results.calibrations:
        prefix = f"{_slug(cal.name)}_" if several else ""
        model = cal.calibrated_model(problems) if cal.motions else None
        joint_angles = plots.JointAngles(model) if model is not None else None
        for trial, errors in cal.trials.items():
            title = f"{trial}" + (f" (calibration {cal.name})" if several else "")
            if joint_angles is not None and trial in cal.motions:
                try:
                    png = joint_angles.png(*cal.ik_motion(trial, problems), f"joint angles: {title}")
                except (OsimcalError, OSError, ValueError) as exc:
                    problems.append(f"calibration {cal.name}: no joint angles of {trial}: {exc}")
                    png = None
                if png:
                    name = _unique(f"report_angles_{prefix}{_slug(trial)}.png", taken)
                    angles[name], captions[name] = png, f"joint angles: {title}"
            png = heatmaps.png(errors, f"marker error over time: {title}")
            if png:
                name = _unique(f"report_heatmap_{prefix}{_slug(trial)}.png", taken)
                heat[name], captions[name] = png, f"marker error over time: {title}"
    return angles, heat, captions


OWN_COLUMNS = ("calibrated", "uniform", "generic", "mean", "sd", "reference", "ci95_low", "ci95_high")  # Table 1's LABEL_mm


def _check_references(references: dict, results, lengths, problems: list) -> None:
    """ConfigError for a reference label that is one of Table 1's own columns (`OWN_COLUMNS`, a
    calibration's name); a problem line for a reference model that has none of the lengths."""
    taken = set(OWN_COLUMNS) | {c.name for c in results.calibrations}
    for label, values in references.items():
        if label in taken:
            raise ConfigError(f"--reference {label}=...: the label '{label}' is one of the report's own columns "
                              f"({label}_mm); give the model another label (--reference LABEL=MODEL.osim)")
        if not any(values.get(key, values.get(name)) is not None if key else name in values for name, key in lengths.rows):
            problems.append(f"reference model '{label}' has none of the calibrated lengths (its column is empty): "
                            "is it a model of another kind?")


def _sections(results, compare, compare_path, problems, references):
    lengths = gather_lengths(results, problems)
    if compare:
        _check_compare(compare, compare_path, lengths)
    _check_references(references, results, lengths, problems)
    judged = verdicts(results)
    left_out = outliers(lengths.values, judged)
    tables = {"calibrations": _overview(results, judged),
              "lengths": lengths_table(results, lengths, compare, references, set(left_out)),
              "start": start_table(results), "factors": factors_table(results), "offsets": offsets_table(results),
              "trial_errors": trial_table(results), "convergence": convergence_table(results),
              "markers": marker_table(results), "bootstrap": bootstrap_table(results)}
    if results.has_cross:
        tables["cross_matrix"] = cross_table(results)
    images, angles, heat, captions = {}, {}, {}, {}
    if plots.available():
        drawn = {"lengths": plots.lengths_plot(results, lengths, references), "trials": plots.trial_bars(tables["trial_errors"]),
                 "time": plots.error_time(results), "convergence": plots.convergence(results),
                 "markers": plots.marker_bars(tables["markers"])}
        if "cross_matrix" in tables:
            drawn["cross"] = plots.cross_heatmap(tables["cross_matrix"])
        images = {PLOT_FILES[k]: v for k, v in drawn.items() if v}
        angles, heat, captions = _trial_figures(results, problems)
        images.update(angles)
        images.update(heat)
    else:
        problems.append("matplotlib is not installed: the report has no plots (pip install 'osimcal[plot]')")
    scene = scene_data(results, problems)

    def img(key, caption):
        return [(PLOT_FILES[key], caption)] if PLOT_FILES[key] in images else []

    health = [f"calibration {n}: {p}" for n, v in judged.items() if not v.get("trustworthy", True)
              for p in v.get("problems") or ["not trustworthy"]]
    warnings_ = [f"calibration {c.name}: {w}" for c in results.calibrations for w in c.summary.get("warnings") or []]
    cross = Section("Cross-trial errors (Table 2)", tables=[tables["cross_matrix"]], images=img("cross", "Cross-trial matrix")) \
        if "cross_matrix" in tables else Section("Cross-trial errors (Table 2)", paragraphs=[
            "No cross-trial results in this folder (run 'osimcal calibrate MODEL TRIAL1 TRIAL2 ... --cross -o OUTDIR')."])
    boot = tables["bootstrap"]
    sections = [
        _verdict_section(judged, left_out),
        Section("Calibrations", paragraphs=[f"Output folder: {results.outdir.resolve()}"], tables=[tables["calibrations"]]),
        Section("Problems", bullets=health + problems or ["none"]),
        Section("3D view", viewer=True, paragraphs=[
            "The calibrated model posed over each trial (its IK motion): meshes, skeleton (joint centre to joint centre), "
            "the model's markers (pink) and the measured ones (blue), joined by grey lines."]),
        Section("Segment lengths (Table 1)", tables=[tables["lengths"]],
                images=img("lengths", "Segment lengths (mm), each named once; right: the difference, with 95 % intervals")),
        Section("Uniform start against the calibrated model", tables=[tables["start"]]),
        Section("Calibrated segment factors", tables=[tables["factors"]]),
        Section("Calibrated marker offsets", tables=[tables["offsets"]] if tables["offsets"].rows else [],
                paragraphs=[] if tables["offsets"].rows else ["No marker was calibrated (no uncertain marker)."]),
        Section("Joint angles over time", images=[(name, captions[name]) for name in angles],
                paragraphs=[] if angles else ["No joint angles: no IK motion (<trial>_ik.mot) with a readable calibrated model."]),
        Section("Marker error over time", images=img("time", "Mean marker error per frame, each trial on its own time axis")
                + [(name, captions[name]) for name in heat]),
        cross,
        Section("Marker error per trial (Figure 3)", tables=[tables["trial_errors"]],
                images=img("trials", "Mean ± SD of the marker error per trial (the whisker stops at 0)")),
        Section("Convergence", tables=[tables["convergence"]], images=img("convergence", "Mean error per iteration")),
        Section("Per-marker errors", tables=[tables["markers"]], images=img("markers", "Per-marker mean error")),
        Section("Bootstrap intervals", tables=[boot] if boot.rows else [],
                paragraphs=[] if boot.rows else ["No bootstrap in these calibrations (calibrate with --bootstrap B)."]),
        Section("Calibration warnings", bullets=warnings_ or ["none"]),
    ]
    return sections, tables, images, scene


def _own_files(outdir: Path) -> set:
    """The files in `outdir` named as a report names its tables and plots (another file named
    report_*, such as a user's report_reference.csv, is not the report's to delete)."""
    names = {f"report_{key}.csv" for key in TABLE_KEYS} | set(PLOT_FILES.values()) | {INPUTS_FILE}
    per_trial = [p for p in outdir.glob("report_*.png") if p.name.startswith(("report_angles_", "report_heatmap_"))]
    return {outdir / name for name in names if (outdir / name).exists()} | set(per_trial)


def write_report(outdir, *, compare=None, references=None, recorded: bool = True) -> Report:
    """Write the report of the calibrations in `outdir`; `compare`: a CSV of reference lengths
    (see `osimcal.report.lengths.read_compare`) for epsilon_n, every name a length of the
    calibrations (ConfigError naming the file otherwise); `references`: {label: .osim} models
    whose lengths are shown side by side (a scaled model of OpenSim's, a true subject). Both are
    recorded in the folder (report_inputs.json); with `recorded`, those not given are the ones
    the folder's previous report recorded, so that a rerun gives the same report.
    Everything is rendered before the first file is written; a folder without a readable
    calibration is an OsimcalError giving the causes, and nothing there is written or removed."""
    outdir = Path(outdir)
    results = read_results(outdir)
    if not results.calibrations:
        raise OsimcalError(f"{outdir}: no calibration results to report (nothing written): " + "; ".join(results.problems))
    old_references, old_compare, problems = recorded_inputs(outdir, references=recorded and not references,
                                                            compare=recorded and not compare)
    reused = [f"--reference {label}={path}" for label, path in old_references.items()]
    reused += [f"--compare {old_compare}"] if old_compare else []
    references, compare = references or old_references, compare or old_compare
    reference = read_compare(compare) if compare else None
    models = reference_lengths(references)
    problems += list(results.problems) + [p for c in results.calibrations for p in c.problems]
    report = Report(outdir, reused=reused)
    sections, tables, images, scene = _sections(results, reference, compare, problems, models)
    verdict = sections[0]
    report.verdict = {"trustworthy": verdict.verdict, "lines": list(verdict.bullets)}
    title = f"osimcal calibration report: {outdir.resolve().name}"
    inputs = ([compare] if compare else []) + list(references.values())
    outputs = {outdir / "report.md": markdown(title, sections),
               outdir / "report.html": html_page(title, sections, images, scene=scene),
               outdir / INPUTS_FILE: inputs_text(outdir, references, compare)}
    outputs.update({outdir / f"report_{t.key}.csv": csv_text(t) for t in tables.values()})
    for path, text in outputs.items():
        with atomic_write(path, inputs=inputs) as handle:
            handle.write(text)
        report.written.append(path)
    for name, data in images.items():
        with atomic_write(outdir / name, "wb", inputs=inputs) as handle:
            handle.write(data)
        report.written.append(outdir / name)
    keep = {Path(p).resolve() for p in [*report.written, *inputs]}
    for path in _own_files(outdir):
        if path.resolve() not in keep:
            path.unlink(missing_ok=True)  # left by an earlier report of this folder
    report.problems = problems
    return report
