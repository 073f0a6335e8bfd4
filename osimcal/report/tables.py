"""The report's tables, computed from `Results` (the files of an output folder).

Units: lengths and marker errors in mm, sigma_n and epsilon_n in %. Each `Table` is written as
``report_<key>.csv`` (full precision, empty cells where a value is undefined) and shown in the
Markdown and HTML reports (rounded).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from .lengths import repeatability

__all__ = ["Column", "Table", "lengths_table", "start_table", "factors_table", "offsets_table", "cross_table", "trial_table",
           "convergence_table", "marker_table", "bootstrap_table", "csv_text", "marker_means"]


@dataclass(frozen=True)
class Column:
    key: str  # CSV header
    label: str  # shown in the report
    fmt: str | None = None  # format of a number, e.g. "{:.1f}"; None: text


@dataclass
class Table:
    key: str
    title: str
    columns: list
    rows: list
    note: str = ""
    highlight_diagonal: bool = False

    def cell(self, value, column: Column) -> str:
        if value is None or (isinstance(value, float) and not np.isfinite(value)):
            return "–"
        return column.fmt.format(value) if column.fmt and not isinstance(value, str) else str(value)


def csv_text(table: Table) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([c.key for c in table.columns])
    for row in table.rows:
        writer.writerow(["" if v is None else (f"{v:.6f}" if isinstance(v, float) else v) for v in row])
    return out.getvalue()


def _mm(value):
    return None if value is None else 1000.0 * value


def _pct(value):
    return None if value is None else 100.0 * value


def lengths_table(results, lengths, compare: dict | None = None, references: dict | None = None, excluded=()) -> Table:
    """Table 1: one row per length (`LengthRows`, each named once), one column per calibration (mm);
    one calibration: its 95 % interval, the uniform start and the generic model beside it; several:
    mean, SD and sigma_n over the calibrations not `excluded` (outliers, untrustworthy ones); then
    epsilon_n against `compare` and a column per reference model ({label: {name: m}}, with the
    difference for one calibration)."""
    names = [c.name for c in results.calibrations]
    kept = [n for n in names if n not in excluded]
    one = len(names) == 1
    intervals = one and bool(lengths.intervals.get(names[0]))
    status = one and bool(lengths.status.get(names[0]))
    columns = [Column("length", "length"), Column("segment", "segment (parent->child)")]
    columns += [Column(f"{n}_mm", f"{n} (mm)" if not one else "calibrated (mm)", "{:.1f}") for n in names]
    if intervals:
        columns += [Column("ci95_low_mm", "95% low (mm)", "{:.1f}"), Column("ci95_high_mm", "95% high (mm)", "{:.1f}")]
    if status:
        columns.append(Column("determined", "determined"))
    if one:
        columns += [Column("uniform_mm", "uniform start (mm)", "{:.1f}"), Column("generic_mm", "generic (mm)", "{:.1f}")]
    else:
        columns += [Column("mean_mm", "mean (mm)", "{:.1f}"), Column("sd_mm", "SD (mm)", "{:.2f}"),
                    Column("sigma_n_pct", "σn (%)", "{:.2f}")]
    if compare:
        columns += [Column("reference_mm", "reference (mm)", "{:.1f}"), Column("epsilon_n_pct", "εn (%)", "{:.2f}")]
    references = references or {}
    for label in references:
        columns.append(Column(f"{label}_mm", f"{label} (mm)", "{:.1f}"))
        if one:
            columns.append(Column(f"minus_{label}_mm", f"calibrated − {label} (mm)", "{:+.1f}"))
    rows = []
    for label, key in lengths.rows:
        row_values = [lengths.values[n].get(label) for n in names]
        row = [label, key if key and key != label else "", *(_mm(v) for v in row_values)]
        if intervals:
            low, high = lengths.intervals[names[0]].get(label, (None, None))
            row += [_mm(low), _mm(high)]
        if status:
            row.append(lengths.status[names[0]].get(label))
        if one:
            generic = lengths.generic[names[0]].get(label)
            factor = lengths.uniform[names[0]]
            row += [_mm(None if generic is None or factor is None else generic * factor), _mm(generic)]
        ref = None if not compare else compare.get(label, compare.get(key))
        stats = repeatability([lengths.values[n].get(label) for n in kept], ref)
        if not one:
            row += [_mm(stats["mean"]), _mm(stats["sd"]), _pct(stats["sigma_n"])]
        if compare:
            row += [_mm(ref), _pct(stats["epsilon_n"])]
        for values in references.values():
            value = values.get(key, values.get(label)) if key else values.get(label)
            row.append(_mm(value))
            if one:
                row.append(None if value is None or row_values[0] is None else _mm(row_values[0] - value))
        rows.append(row)
    note = ("Named lengths: joint centre to joint centre of each calibrated model (default pose); a segment: from its "
            "proximal joint centre to its child's ('parent->child'); a named length that is a segment's is one row.")
    note += (" The uniform start is the generic model scaled by height (the calibration's first model)." if one else
             " σn = SD/mean across calibrations (SD with n-1).")
    if intervals:
        note += (" 95 % interval: the calibration's (calibration.json, uncertainty.method): the posterior, or the bootstrap's"
                 " if it ran, widened by the marker noise's share that follows the pose (uncertainty.skin).")
    if compare:
        note += " εn = mean over calibrations of |L − L_ref| / L_ref."
    if excluded:
        note += f" Left out of mean, SD, σn and εn (outliers, see Verdict): {', '.join(sorted(excluded))}."
    return Table("lengths", "Segment lengths (Table 1 form)", columns, rows, note)


def start_table(results) -> Table:
    """The uniformly scaled start against the calibrated result: the mean marker distance on the
    calibration frames before and after, and over every frame of every trial at the end."""
    columns = [Column("calibration", "calibration"), Column("uniform_factor", "uniform factor", "{:.4f}"),
               Column("uniform_mm", "uniform start (mm)", "{:.2f}"), Column("calibrated_mm", "calibrated (mm)", "{:.2f}"),
               Column("final_mm", "final IK, every frame of the motion trials (mm)", "{:.2f}"), Column("out_of_sample_mm", "out of sample (mm)", "{:.2f}")]
    rows = []
    for cal in results.calibrations:
        history = [h for h in cal.summary.get("iterations") or [] if h.get("iteration") != "polish"]
        static = {n for n, e in (cal.summary.get("ik") or {}).items() if e.get("static")}
        samples = [e.samples for n, e in cal.trials.items() if e is not None and e.usable and (n not in static or len(cal.trials) == 1)]
        final = float(np.concatenate(samples).mean()) if samples else None
        oos = (cal.summary.get("out_of_sample") or {}).get("out_of_sample_mean_m")
        rows.append([cal.name, cal.summary.get("uniform_factor"), _mm(history[0].get("mean_error_m")) if history else None,
                     _mm(history[-1].get("mean_error_m")) if history else None, _mm(final), _mm(oos)])
    note = ("Mean marker distance: on the calibration frames with the uniformly scaled model (iteration 0) and after the "
            "last iteration; over every frame of the calibration's own motion trials with the final model (from the .sto "
            "files; the static trial's frames, one pose, are left out); "
            "out of sample: on data the calibration did not fit, when calibration.json has it.")
    return Table("start", "Uniform start against the calibrated model", columns, rows, note)


def factors_table(results) -> Table:
    """The calibrated factor of every body (relative to the generic model), per axis when per-axis,
    with its bootstrap 95 % interval when there is one."""
    columns = [Column("calibration", "calibration"), Column("body", "body"), Column("axis", "axis"),
               Column("factor", "factor", "{:.4f}"), Column("ci95_low", "95% low", "{:.4f}"), Column("ci95_high", "95% high", "{:.4f}"),
               Column("relative_to_uniform", "× uniform start", "{:.4f}")]
    rows = []
    for cal in results.calibrations:
        boot = (cal.summary.get("uncertainty") or {}).get("factors") or {}
        uniform = cal.summary.get("uniform_factor")
        for body, value in (cal.summary.get("factors") or {}).items():
            per_axis = isinstance(value, list)
            for axis, v in zip("xyz" if per_axis else [""], value if per_axis else [value]):
                ci = (boot.get(body, {}).get(axis) if per_axis else boot.get(body)) or {}
                low, high = ci.get("ci95", (None, None))
                rows.append([cal.name, body, axis or "all", float(v), low, high, float(v) / uniform if uniform else None])
    note = ("Factor of each body relative to the generic model (OpenSim's scale factors); × uniform start: relative to the "
            "height-scaled start. Bodies without an interval follow their parent's factor or were not resampled.")
    return Table("factors", "Calibrated segment factors", columns, rows, note)


def offsets_table(results) -> Table:
    """Every calibrated marker offset: its body, class and prior (calibration.json's "markers",
    when present), the displacement from the generic position (mm) and its interval."""
    columns = [Column("calibration", "calibration"), Column("marker", "marker"), Column("body", "body"), Column("class", "class"),
               Column("prior_sigma_mm", "prior σ (mm)", "{:.1f}"), Column("free_axes", "free axes"), Column("source", "source"),
               Column("dx_mm", "dx (mm)", "{:+.1f}"), Column("dy_mm", "dy (mm)", "{:+.1f}"), Column("dz_mm", "dz (mm)", "{:+.1f}"),
               Column("distance_mm", "|d| (mm)", "{:.1f}"), Column("ci95_mm", "95% half-width (mm)", "{:.1f}")]
    rows = []
    for cal in results.calibrations:
        offsets = cal.summary.get("marker_offsets") or {}
        priors = cal.summary.get("markers") or {}
        declared = ((cal.summary.get("inputs") or {}).get("options") or {}).get("uncertain") or {}
        boot = (cal.summary.get("uncertainty") or {}).get("offsets_m") or {}
        for name in list(offsets) + [n for n in priors if n not in offsets and priors[n].get("free_axes")]:
            entry, prior = offsets.get(name, {}), priors.get(name, {})
            d = entry.get("displacement_m") or prior.get("offset_m") or [0.0, 0.0, 0.0]
            halves = [(s["ci95"][1] - s["ci95"][0]) / 2 for k, s in boot.items() if k.split(".")[0] == name and s.get("ci95")]
            rows.append([cal.name, name, entry.get("body", prior.get("body")), prior.get("class"), _mm(prior.get("sigma_m")),
                         prior.get("free_axes") or declared.get(name),
                         prior.get("source"), *(_mm(v) for v in d), _mm(float(np.linalg.norm(d))), _mm(max(halves)) if halves else None])
    note = ("Displacement of each uncertain marker from its generic position, in its body's frame (mm); class, prior σ and "
            "source from calibration.json's marker priors when it has them; 95 % half-width: the widest axis's.")
    return Table("offsets", "Calibrated marker offsets", columns, rows, note)


def cross_table(results) -> Table:
    """Table 2: mean marker error (mm) of each motion trial (column) with each calibration's model (row)."""
    trials = results.motion_trials()
    columns = [Column("calibration", "calibration \\ motion")] + [Column(f"{t}_mm", t, "{:.2f}") for t in trials]
    rows = []
    for cal in results.calibrations:
        cells = []
        for t in trials:
            e = cal.errors_of(t)
            cells.append(_mm(e.stats()["mean"]) if e is not None else None)
        rows.append([cal.name, *cells])
    note = ("Mean marker distance (mm) over all markers and frames (failed frames left out). Rows: the trial the model "
            "was calibrated on; columns: the trial reconstructed. The diagonal is each calibration's own IK.")
    return Table("cross_matrix", "Cross-trial mean marker error (Table 2 form)", columns, rows, note, highlight_diagonal=True)


