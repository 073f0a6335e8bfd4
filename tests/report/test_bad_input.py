"""Bad input: no results, IK failed or missing, unreadable summaries, failed calibrations,
bad reference lengths, too few trials for --cross, no matplotlib."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from osimcal import cli
from osimcal.mocap import read_motion, write_motion
from osimcal.report import plots, write_report
from osimcal.report.write import PLOT_FILES

from ..conftest import shared_path
from .conftest import WHOLEBODY
from .files import read_csv


@pytest.fixture
def copy(cross_outdir, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(cross_outdir, out)
    return out


def test_a_folder_without_results_is_an_error_and_nothing_is_written(tmp_path, capsys):
    """Not a calibrate folder (here: a trial only): exit 2, the cause on stderr, no report written
    (once: a 'No results' report.html/md)."""
    folder = tmp_path / "trials"
    folder.mkdir()
    (folder / "walk.trc").write_text("PathFileType\t4\n")
    assert cli.main(["report", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "no calibration results" in err and "no calibration.json there or in its sub-folders" in err
    assert sorted(p.name for p in folder.iterdir()) == ["walk.trc"]


def test_a_truncated_summary_keeps_the_existing_report(gait_outdir, tmp_path, capsys):
    """A calibration.json cut short: exit 2 naming the file and the JSON error's position; the
    folder's report (html, md, csv, png) is left as it was (once: replaced by a 'No results' page)."""
    out = tmp_path / "out"
    shutil.copytree(gait_outdir, out)
    summary = out / "calibration.json"
    summary.write_text(summary.read_text()[:2000])
    before = {p.name: p.read_bytes() for p in out.glob("report*")}
    assert {"report.html", "report.md", "report_lengths.csv", "report_lengths.png"} <= set(before)
    assert cli.main(["report", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{summary}: cannot read the calibration summary" in err and "line" in err and "column" in err, err
    assert {p.name: p.read_bytes() for p in out.glob("report*")} == before


def test_missing_folder_is_an_error(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path / "nowhere")]) == 2
    assert "nowhere: no such folder" in capsys.readouterr().err
    assert not (tmp_path / "nowhere").exists()


def test_failed_and_missing_ik_are_reported_and_the_rest_shown(copy):
    path = copy / "part1" / "cross" / "part3_marker_errors.sto"
    table = read_motion(path)
    values = np.array(table.values)
    values[:, table.columns.index("failed")] = 1.0  # every frame failed
    values[:, 4:] = np.nan
    write_motion(path, table.times, table.columns, values, in_degrees=False, name="Marker errors")
    (copy / "part2" / "cross" / "part3_marker_errors.sto").unlink()  # its .mot is still there
    for old in (copy / "part3" / "cross").glob("part1_*"):
        old.unlink()  # never run
    (copy / "part3" / "part3_marker_errors.sto").unlink()  # the calibration's own IK
    report = write_report(copy)
    problems = "\n".join(report.problems)
    assert "calibration part1 (cross): trial part3: IK failed on every frame" in problems
    assert "calibration part2 (cross): trial part3: no marker errors (part3_marker_errors.sto is missing)" in problems
    assert "calibration part3: no cross-trial IK of part1" in problems
    assert "calibration part3: trial part3: no marker errors" in problems
    text = (copy / "report.md").read_text()
    assert "IK failed on every frame" in text and "part3_marker_errors.sto is missing" in text
    matrix = {r["calibration"]: r for r in read_csv(copy / "report_cross_matrix.csv")}
    assert matrix["part1"]["part3_mm"] == matrix["part2"]["part3_mm"] == matrix["part3"]["part1_mm"] == matrix["part3"]["part3_mm"] == ""
    assert float(matrix["part1"]["part1_mm"]) > 0 and float(matrix["part3"]["part2_mm"]) > 0
    trials = read_csv(copy / "report_trial_errors.csv")
    assert len(trials) == 8 and sum(r["mean_mm"] == "" for r in trials) == 3
    drawn = {p.name for p in copy.glob("report_*.png")}
    assert set(PLOT_FILES.values()) <= drawn, "the plots are still drawn"
    assert {n for n in drawn if n.startswith("report_heatmap_")} == {"report_heatmap_part1_part1.png", "report_heatmap_part2_part2.png"}
    assert len([n for n in drawn if n.startswith("report_angles_")]) == 3


