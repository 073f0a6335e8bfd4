"""`osimcal calibrate` as a person runs it, in a subprocess: a progress bar on a terminal (a
pseudo-terminal here) during the bootstrap, no line printed twice, no bar when stderr is not a
terminal or with -q; an output folder that is never overwritten without --overwrite; and the
written setup_calibrate.xml, moved with its project folder and rerun, giving the same results.

The job: the shipped whole-body model on the first second of the shipped throw1 (as a .trc),
3 iterations, a 20-frame polish and 20 bootstrap resamples (the bootstrap: 2-4 s, long enough for its bar)."""

from __future__ import annotations

import json
import os
import pty
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from osimcal.calibration.calibrate import CalibrationOptions
from osimcal.calibration.default_job import free_axes
from osimcal.calibration.setup import CalibrationSetup, read_setup, write_setup
from osimcal.errors import OsimcalWarning
from osimcal.mocap import read_markers, write_trc

from .conftest import REPO

MODELS = REPO / "models"
ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", COLUMNS="100")


def _project(folder: Path) -> Path:
    """folder/data/throw1.trc and folder/setup.xml (output: folder/out); returns the setup."""
    (folder / "data").mkdir(parents=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        trial = read_markers(MODELS / "sample" / "throw1.c3d")
    write_trc(folder / "data" / "throw1.trc", trial.between(trial.times[0], trial.times[0] + 1.0))
    model = MODELS / "osim" / "wholebody.osim"
    options = CalibrationOptions(frames=15, max_iterations=3, polish_frames=20, bootstrap=20, uncertain=free_axes(model))
    setup = CalibrationSetup(model_file=model, trial_files=(folder / "data" / "throw1.trc",), height=1.865, mass=75.0,
                             lab_axes="zup", filter_cutoff=5.0, results_directory=folder / "out", options=options)
    return write_setup(setup, folder / "setup.xml")


def _calibrate(*args, cwd, terminal: bool = False) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of `python -m osimcal calibrate ARGS`; stderr on a
    pseudo-terminal when `terminal`."""
    command = [sys.executable, "-m", "osimcal", "calibrate", *map(str, args)]
    if not terminal:
        done = subprocess.run(command, capture_output=True, text=True, cwd=cwd, env=ENV, timeout=600)
        return done.returncode, done.stdout, done.stderr
    master, slave = pty.openpty()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=slave, cwd=cwd, env=ENV)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed its end
            break
        if not data:
            break
        chunks.append(data)
    out = process.stdout.read().decode()
    process.wait(timeout=600)
    os.close(master)
    return process.returncode, out, b"".join(chunks).decode()


def _lines(text: str) -> list[str]:
    """The finished lines of a terminal stream: bar redraws (\\r ... erased) removed."""
    lines = []
    for line in text.replace("\r\n", "\n").split("\n"):
        kept = line.split("\r")[-1].replace("\x1b[K", "")
        if kept.strip():
            lines.append(kept)
    return lines


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    """The job run once with stderr on a pseudo-terminal: (project folder, status, stdout, stderr)."""
    folder = tmp_path_factory.mktemp("project")
    setup = _project(folder)
    status, out, err = _calibrate("--setup", setup, cwd=folder, terminal=True)
    assert status == 0, err[-2000:]
    return folder, out, err


def test_terminal_shows_a_bar_during_the_bootstrap(first_run):
    _, out, err = first_run
    bars = [part for part in re.split(r"[\r\n]", err) if re.match(r"bootstrap \[[#.]+\] \d+/20 [\d.]+/s left \d+:\d\d", part)]
    assert bars, f"no bootstrap bar on the terminal: {err[-1500:]!r}"
    assert "bootstrap: 20 resamples" in err and "iteration 3: mean marker distance" in err


def test_no_line_is_printed_twice(first_run):
    _, out, err = first_run
    lines = _lines(err) + _lines(out)
    assert len(lines) > 20
    twice = sorted({line for line in lines if lines.count(line) > 1})
    assert not twice, twice
    assert not any("iteration 1:" in line for line in _lines(out)), "iterations are events (stderr), not the summary"
    assert "calibration: not converged after 3 iterations" in out and "throw1: 101 frames" in out


def test_no_bar_off_a_terminal_and_nothing_with_q(first_run, tmp_path):
    folder, _, _ = first_run
    status, out, err = _calibrate("--setup", folder / "setup.xml", "-o", tmp_path / "plain", cwd=folder)
    assert status == 0, err[-2000:]
    assert "\r" not in err and "\x1b" not in err and "iteration 3: mean marker distance" in err
    status, out, err = _calibrate("-q", "--setup", folder / "setup.xml", "-o", tmp_path / "quiet", cwd=folder)
    lines = err.splitlines()
    assert status == 0 and "warning: stopped after 3 iterations without meeting the 5 % rule" in lines, err
    assert all(line.startswith("warning: ") for line in lines), err  # -q: the warnings only
    assert "calibration: not converged after 3 iterations" in out


def _results(folder: Path) -> dict:
    summary = json.loads((folder / "calibration.json").read_text())
    return {**summary["segment_lengths_m"], **{f"factor {k}": v for k, v in summary["factors"].items()},
            **{f"ci {k}": v["ci95"][1] for k, v in summary["uncertainty"]["lengths_m"].items()}}


def test_written_setup_moved_with_its_project_gives_the_same_results(first_run, tmp_path):
    folder, _, _ = first_run
    written = read_setup(folder / "out" / "setup_calibrate.xml")
    text = (folder / "out" / "setup_calibrate.xml").read_text()
    assert "<trial_files>../data/throw1.trc</trial_files>" in text and "<results_directory>.</results_directory>" in text
    assert written.model_file == (MODELS / "osim" / "wholebody.osim").resolve(), "far from the project: absolute"
    moved = tmp_path / "deeper" / "elsewhere"
    shutil.copytree(folder, moved)
    status, _, err = _calibrate("-q", "--setup", moved / "out" / "setup_calibrate.xml", "-o", moved / "again", cwd=tmp_path)
    assert status == 0, err[-2000:]
    before, after = _results(folder / "out"), _results(moved / "again")
    assert set(before) == set(after) and len(before) > 40
    for key, value in before.items():
        assert after[key] == pytest.approx(value, abs=1e-9), key


def test_a_non_empty_output_folder_needs_overwrite(first_run, tmp_path):
    folder, _, _ = first_run
    project = tmp_path / "project"
    shutil.copytree(folder, project)
    out = project / "out"
    listing = sorted(p.relative_to(out) for p in out.rglob("*"))
    status, _, err = _calibrate("-q", "--setup", out / "setup_calibrate.xml", cwd=project)
    assert status == 2 and f"output folder {out} is not empty" in err and "--overwrite" in err, err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == listing, "nothing touched"
    # qa27 F9: the setup the previous run wrote is an input of this one: replacing the run would replace it
    status, _, err = _calibrate("-q", "--setup", out / "setup_calibrate.xml", "--overwrite", cwd=project)
    assert status == 2 and "--overwrite would delete or replace inputs of this run" in err, err
    assert str(out / "setup_calibrate.xml") in err and "another folder with -o" in err, err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == listing, "nothing touched"
    setup = project / "setup.xml"  # the same run, from a setup of the user's beside the folder
    write_setup(read_setup(out / "setup_calibrate.xml"), setup)
    (out / "gone_trial_marker_errors.sto").write_text("old")  # a trial of an older run (no manifest lists it)
    (out / "my_notes.txt").write_text("subject sheet")  # qa21 9: a lab's notes beside the results were deleted
    (out / "compare").mkdir()
    (out / "compare" / "by_hand.csv").write_text("length,mm\n")
    status, _, err = _calibrate("-q", "--setup", setup, "--overwrite", cwd=project)
    assert status == 0, err[-2000:]
    assert not (out / "gone_trial_marker_errors.sto").exists(), "the previous run's files are replaced"
    assert (out / "my_notes.txt").read_text() == "subject sheet" and (out / "compare" / "by_hand.csv").is_file()
    assert f"kept in {out} (not written by osimcal's previous run there): compare, my_notes.txt" in err, err
    kept = {Path("my_notes.txt"), Path("compare"), Path("compare") / "by_hand.csv"}
    assert sorted(p.relative_to(out) for p in out.rglob("*") if p.relative_to(out) not in kept) == listing
    assert not [p.name for p in project.iterdir() if p.name.startswith(".")], "no staging folder left"
    assert _results(out) == pytest.approx(_results(folder / "out"), abs=1e-9)
    # --overwrite never empties a folder that holds something else than a run
    other = project / "data"
    status, _, err = _calibrate("-q", "--setup", out / "setup_calibrate.xml", "-o", other, "--overwrite", cwd=project)
    assert status == 2 and "holds no osimcal run" in err and (other / "throw1.trc").is_file(), err


def test_two_runs_into_one_folder_the_second_is_refused(tmp_path):
    """qa21 14: two runs started together into one new folder both exited 0, and the one that finished
    last replaced the other's results. The folder is taken when a run starts: the second is refused."""
    from osimcal.errors import ConfigError
    from osimcal.output_folder import LOCK, claim_output_folder

    out = tmp_path / "race"
    with claim_output_folder(out) as staging:
        (staging / "calibration.json").write_text("{}")
        for overwrite in (False, True):
            with pytest.raises(ConfigError, match="is taken by another osimcal run"), claim_output_folder(out, overwrite=overwrite):
                pass
        assert (out / LOCK).is_file()
    assert (out / "calibration.json").is_file() and not (out / LOCK).exists()
    assert [p.name for p in tmp_path.iterdir()] == ["race"], "no staging or lock left"
    with pytest.raises(ConfigError, match="not empty"), claim_output_folder(out):
        pass
    with pytest.raises(RuntimeError), claim_output_folder(tmp_path / "failed"):
        raise RuntimeError("the run failed")
    assert [p.name for p in tmp_path.iterdir()] == ["race"], "a failed run leaves no folder it made"
