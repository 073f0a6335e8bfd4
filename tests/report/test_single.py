"""The report a plain `osimcal calibrate` writes at its end (gait2392: two walking parts and
the static trial, one calibration): gait2392 names, bootstrap intervals, every trial listed."""

from __future__ import annotations

import json
from pathlib import Path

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
    table = read_csv(gait_outdir / "report_lengths.csv")
    rows = {r["length"]: r for r in table}
    column = "walk1+walk2_mm"
    named = [n for n in rows if "->" not in n]
    assert named == ["pelvis width", "thigh R", "thigh L", "shank R", "shank L"]  # no trunk/arm joints in gait2392
    assert float(rows["pelvis width"][column]) == pytest.approx(1000 * hip_width(gait_outdir / "gait2392_simbody_calibrated.osim"), abs=1e-4)
    summary = json.loads((gait_outdir / "calibration.json").read_text())
    assert rows["thigh L"]["segment"] == "femur_l->tibia_l" and "femur_l->tibia_l" not in rows, "named once"
    assert float(rows["thigh L"][column]) == pytest.approx(1000 * summary["segment_lengths_m"]["femur_l->tibia_l"], abs=1e-4)
    assert len(table) == len(summary["segment_lengths_m"]) + 1  # the segments, and the pelvis width
    # one calibration, shown plainly: its interval, the uniform start and the generic model beside it
    assert "sigma_n_pct" not in rows["thigh R"]
    interval = summary["uncertainty"]["lengths_m"]["femur_r->tibia_r"]["ci95"]
    assert [float(rows["thigh R"][k]) for k in ("ci95_low_mm", "ci95_high_mm")] == pytest.approx(1000 * np.array(interval), abs=1e-4)
    generic = summary["generic_segment_lengths_m"]["femur_r->tibia_r"]
    assert float(rows["thigh R"]["generic_mm"]) == pytest.approx(1000 * generic, abs=1e-4)
    assert float(rows["thigh R"]["uniform_mm"]) == pytest.approx(1000 * generic * summary["uniform_factor"], abs=1e-4)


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


def test_lengths_beside_opensims_scaled_model(gait_outdir, tmp_path, shared, capsys):
    """--reference opensim=subject01_simbody.osim: OpenSim's Scale result side by side, with the difference."""
    import shutil

    from osimcal import cli

    out = tmp_path / "out"
    shutil.copytree(gait_outdir, out)
    scaled = shared("gait2392", "OutputReference", "subject01_simbody.osim")
    assert cli.main(["report", str(out), "--reference", f"opensim={scaled}"]) == 0
    capsys.readouterr()
    rows = {r["length"]: r for r in read_csv(out / "report_lengths.csv")}
    assert float(rows["pelvis width"]["opensim_mm"]) == pytest.approx(1000 * hip_width(scaled), abs=1e-4)
    for row in rows.values():
        assert float(row["minus_opensim_mm"]) == pytest.approx(float(row["walk1+walk2_mm"]) - float(row["opensim_mm"]), abs=1e-4)
    assert "opensim (mm)" in (out / "report.html").read_text()


def test_a_rerun_gives_the_report_with_the_references_it_had(gait_outdir, tmp_path, shared, capsys):
    """report --reference opensim=...: recorded in report_inputs.json (a path relative to the folder); `report OUTDIR`
    again keeps the opensim columns (once they were dropped, as the default job's truth); --fresh leaves them out; a
    moved folder whose recorded model is no longer there says so and reports without it."""
    import shutil

    from osimcal import cli

    out = tmp_path / "a" / "out"
    shutil.copytree(gait_outdir, out)
    scaled = shared("gait2392", "OutputReference", "subject01_simbody.osim")
    assert cli.main(["report", str(out), "--reference", f"opensim={scaled}"]) == 0
    first = read_csv(out / "report_lengths.csv")
    recorded = json.loads((out / "report_inputs.json").read_text())["references"]["opensim"]
    assert not Path(recorded).is_absolute() and (out / recorded).resolve() == scaled.resolve(), recorded
    capsys.readouterr()
    assert cli.main(["report", str(out)]) == 0
    assert "as the previous report" in capsys.readouterr().out
    again = read_csv(out / "report_lengths.csv")
    assert list(again[0]) == list(first[0]) and "opensim_mm" in again[0] and "minus_opensim_mm" in again[0]
    for a, b in zip(first, again):
        assert a["length"] == b["length"] and float(a["opensim_mm"]) == pytest.approx(float(b["opensim_mm"]), abs=1e-9)
    assert cli.main(["report", str(out), "--fresh"]) == 0
    assert "opensim_mm" not in read_csv(out / "report_lengths.csv")[0]
    assert cli.main(["report", str(out), "--reference", f"opensim={scaled}"]) == 0
    moved = tmp_path / "b" / "c" / "out"
    shutil.copytree(out, moved)
    capsys.readouterr()
    assert cli.main(["report", str(moved)]) == 0
    err = capsys.readouterr().err
    assert "reference model 'opensim'" in err and "is gone" in err and "--reference" in err, err
    assert "opensim_mm" not in read_csv(moved / "report_lengths.csv")[0]


def test_trials_whose_names_slug_alike_keep_their_own_figures(gait_outdir, tmp_path):
    """qa21 6: trials 'marche_ü' and 'marche_é' (or 'walk 1' and 'walk_1') both slug to one ASCII file
    name, so one trial's angles plot and heat map replaced the other's. Each keeps its own figure
    (a suffix on collision), captioned with its real name."""
    import shutil

    from osimcal import cli

    out = tmp_path / "out"
    shutil.copytree(gait_outdir, out)
    summary = json.loads((out / "calibration.json").read_text(encoding="utf-8"))
    renamed = {"walk1": "marche_ü", "walk2": "marche_é"}
    summary["ik"] = {renamed.get(n, n): entry for n, entry in summary["ik"].items()}
    (out / "calibration.json").write_text(json.dumps(summary), encoding="utf-8")
    for old, new in renamed.items():
        for suffix in ("_ik.mot", "_marker_errors.sto"):
            (out / f"{old}{suffix}").rename(out / f"{new}{suffix}")
    for stale in out.glob("report_*"):
        stale.unlink()
    assert cli.main(["-q", "report", str(out)]) == 0
    for kind in ("angles", "heatmap"):
        assert (out / f"report_{kind}_marche.png").is_file() and (out / f"report_{kind}_marche_2.png").is_file()
    text = (out / "report.md").read_text(encoding="utf-8")
    for name in renamed.values():
        assert f"joint angles: {name}" in text and f"marker error over time: {name}" in text