def test_unreadable_summary_and_failed_calibration(copy, capsys):
    (copy / "part2" / "calibration.json").write_text("{ not json")
    (copy / "part3" / "calibration_failed.txt").write_text("every frame of every trial failed IK: nothing to calibrate on\n")
    assert cli.main(["report", str(copy)]) == 0
    err = capsys.readouterr().err
    assert "part2/calibration.json: cannot read the calibration summary" in err
    assert "calibration part3 failed: every frame of every trial failed IK" in err
    rows = read_csv(copy / "report_lengths.csv")
    assert list(rows[0])[:3] == ["length", "segment", "part1_mm"] and "uniform_mm" in rows[0], "one calibration, shown plainly"
    assert "sigma_n_pct" not in rows[0]
    assert "calibration part3 failed" in (copy / "report.html").read_text()


def test_broken_sto_is_named_with_what_is_wrong(copy, capsys):
    broken = copy / "part2" / "part2_marker_errors.sto"
    lines = broken.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
    lines[end + 3] = "0.1\tnot-a-number\t1"
    broken.write_text("\n".join(lines) + "\n")
    assert cli.main(["report", str(copy)]) == 0  # the rest is reported
    err = capsys.readouterr().err
    message = next(line for line in err.splitlines() if str(broken) in line)
    assert message.startswith("report: calibration part2: trial part2: cannot read ") and "line" in message, message
    assert str(broken) in (copy / "report.md").read_text()


