"""The report's numbers, recomputed independently from the files of the output folder:
the .sto marker errors (parsed as text), each calibration.json and the calibrated .osim."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from osimcal import cli
from osimcal.errors import ConfigError
from osimcal.mocap import read_motion, write_motion
from osimcal.report import write_report

from .conftest import PARTS
from .files import hip_width, read_csv, sto_samples


def _sto(outdir, calibration, motion):
    own = calibration == motion
    return outdir / calibration / (f"{motion}_marker_errors.sto" if own else f"cross/{motion}_marker_errors.sto")


def _summary(outdir, calibration) -> dict:
    return json.loads((outdir / calibration / "calibration.json").read_text())


def test_cross_matrix_is_the_mean_error_of_each_file(cross_outdir):
    rows = read_csv(cross_outdir / "report_cross_matrix.csv")
    assert [r["calibration"] for r in rows] == list(PARTS)
    for row in rows:
        cal = row["calibration"]
        for motion in PARTS:
            assert float(row[f"{motion}_mm"]) == pytest.approx(1000 * sto_samples(_sto(cross_outdir, cal, motion))["all"].mean(), abs=1e-5)
        # the diagonal is the self-calibrated trial's error, as the calibration itself computed it
        assert float(row[f"{cal}_mm"]) == pytest.approx(1000 * _summary(cross_outdir, cal)["ik"][cal]["mean_marker_distance_m"], abs=1e-4)
    matrix = np.array([[float(r[f"{m}_mm"]) for m in PARTS] for r in rows])
    assert np.all((matrix > 3) & (matrix < 40)), f"implausible marker errors (mm): {matrix}"


def test_per_trial_mean_and_sd_from_the_sto(cross_outdir):
    rows = read_csv(cross_outdir / "report_trial_errors.csv")
    assert sorted((r["calibration"], r["trial"]) for r in rows) == sorted((c, m) for c in PARTS for m in PARTS)
    for row in rows:
        assert row["ik"] == ("own" if row["calibration"] == row["trial"] else "cross")
        s = sto_samples(_sto(cross_outdir, row["calibration"], row["trial"]))
        assert int(row["frames"]) == s["frames"] and int(row["failed_frames"]) == s["failed"] == 0
        assert float(row["mean_mm"]) == pytest.approx(1000 * s["all"].mean(), abs=1e-5)
        assert float(row["sd_mm"]) == pytest.approx(1000 * s["all"].std(ddof=1), abs=1e-5)
        assert float(row["rms_mm"]) == pytest.approx(1000 * np.sqrt(np.mean(s["all"] ** 2)), abs=1e-5)
        assert float(row["max_mm"]) == pytest.approx(1000 * s["all"].max(), abs=1e-5)


def _by_segment(table) -> dict:
    """{segment key or length name: row}: a named length that is a segment's is one row, found by both."""
    rows = {r["length"]: r for r in table}
    rows.update({r["segment"]: r for r in table if r["segment"]})
    return rows


def test_lengths_table_sigma_n_from_each_calibration_json(cross_outdir):
    table = read_csv(cross_outdir / "report_lengths.csv")
    rows = _by_segment(table)
    lengths = [_summary(cross_outdir, p)["segment_lengths_m"] for p in PARTS]
    assert len(lengths[0]) == 20
    names = [r["length"] for r in table]
    assert len(names) == len(set(names)) == 20 + 2 + 1, "each length named once: 20 segments, lower arms, pelvis width"
    for name in lengths[0]:
        values = 1000 * np.array([length[name] for length in lengths])
        row = rows[name]
        assert [float(row[f"{p}_mm"]) for p in PARTS] == pytest.approx(values, abs=1e-5)
        assert float(row["mean_mm"]) == pytest.approx(values.mean(), abs=1e-5)
        assert float(row["sigma_n_pct"]) == pytest.approx(100 * values.std(ddof=1) / values.mean(), abs=1e-5)
    assert float(rows["femur_l->tibia_l"]["sigma_n_pct"]) > 0.1  # the three calibrations do differ
    # the paper's names: the same joint-centre pairs as the segments, one row each, and the pelvis
    # width from the .osim's hip frames
    for named, key in (("thigh R", "femur_r->tibia_r"), ("shank L", "tibia_l->talus_l"), ("trunk height", "thorax->head"),
                       ("upper arm R", "humerus_r->ulna_r"), ("upper arm L", "humerus_l->ulna_l")):
        assert rows[named] is rows[key] and rows[named]["segment"] == key
    assert all(rows[n]["segment"] == "" for n in ("pelvis width", "lower arm R", "pelvis->thorax"))
    width = [1000 * hip_width(cross_outdir / p / "wholebody_calibrated.osim") for p in PARTS]
    assert [float(rows["pelvis width"][f"{p}_mm"]) for p in PARTS] == pytest.approx(width, abs=1e-4)
    assert 150 < np.mean(width) < 250 and "lower arm R" in rows