def _error_rows(results):
    for cal in results.calibrations:
        for source, entries in (("own", cal.trials), ("cross", cal.cross)):
            for trial, e in entries.items():
                if source == "cross" and trial in cal.trials:
                    continue
                yield cal, trial, source, e


def trial_table(results) -> Table:
    """Figure 3 numbers: per calibration and trial, mean ± SD (and RMS, max) of the marker error."""
    columns = [Column("calibration", "calibration"), Column("trial", "trial"), Column("ik", "IK"),
               Column("frames", "frames", "{:d}"), Column("failed_frames", "failed", "{:d}"),
               Column("mean_mm", "mean (mm)", "{:.2f}"), Column("sd_mm", "SD (mm)", "{:.2f}"),
               Column("rms_mm", "RMS (mm)", "{:.2f}"), Column("max_mm", "max (mm)", "{:.1f}")]
    rows = []
    for cal, trial, source, e in _error_rows(results):
        if e is None:
            rows.append([cal.name, trial, source, None, None, None, None, None, None])
            continue
        s = e.stats()
        rows.append([cal.name, trial, source, len(e.times), int(e.failed.sum()), _mm(s["mean"]), _mm(s["sd"]),
                     _mm(s["rms"]), _mm(s["max"])])
    note = "Over every marker distance of the frames whose IK did not fail (SD with n-1). 'cross': IK with another trial's model."
    return Table("trial_errors", "Marker error per trial (Figure 3 form)", columns, rows, note)


