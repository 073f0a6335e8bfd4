"""The report a plain `osimcal calibrate` writes at its end (gait2392: two walking parts and
the static trial, one calibration): gait2392 names, bootstrap intervals, every trial listed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from .files import hip_width, read_csv, sto_samples


def test_plain_calibrate_writes_the_report(gait_outdir):
    for name in ("report.md", "report.html", "report_lengths.csv", "report_trial_errors.csv", "report_error_time.png",
                 "report_markers.png", "report_convergence.png", "report_lengths.png", "report_trial_errors.png"):
        assert (gait_outdir / name).is_file(), name
    assert not (gait_outdir / "report_cross_matrix.csv").exists()
    text = (gait_outdir / "report.md").read_text()
    assert "No cross-trial results" in text and "## Problems" in text


def test_gait2392_lengths_by_the_papers_names(gait_outdir):
    rows = {r["length"]: r for r in read_csv(gait_outdir / "report_lengths.csv")}
    column = "walk1+walk2_mm"
    named = [n for n in rows if "->" not in n]
    assert named == ["pelvis width", "thigh R", "thigh L", "shank R", "shank L"]  # no trunk/arm joints in gait2392
    assert float(rows["pelvis width"][column]) == pytest.approx(1000 * hip_width(gait_outdir / "gait2392_simbody_calibrated.osim"), abs=1e-4)
    assert float(rows["thigh L"][column]) == pytest.approx(float(rows["femur_l->tibia_l"][column]), abs=1e-4)
    assert rows["thigh R"]["sigma_n_pct"] == ""  # one calibration: sigma_n undefined


def test_every_trial_and_the_bootstrap_intervals(gait_outdir):
    summary = json.loads((gait_outdir / "calibration.json").read_text())
    rows = read_csv(gait_outdir / "report_trial_errors.csv")
    assert [r["trial"] for r in rows] == list(summary["ik"]) == ["walk1", "walk2", "subject01_static"]
    for row in rows:
        s = sto_samples(gait_outdir / f"{row['trial']}_marker_errors.sto")
        assert float(row["mean_mm"]) == pytest.approx(1000 * s["all"].mean(), abs=1e-5)
        assert float(row["sd_mm"]) == pytest.approx(1000 * s["all"].std(ddof=1), abs=1e-5)
    boot = {r["length"]: r for r in read_csv(gait_outdir / "report_bootstrap.csv")}
    stats = summary["uncertainty"]["lengths_m"]
    assert summary["uncertainty"]["resamples"] == 3 and set(boot) == set(stats)
    for name, s in stats.items():
        assert [float(boot[name][k]) for k in ("ci95_low_mm", "ci95_high_mm", "boot_sd_mm")] == pytest.approx(
            1000 * np.array([*s["ci95"], s["std"]]), abs=1e-5)
    markers = read_csv(gait_outdir / "report_markers.csv")
    pooled = {}
    for trial in summary["ik"]:
        for name, values in sto_samples(gait_outdir / f"{trial}_marker_errors.sto")["markers"].items():
            pooled.setdefault(name, []).append(values)
    worst = max(pooled, key=lambda n: np.concatenate(pooled[n]).mean())
    assert markers[0]["marker"] == worst
    assert float(markers[0]["walk1+walk2_mm"]) == pytest.approx(1000 * np.concatenate(pooled[worst]).mean(), abs=1e-5)
