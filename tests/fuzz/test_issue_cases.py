"""The cases of issue #16, run as a user runs them (the CLI, in process): each ends with a clear
error (exit 2) or a failing health verdict (exit 3, the reasons printed first and written at the
top of the report and in calibration.json), never with "converged" and exit 0."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from osimcal import cli
from osimcal.ik import inverse_kinematics
from osimcal.mocap import read_trc, write_trc
from osimcal.model import load_model

EXIT_BAD_INPUT, EXIT_NOT_TRUSTWORTHY = 2, 3


def _run(capsys, *argv):
    code = cli.main(["-q", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture
def arm26(shared):
    return shared("arm26", "arm26.osim"), shared("arm26", "arm26_elbow_flex.trc")


@pytest.fixture
def gait(shared):
    case = lambda name: shared("gait2392", name)  # noqa: E731
    return case("gait2392_simbody.osim"), case("gait2392_Scale_MarkerSet.xml"), case("subject01_walk1.trc"), case("subject01_static.trc")


def test_height_in_cm(capsys, arm26, tmp_path):
    model, trial = arm26
    code, _, err = _run(capsys, "calibrate", model, trial, "--height", "180", "-o", tmp_path / "out")
    assert code == EXIT_BAD_INPUT and "subject height 180 m is not plausible" in err and "looks like cm" in err
    assert not (tmp_path / "out").exists()
    code, _, err = _run(capsys, "scale", model, "--height", "1e-300", "-o", tmp_path / "s.osim")
    assert code == EXIT_BAD_INPUT and "not plausible" in err


def test_metres_written_as_mm(capsys, arm26, tmp_path):
    model, trial = arm26
    wrong = tmp_path / "metres.trc"
    write_trc(wrong, read_trc(trial), units="m")
    wrong.write_text(wrong.read_text().replace("\tm\t", "\tmm\t", 1))
    for argv in (("ik", model, wrong, "-o", tmp_path / "ik.mot"), ("calibrate", model, wrong, "-o", tmp_path / "out")):
        code, _, err = _run(capsys, *argv)
        assert code == EXIT_BAD_INPUT, err
        assert f"{wrong}: the markers" in err and "wrong units" in err and "1000x too small" in err
    assert not (tmp_path / "ik.mot").exists() and not (tmp_path / "out").exists()


def test_start_25_percent_too_large_is_flagged_at_the_top(capsys, gait, tmp_path):
    """A model whose height is underestimated by 25.6 % starts 25.6 % too large: the same as a
    subject height given 25.6 % too large, which is how it is made here (no model edit needed)."""
    model, markers, walk, static = gait
    out = tmp_path / "out"
    code, stdout, err = _run(capsys, "calibrate", model, walk, "--static", static, "--markers", markers,
                             "--height", 1.256 * 1.80, "--frames", 10, "-o", out)
    assert code == EXIT_NOT_TRUSTWORTHY, err
    assert "NOT TRUSTWORTHY" in stdout + err
    health = json.loads((out / "calibration.json").read_text())["health"]
    assert not health["trustworthy"] and health["problems"]
    report = (out / "report.md").read_text().splitlines()
    assert report[2] == "## Verdict" and report[4].startswith("NOT TRUSTWORTHY")
    assert health["problems"][0] in "\n".join(report[:10])
    assert "- none" not in "\n".join(report[report.index("## Problems"):report.index("## Problems") + 3])
    code, _, _ = _run(capsys, "calibrate", model, walk, "--static", static, "--markers", markers, "--height", 1.256 * 1.80,
                      "--frames", 10, "-o", out, "--overwrite", "--accept-poor")
    assert code == 0


def test_ik_weight_nan_and_one_output_named_twice(capsys, arm26, tmp_path):
    model, trial = arm26
    code, _, err = _run(capsys, "ik", model, trial, "-o", tmp_path / "a.mot", "--weight", "r_acromion=nan")
    assert code == EXIT_BAD_INPUT and "--weight 'r_acromion=nan'" in err and "finite" in err
    same = tmp_path / "x.mot"
    code, _, err = _run(capsys, "ik", model, trial, "-o", same, "--errors", same)
    assert code == EXIT_BAD_INPUT and "name the same file" in err and not same.exists()


@pytest.mark.parametrize("option,value", [("--bootstrap", "-1"), ("--seed", "-5"), ("--bootstrap", "1000000"), ("--frames", "0")])
def test_bounded_options(capsys, arm26, tmp_path, option, value):
    model, trial = arm26
    code, _, err = _run(capsys, "calibrate", model, trial, option, value, "-o", tmp_path / "out")
    assert code == EXIT_BAD_INPUT and f"option {option[2:]} must be" in err
    assert "Traceback" not in err


def test_folders_and_files_in_the_way(capsys, arm26, tmp_path):
    model, trial = arm26
    code, _, err = _run(capsys, "info", tmp_path)
    assert code == EXIT_BAD_INPUT and "is a folder" in err
    (tmp_path / "dir.mot").mkdir()
    code, _, err = _run(capsys, "ik", model, trial, "-o", tmp_path / "dir.mot")
    assert code == EXIT_BAD_INPUT and "is a folder" in err
    (tmp_path / "file").write_text("x")
    code, _, err = _run(capsys, "ik", model, trial, "-o", tmp_path / "file" / "x.mot")
    assert code == EXIT_BAD_INPUT and "cannot be a folder" in err
    code, _, err = _run(capsys, "calibrate", model, trial, "-o", tmp_path / "file" / "out")
    assert code == EXIT_BAD_INPUT and "cannot be a folder" in err


def test_duplicate_joint_names_are_refused_by_every_command(capsys, arm26, tmp_path):
    model, trial = arm26
    dup = tmp_path / "dup.osim"
    dup.write_text(model.read_text().replace('<CustomJoint name="r_elbow">', '<CustomJoint name="r_shoulder">'))
    for argv in (("info", dup), ("ik", dup, trial, "-o", tmp_path / "x.mot"), ("scale", dup, "--height", "1.7", "-o", tmp_path / "s.osim"),
                 ("calibrate", dup, trial, "-o", tmp_path / "out")):
        code, _, err = _run(capsys, *argv)
        assert code == EXIT_BAD_INPUT and "joint name 'r_shoulder' is used twice" in err, argv


def test_no_height_says_what_is_assumed(capsys, arm26, tmp_path):
    model, trial = arm26
    shutil.copy(model, tmp_path)
    code, _, err = _run(capsys, "calibrate", tmp_path / model.name, trial, "--frames", 6, "-o", tmp_path / "out")
    assert code in (0, EXIT_NOT_TRUSTWORTHY)
    assert "no subject height given" in err and "fitted to the first trial" in err and "no static trial" in err


def test_an_absurd_calibration_among_several_is_flagged_and_left_out_of_the_means(capsys, arm26, tmp_path):
    """Five calibrations of one trial in one folder, one of them doctored to a 34 m segment and
    'converged: yes': the report names it at the top and its means are those of the other four."""
    import csv

    from osimcal.report import write_report

    model, trial = arm26
    first = tmp_path / "first"
    assert _run(capsys, "calibrate", model, trial, "--frames", 6, "-o", first)[0] in (0, EXIT_NOT_TRUSTWORTHY)
    out = tmp_path / "several"
    for k in range(5):
        shutil.copytree(first, out / f"cal{k}", ignore=shutil.ignore_patterns("report*"))
    doctored = out / "cal3" / "calibration.json"
    summary = json.loads(doctored.read_text())
    name = next(iter(summary["segment_lengths_m"]))
    summary["segment_lengths_m"][name] = 34.0
    summary.pop("health", None)  # an older file: the report judges it itself
    doctored.write_text(json.dumps(summary))
    write_report(out)
    text = (out / "report.md").read_text()
    verdict = text[text.index("## Verdict"):text.index("## Calibrations")]
    assert "cal3: left out of the means" in verdict and "34000.0 mm" in verdict
    rows = {r["length"]: r for r in csv.DictReader((out / "report_lengths.csv").open())}
    kept = [float(rows[name][f"cal{k}_mm"]) for k in (0, 1, 2, 4)]
    assert float(rows[name]["mean_mm"]) == pytest.approx(sum(kept) / 4, rel=1e-6)
    assert float(rows[name]["cal3_mm"]) == pytest.approx(34000.0)


@pytest.fixture
def posed_walk(capsys, shared, tmp_path):
    """(model, trial) of subject01's scaled gait2392 posed by its OpenSim IK motion (our FK: an
    analytic trial), 2 mm Gaussian noise; the subject walks 1.4 m in its 211 frames."""
    model = shared("gait2392", "OutputReference", "subject01_simbody.osim")
    exact = tmp_path / "exact.trc"
    assert _run(capsys, "fk", model, shared("gait2392", "OutputReference", "subject01_walk1_ik.mot"), "-o", exact)[0] == 0
    trial = read_trc(exact)
    noisy = trial.positions + np.random.default_rng(8).normal(0, 0.002, trial.positions.shape)
    return model, dataclasses.replace(trial, positions=noisy)


def _write(trial, path, change=None):
    positions = trial.positions.copy()
    if change:
        change(positions, list(trial.names))
    write_trc(path, dataclasses.replace(trial, positions=positions))
    return path


def _freeze(marker, start):
    def change(x, names):
        x[start:, names.index(marker)] = x[start, names.index(marker)]
    return change


def _swap(a, b, frames):
    def change(x, names):
        i, j = names.index(a), names.index(b)
        x[frames, i], x[frames, j] = x[frames, j].copy(), x[frames, i].copy()
    return change


def test_a_marker_that_stops_following_the_subject_is_named(capsys, posed_walk, tmp_path):
    """qa24 F12: a toe marker frozen (stuck, fallen off, a gap filled by holding its last value)
    from 40 % of the walk drags the foot; the mean marker distance alone stays below 30 mm. IK and
    calibrate exit 3 naming the marker and its frames; without it (--weight R.Toe.Tip=0) IK passes,
    as it does on the clean trial."""
    model, trial = posed_walk
    clean = _write(trial, tmp_path / "clean.trc")
    code, out, err = _run(capsys, "ik", model, clean, "-o", tmp_path / "clean.mot")
    assert code == 0, out + err
    assert inverse_kinematics(load_model(model), read_trc(clean), quiet=True).health["checks"]["off_markers"]["markers"] == {"IK": {}}
    stuck = _write(trial, tmp_path / "stuck.trc", _freeze("R.Toe.Tip", 85))
    code, out, err = _run(capsys, "ik", model, stuck, "-o", tmp_path / "stuck.mot")
    assert code == EXIT_NOT_TRUSTWORTHY, out + err
    assert "NOT TRUSTWORTHY" in out + err and "IK: marker R.Toe.Tip is off in" in out + err
    assert "--weight R.Toe.Tip=0" in out + err
    assert "(0, 0, 0)" not in out + err  # a frozen marker is not a zero written for a missing sample
    code, out, err = _run(capsys, "ik", model, stuck, "-o", tmp_path / "without.mot", "--weight", "R.Toe.Tip=0")
    assert code == 0, out + err
    out_dir = tmp_path / "cal"
    code, out, err = _run(capsys, "calibrate", model, stuck, "--height", 1.80, "--frames", 10, "-o", out_dir)
    assert code == EXIT_NOT_TRUSTWORTHY, out + err
    health = json.loads((out_dir / "calibration.json").read_text())["health"]
    assert any(p.startswith("trial stuck: marker R.Toe.Tip is off in") for p in health["problems"]), health["problems"]
    assert "R.Toe.Tip" in health["checks"]["off_markers"]["markers"]["trial stuck"]


def _zero(marker, frames):
    def change(x, names):
        x[frames, names.index(marker)] = 0.0
    return change


def test_a_marker_written_as_zeros_where_missing_is_named_so(capsys, posed_walk, tmp_path):
    """qa27r R6: an exporter writing a missing sample as 0 0 0 (read as data at the lab origin, as
    OpenSim reads it): R.ASIS so in 12 of 211 frames exits 3 naming the zeros as the likely cause;
    in 3 frames it passes with a caution saying the same."""
    model, trial = posed_walk
    zeros = _write(trial, tmp_path / "zeros.trc", _zero("R.ASIS", slice(60, 72)))
    code, out, err = _run(capsys, "ik", model, zeros, "-o", tmp_path / "zeros.mot")
    assert code == EXIT_NOT_TRUSTWORTHY, out + err
    assert ("the samples of R.ASIS in 12 of its 12 off frames are exactly (0, 0, 0), the lab origin: missing samples "
            "written as zeros?") in out + err
    health = inverse_kinematics(load_model(model), read_trc(zeros), quiet=True).health
    assert health["checks"]["off_markers"]["markers"]["IK"]["R.ASIS"]["at_origin"] == 12
    few = _write(trial, tmp_path / "zeros3.trc", _zero("R.ASIS", slice(60, 63)))
    health = inverse_kinematics(load_model(model), read_trc(few), quiet=True).health
    assert health["trustworthy"], health["problems"]
    assert "R.ASIS in 3 of its 3 off frames are exactly (0, 0, 0)" in health["checks"]["off_markers"]["caution"]


def test_a_short_burst_of_swapped_labels_counts_against_the_failed_frames(capsys, posed_walk, tmp_path):
    """qa24 F12c: the left and right toe labels swapped in 12 of 211 frames (5.7 %, an auto-labelling
    flip) are off frames counted with the failed ones (exit 3); in 6 frames (2.8 %) the verdict
    passes with a caution naming the markers and frames."""
    model, trial = posed_walk
    swapped = _write(trial, tmp_path / "swap12.trc", _swap("R.Toe.Tip", "L.Toe.Tip", slice(100, 112)))
    code, out, err = _run(capsys, "ik", model, swapped, "-o", tmp_path / "swap12.mot")
    assert code == EXIT_NOT_TRUSTWORTHY, out + err
    health = inverse_kinematics(load_model(model), read_trc(swapped), quiet=True).health
    assert health["checks"]["failed_frames"]["off"] == {"IK": 12}, health["checks"]["failed_frames"]
    assert "IK 0 of 211 and 12 frames off (frames 100-111" in health["checks"]["failed_frames"]["problem"]
    assert {"R.Toe.Tip", "L.Toe.Tip"} <= set(health["checks"]["off_markers"]["markers"]["IK"])  # and the foot they drag
    few = _write(trial, tmp_path / "swap6.trc", _swap("R.Toe.Tip", "L.Toe.Tip", slice(100, 106)))
    health = inverse_kinematics(load_model(model), read_trc(few), quiet=True).health
    assert health["trustworthy"], health["problems"]
    assert any("Toe.Tip is off in 6 of 211 frames (frames 100-105)" in c for c in health["cautions"]), health["cautions"]