def convergence_table(results) -> Table:
    columns = [Column("calibration", "calibration"), Column("iteration", "iteration"),
               Column("mean_error_mm", "mean error (mm)", "{:.2f}"), Column("change_pct", "change (%)", "{:.1f}")]
    rows = []
    for cal in results.calibrations:
        for h in cal.summary.get("iterations") or []:
            rows.append([cal.name, str(h.get("iteration")), _mm(h.get("mean_error_m")), _pct(h.get("criterion"))])
    note = "Mean marker distance on the calibration frames after each iteration (from calibration.json)."
    return Table("convergence", "Convergence of each calibration", columns, rows, note)


def marker_means(cal) -> dict:
    """{marker: mean distance (m)} pooled over the calibration's own trials."""
    pooled: dict = {}
    for e in cal.trials.values():
        if e is None:
            continue
        rows = e.errors[~e.failed]
        for k, name in enumerate(e.marker_names):
            column = rows[:, k]
            pooled.setdefault(name, []).append(column[np.isfinite(column)])
    return {n: float(np.concatenate(v).mean()) for n, v in pooled.items() if sum(len(x) for x in v)}


def marker_table(results) -> Table:
    """Per-marker mean error (mm) for each calibration's own trials, worst (by the mean over calibrations) first."""
    per = {c.name: marker_means(c) for c in results.calibrations}
    names = []
    for m in per.values():
        names += [n for n in m if n not in names]
    columns = [Column("marker", "marker")] + [Column(f"{c}_mm", f"{c} (mm)", "{:.2f}") for c in per]
    several = len(per) > 1
    if several:
        columns.append(Column("mean_mm", "mean (mm)", "{:.2f}"))
    rows = []
    for n in names:
        values = [per[c].get(n) for c in per]
        mean = float(np.mean([v for v in values if v is not None]))
        rows.append([n, *(_mm(v) for v in values)] + ([_mm(mean)] if several else []))
    rows.sort(key=lambda r: -r[-1])
    note = "Mean distance of each marker over the frames of each calibration's own trials, worst first" + (
        " (by the mean over the calibrations)." if several else ".")
    return Table("markers", "Per-marker mean error", columns, rows, note)