def test_the_calibrations_table_counts_the_iterations_the_run_printed(cross_outdir):
    """qa27 F3: the table said 4 iterations where the run said "converged after 2 iterations" (it
    counted the uniform start and the polish)."""
    rows = read_csv(cross_outdir / "report_calibrations.csv")
    assert [r["calibration"] for r in rows] == list(PARTS)
    for row in rows:
        history = _summary(cross_outdir, row["calibration"])["iterations"]
        loop = [h["iteration"] for h in history if h["iteration"] != "polish"]
        assert loop == list(range(len(loop))) and int(row["iterations"]) == loop[-1] >= 1, (row, loop)


def test_convergence_and_markers_from_the_files(cross_outdir):
    rows = read_csv(cross_outdir / "report_convergence.csv")
    for p in PARTS:
        history = _summary(cross_outdir, p)["iterations"]
        mine = [r for r in rows if r["calibration"] == p]
        assert [float(r["mean_error_mm"]) for r in mine] == pytest.approx([1000 * h["mean_error_m"] for h in history], abs=1e-5)
    markers = read_csv(cross_outdir / "report_markers.csv")
    own = {p: sto_samples(_sto(cross_outdir, p, p))["markers"] for p in PARTS}
    assert len(markers) == len(own["part1"]) == 40
    for row in markers:
        values = [1000 * own[p][row["marker"]].mean() for p in PARTS]
        assert [float(row[f"{p}_mm"]) for p in PARTS] == pytest.approx(values, abs=1e-5)
        assert float(row["mean_mm"]) == pytest.approx(np.mean(values), abs=1e-5)
    means = [float(r["mean_mm"]) for r in markers]
    assert means == sorted(means, reverse=True)


def test_a_report_compares_with_another_run_s_report_lengths_csv(cross_outdir, tmp_path, capsys):
    """qa27 F14: osimcal's own report_lengths.csv was refused as --compare ("expected 'name,length'");
    it is read as lengths in mm: over several calibrations their mean_mm, of one calibration its
    calibrated column (not the interval, uniform or generic ones), rows without a value skipped."""
    from osimcal.report.lengths import read_compare

    out = tmp_path / "copy"
    shutil.copytree(cross_outdir, out)
    own = tmp_path / "other_run_lengths.csv"
    shutil.copy(cross_outdir / "report_lengths.csv", own)
    assert cli.main(["report", str(out), "--compare", str(own)]) == 0, capsys.readouterr().err
    before = {r["length"]: r for r in read_csv(own)}
    after = {r["length"]: r for r in read_csv(out / "report_lengths.csv")}
    assert before.keys() == after.keys()
    for name, row in after.items():
        assert float(row["reference_mm"]) == pytest.approx(float(before[name]["mean_mm"]), abs=1e-6)
        values = np.array([float(row[f"{p}_mm"]) for p in PARTS])
        mean = float(before[name]["mean_mm"])
        assert float(row["epsilon_n_pct"]) == pytest.approx(100 * np.mean(np.abs(values - mean) / mean), abs=1e-4)
    one = tmp_path / "one.csv"
    one.write_text("length,segment,walk_mm,ci95_low_mm,ci95_high_mm,determined,uniform_mm,generic_mm\n"
                   "thigh R,femur_r->tibia_r,271.258905,268.351372,274.166438,measured,260.446273,395.846274\n"
                   "pelvis->torso,,,,,,97.1,140.2\n")
    assert read_compare(one) == {"thigh R": pytest.approx(0.271258905)}
    one.write_text("length,segment,walk_mm\nthigh R,femur_r->tibia_r,271.2 mm\n")
    with pytest.raises(ConfigError, match=r"one.csv: row 2: expected a number in column 'walk_mm' of osimcal's report_lengths.csv, got '271.2 mm'"):
        read_compare(one)