def test_bad_reference_lengths(copy, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("length,metres\nthigh R,long\n")
    assert cli.main(["report", str(copy), "--compare", str(bad)]) == 2
    assert "row 2: expected 'name,length' with a number" in capsys.readouterr().err
    assert cli.main(["report", str(copy), "--compare", str(tmp_path / "none.csv")]) == 2


@pytest.mark.parametrize("header, value, unit", [("name,length", "410", "m"), ("name,length", "0", "m"),
                                                 ("name,length", "-0.4", "m"), ("name,length_mm", "0.41", "mm"),
                                                 ("name,length_mm", "41000", "mm")])
def test_reference_lengths_that_cannot_be_a_segment_are_bad_input(copy, tmp_path, capsys, header, value, unit):
    """thigh R = 410 under a header without a unit is read in m: 410 m is no thigh (once: epsilon_n 99.9 %,
    exit 0). The error names the file, row, value, the unit it was read in, and the mm header."""
    before = {p.name: p.read_bytes() for p in copy.glob("report*")}
    bad = tmp_path / "lengths.csv"
    bad.write_text(f"{header}\nshank R,{'430' if unit == 'mm' else '0.43'}\nthigh R,{value}\n")
    assert cli.main(["report", str(copy), "--compare", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: row 3 (thigh R): {value} {unit} cannot be a human segment length" in err, err
    assert f"lengths are read in {unit} (" in err and "mm" in err
    assert {p.name: p.read_bytes() for p in copy.glob("report*")} == before


def test_reference_labels_are_distinct_and_a_foreign_reference_is_flagged(copy, capsys):
    """--reference generic=MODEL (the report's own generic_mm) and a label given twice: exit 2, nothing
    written (once: two generic_mm columns); a model sharing no length (arm26 beside a whole body): a
    problem on stderr and in the report (once: an empty column, no word)."""
    before = {p.name: p.read_bytes() for p in copy.glob("report*")}
    for argv in (["--reference", f"generic={WHOLEBODY}"], ["--reference", f"mean={WHOLEBODY}"],
                 ["--reference", f"a={WHOLEBODY}", "--reference", f"a={WHOLEBODY}"]):
        assert cli.main(["report", str(copy), *argv]) == 2, argv
        err = capsys.readouterr().err
        assert "--reference" in err and "LABEL=MODEL.osim" in err, err
    assert {p.name: p.read_bytes() for p in copy.glob("report*")} == before
    arm = shared_path("arm26", "arm26.osim")
    assert cli.main(["report", str(copy), "--reference", str(arm), "--reference", f"same={WHOLEBODY}"]) == 0
    err = capsys.readouterr().err
    assert "reference model 'arm26' has none of the calibrated lengths" in err and "'same'" not in err, err
    assert "reference model 'arm26' has none" in (copy / "report.md").read_text()


def test_cross_needs_two_trials(tmp_path, capsys):
    trial = tmp_path / "t.trc"
    trial.write_text("")  # it exists: the trial count is what is wrong
    assert cli.main(["-q", "calibrate", str(WHOLEBODY), str(trial), "--cross", "-o", str(tmp_path / "o")]) == 2
    assert "--cross needs at least two trials" in capsys.readouterr().err


def test_without_matplotlib_the_report_has_tables_only(copy, monkeypatch):
    monkeypatch.setattr(plots, "available", lambda: False)
    report = write_report(copy)
    assert any("matplotlib is not installed" in p for p in report.problems)
    assert not list(copy.glob("report_*.png"))  # the earlier plots are not left behind
    html = (copy / "report.html").read_text()
    assert "<img" not in html and 'id="table-cross_matrix"' in html


def test_health_verdict_priors_and_undetermined_lengths_are_shown(gait_outdir, tmp_path, capsys):
    """calibration.json's shared fields (COORDINATION.md): "health" at the very top of the report,
    never "Problems: none" beside a poor verdict; marker priors in the offsets table; lengths the
    motion does not determine said to follow their parent, those the priors set said to be."""
    out = tmp_path / "out"
    shutil.copytree(gait_outdir, out)
    summary = json.loads((out / "calibration.json").read_text())
    marker = next(iter(summary["marker_offsets"]))
    summary["health"] = {"trustworthy": False, "problems": ["the thighs stop at their bounds"], "checks": {}}
    summary["markers"] = {marker: {"class": "landmark", "sigma_m": 0.005, "free_axes": "xz", "offset_m": [0.01, 0.0, 0.0],
                                   "source": "name rule"}}
    summary["lengths"] = {"femur_r->tibia_r": {"measured": True}, "pelvis->femur_r": {"measured": False, "follows": "pelvis"},
                          "calcn_r->toes_r": {"measured": True, "prior_share": 0.97, "measured_by": "the priors"}}
    (out / "calibration.json").write_text(json.dumps(summary))
    assert cli.main(["report", str(out)]) == 3  # as calibrate exits on it (README: 3 ran, not to be trusted)
    err = capsys.readouterr().err
    assert "report: NOT TRUSTWORTHY:\n  - walk1+walk2: the thighs stop at their bounds" in err and "(exit 3; --accept-poor" in err
    assert cli.main(["report", str(out), "--accept-poor"]) == 0
    assert "accepted with --accept-poor" in capsys.readouterr().err
    md = (out / "report.md").read_text().splitlines()
    assert md[2] == "## Verdict" and md[4].startswith("NOT TRUSTWORTHY") and "the thighs stop at their bounds" in md[6]
    md = "\n".join(md)
    assert "- none" not in md.split("## Problems", 1)[1].split("\n## ", 1)[0]
    html = (out / "report.html").read_text()
    assert html.index('id="verdict"') < html.index("<h2>") and "the thighs stop at their bounds" in html
    offsets = {r["marker"]: r for r in read_csv(out / "report_offsets.csv")}
    assert offsets[marker]["class"] == "landmark" and float(offsets[marker]["prior_sigma_mm"]) == 5.0
    assert offsets[marker]["source"] == "name rule" and offsets[marker]["free_axes"] == "xz"
    lengths = {r["length"]: r for r in read_csv(out / "report_lengths.csv")}
    assert lengths["pelvis->femur_r"]["determined"] == "follows pelvis" and lengths["thigh R"]["determined"] == "measured"
    assert lengths["calcn_r->toes_r"]["determined"] == "hardly measured: priors' share 97 %"
    assert [r["trustworthy"] for r in read_csv(out / "report_calibrations.csv")] == ["NO"]