def bootstrap_table(results) -> Table:
    columns = [Column("calibration", "calibration"), Column("length", "length"), Column("value_mm", "value (mm)", "{:.1f}"),
               Column("boot_mean_mm", "bootstrap mean (mm)", "{:.1f}"), Column("boot_sd_mm", "SD (mm)", "{:.2f}"),
               Column("ci95_low_mm", "95% low (mm)", "{:.1f}"), Column("ci95_high_mm", "95% high (mm)", "{:.1f}")]
    rows = []
    for cal in results.calibrations:
        stats = (cal.summary.get("uncertainty") or {}).get("lengths_m") or {}
        lengths = cal.summary.get("segment_lengths_m") or {}
        for name, s in stats.items():
            lo, hi = s.get("ci95", [None, None])
            rows.append([cal.name, name, _mm(lengths.get(name)), _mm(s.get("mean")), _mm(s.get("std")), _mm(lo), _mm(hi)])
    resamples = {c.name: (c.summary.get("uncertainty") or {}).get("resamples") for c in results.calibrations}
    note = ("Last geometric stage repeated on bootstrap resamples: dynamic trials drawn with replacement when there are"
            " several, and within each, blocks of frames as long as the marker residuals stay correlated (" + ", ".join(f"{k}: {v}" for k, v in resamples.items() if v)
            + " resamples); 95% interval: the value +- 1.96 SD." if rows else "")
    return Table("bootstrap", "Bootstrap intervals of the lengths", columns, rows, note)