def test_report_later_on_its_own_with_a_second_method(cross_outdir, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(cross_outdir, out)
    for old in out.glob("report*"):
        old.unlink()
    reference = tmp_path / "vicon.csv"
    reference.write_text("length,length (mm)\nthigh R,512.3\npelvis->thorax,120\nno such length,100\n")
    assert cli.main(["report", str(out), "--compare", str(reference)]) == 2
    err = capsys.readouterr().err
    assert f"osimcal: error: {reference}: lengths that no calibration here has: no such length" in err and "thigh R" in err
    assert not list(out.glob("report*")), "nothing written"
    reference.write_text("length,length (mm)\nthigh R,512.3\npelvis->thorax,120\n")
    assert cli.main(["report", str(out), "--compare", str(reference)]) == 0
    rows = {r["length"]: r for r in read_csv(out / "report_lengths.csv")}
    thigh = np.array([float(rows["thigh R"][f"{p}_mm"]) for p in PARTS])
    assert float(rows["thigh R"]["epsilon_n_pct"]) == pytest.approx(100 * np.mean(np.abs(thigh - 512.3) / 512.3), abs=1e-5)
    trunk = np.array([_summary(out, p)["segment_lengths_m"]["pelvis->thorax"] for p in PARTS])
    assert float(rows["pelvis->thorax"]["epsilon_n_pct"]) == pytest.approx(100 * np.mean(np.abs(trunk - 0.120) / 0.120), abs=1e-5)
    assert rows["shank R"]["epsilon_n_pct"] == ""  # no reference: undefined, not zero
    assert "εn" in (out / "report.md").read_text()


def test_report_numbers_follow_the_files_not_the_run(cross_outdir, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(cross_outdir, out)
    path = out / "part2" / "cross" / "part1_marker_errors.sto"
    table = read_motion(path)
    values = np.array(table.values)
    values[:, 4:] *= 2.0  # every marker distance doubled
    write_motion(path, table.times, table.columns, values, in_degrees=False, name="Marker errors")
    before = {r["calibration"]: r for r in read_csv(cross_outdir / "report_cross_matrix.csv")}
    write_report(out)
    after = {r["calibration"]: r for r in read_csv(out / "report_cross_matrix.csv")}
    assert float(after["part2"]["part1_mm"]) == pytest.approx(2 * float(before["part2"]["part1_mm"]), abs=1e-5)
    assert after["part1"] == before["part1"]


def test_a_rewritten_report_removes_its_own_stale_files_and_no_one_elses(cross_outdir, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(cross_outdir, out)
    (out / "report_reference.csv").write_text("length,mm\n")  # the user's, not the report's
    (out / "report_heatmap_gone.png").write_bytes(b"old")  # a trial an earlier report drew
    write_report(out)
    assert (out / "report_reference.csv").read_text() == "length,mm\n"
    assert not (out / "report_heatmap_gone.png").exists()
    assert (out / "report_cross_matrix.csv").is_file()


def test_each_motion_and_model_is_read_once_per_report(cross_outdir, tmp_path, monkeypatch):
    """The joint-angle plots and the 3D view share one reading of each IK motion, and the lengths
    table one reading of the generic model that every calibration of a cross run shares."""
    from osimcal.report import lengths, results

    out = tmp_path / "copy"
    shutil.copytree(cross_outdir, out)
    motions, models = [], []
    real_motion, real_load = results.read_motion, results.load_quietly
    monkeypatch.setattr(results, "read_motion", lambda path: motions.append(path) or real_motion(path))
    monkeypatch.setattr(results, "load_quietly", lambda path, *a: models.append(path) or real_load(path, *a))
    write_report(out)
    iks = [p for p in motions if str(p).endswith("_ik.mot")]
    assert len(iks) == len(PARTS) and len(set(iks)) == len(iks), iks  # each calibration's own motion, once
    generic = [p for p in models if not str(p).endswith("_calibrated.osim")]
    assert len(generic) == 1, generic
    assert (out / "report.html").is_file()


def test_every_table_a_report_writes_is_one_it_knows_to_replace(cross_outdir):
    """A rewritten report deletes its own stale tables by TABLE_KEYS: every table it writes is there."""
    from osimcal.report.write import TABLE_KEYS

    written = {p.name[len("report_"):-len(".csv")] for p in cross_outdir.glob("report_*.csv")}
    assert written and written <= set(TABLE_KEYS), written - set(TABLE_KEYS)
