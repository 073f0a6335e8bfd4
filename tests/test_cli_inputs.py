"""`osimcal calibrate` on awkward inputs, in-process: two trials with the same file name in different
folders, a folder with a space in its name. The job: the shipped whole-body model on 0.4 s of the
shipped throw1 (as .trc), one iteration, no polish, no bootstrap (a few seconds)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from osimcal.cli import main
from osimcal.errors import OsimcalWarning
from osimcal.mocap import read_markers, write_trc

from .conftest import REPO

MODELS = REPO / "models"
FAST = ["--height", "1.865", "--mass", "75", "--rotate", "zup", "--frames", "8", "-q"]


def _trial(path: Path, start: float) -> Path:
    """0.4 s of the shipped throw1 from `start` (s after its first frame), written to `path` (.trc)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        trial = read_markers(MODELS / "sample" / "throw1.c3d")
    path.parent.mkdir(parents=True, exist_ok=True)
    t0 = trial.times[0] + start
    write_trc(path, trial.between(t0, t0 + 0.4))
    return path


def _calibrate(trials, out: Path, *extra) -> int:
    return main(["calibrate", str(MODELS / "osim" / "wholebody.osim"), *map(str, trials), *FAST, "-o", str(out), *extra])


def test_trials_with_the_same_file_name_keep_their_own_outputs(tmp_path, capsys):
    """a/walk.trc and b/walk.trc: two motions, two entries of calibration.json["ik"], both in the summary."""
    a = _trial(tmp_path / "a" / "walk.trc", 0.0)
    b = _trial(tmp_path / "b" / "walk.trc", 0.5)
    assert _calibrate([a, b], tmp_path / "out", "--accept-poor") == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "out" / "calibration.json").read_text())
    assert sorted(summary["ik"]) == ["a_walk", "b_walk"]
    motions = sorted(p.name for p in (tmp_path / "out").glob("*_ik.mot"))
    assert motions == ["a_walk_ik.mot", "b_walk_ik.mot"]
    assert "a_walk" in out and "b_walk" in out
    first, second = ((tmp_path / "out" / m).read_text() for m in motions)
    assert first != second  # each its own trial's motion


def test_paths_with_spaces_run_report_and_rerun(tmp_path, capsys):
    """A trial in "my data/walk 1.trc", outputs in "space run": the report finds the measured markers, and the
    written setup_calibrate.xml reruns (its <trial_files> once split the path at the space)."""
    trial = _trial(tmp_path / "my data" / "walk 1.trc", 0.0)
    first = tmp_path / "space run"
    assert _calibrate([trial], first, "--accept-poor") == 0
    err = capsys.readouterr().err
    assert "unknown marker file type" not in err
    assert "without the measured markers" not in (first / "report.md").read_text()
    again = tmp_path / "second run"
    assert main(["calibrate", "--setup", str(first / "setup_calibrate.xml"), "-o", str(again), "-q", "--accept-poor"]) == 0
    first_summary, second = (json.loads((f / "calibration.json").read_text()) for f in (first, again))
    assert list(second["ik"]) == ["walk 1"]
    assert second["segment_lengths_m"] == pytest.approx(first_summary["segment_lengths_m"], abs=1e-9)


def test_weight_changes_one_marker_and_the_others_stay_tracked(tmp_path, capsys):
    """--weight RKNE=5: RKNE at 5, the 39 other markers at 1 (once: only RKNE tracked, and the run failed
    for lack of markers); the written setup says so and reads back the same."""
    trial = _trial(tmp_path / "walk.trc", 0.0)
    assert _calibrate([trial], tmp_path / "out", "--weight", "RKNE=5", "--accept-poor") == 0
    from osimcal.calibration import read_setup

    weights = read_setup(tmp_path / "out" / "setup_calibrate.xml").options.weights
    assert len(weights) == 40 and weights["RKNE"] == 5.0
    assert {w for name, w in weights.items() if name != "RKNE"} == {1.0}


def test_weight_of_an_unknown_marker_is_bad_input(tmp_path, capsys):
    trial = _trial(tmp_path / "walk.trc", 0.0)
    assert _calibrate([trial], tmp_path / "out", "--weight", "RKNEE=2") == 2
    err = capsys.readouterr().err
    assert "--weight 'RKNEE=2'" in err and "no marker 'RKNEE'" in err and "did you mean 'RKNE'?" in err
    assert not (tmp_path / "out").exists()
    model = MODELS / "osim" / "wholebody.osim"
    assert main(["ik", str(model), str(trial), "-o", str(tmp_path / "m.mot"), "--rotate", "zup", "--weight", "LKNEE=2"]) == 2
    assert "did you mean 'LKNE'?" in capsys.readouterr().err


def test_a_single_bootstrap_resample_is_bad_input(tmp_path, capsys):
    trial = _trial(tmp_path / "walk.trc", 0.0)
    assert _calibrate([trial], tmp_path / "out", "--bootstrap", "1") == 2
    err = capsys.readouterr().err
    assert "bootstrap" in err and "at least 2" in err and not (tmp_path / "out").exists()


def test_ctrl_c_exits_130_with_one_line_and_leaves_nothing(tmp_path):
    """SIGINT during the calibration: exit 130, 'osimcal: interrupted' as the last line of stderr, no
    traceback, and neither the output folder nor its staging folder left behind."""
    import os
    import signal
    import subprocess
    import sys

    trial = _trial(tmp_path / "data" / "walk.trc", 0.0)
    command = [sys.executable, "-m", "osimcal", "calibrate", str(MODELS / "osim" / "wholebody.osim"), str(trial),
               *[a for a in FAST if a != "-q"], "--bootstrap", "500", "-o", str(tmp_path / "out")]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
    seen = []
    for line in process.stderr:  # interrupt once the calibration is under way (its staging folder exists)
        seen.append(line)
        if "iteration 1" in line:
            break
    assert any(p.name.endswith(".new") for p in tmp_path.iterdir()), "".join(seen)
    process.send_signal(signal.SIGINT)
    rest = process.stderr.read()
    assert process.wait(timeout=120) == 130, rest
    assert "Traceback" not in rest and rest.strip().splitlines()[-1] == "osimcal: interrupted", rest
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]
