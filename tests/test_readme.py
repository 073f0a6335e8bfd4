"""The README's commands as a new user runs them: a clean copy of the repository (its tracked
files only), a fresh venv, the newest packages pip resolves. The first command sets up and runs
the default job; the second sets up the test extra and runs pytest (here on two tests, picked
with PYTEST_ADDOPTS: the whole suite is what CI itself is running). Then `pip install .` (not
editable) in another fresh venv runs `osimcal calibrate` from an unrelated folder: the default
job on the models and sample the wheel carries (without its bootstrap there: the first test ran
the whole job, this one is about the install).

Minutes of installing and two default jobs: run in CI (.ci/run sets OSIMCAL_FRESH_VENV=1) or
when asked for; skipped otherwise, with the reason."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import REPO

pytestmark = pytest.mark.skipif(os.environ.get("OSIMCAL_FRESH_VENV") != "1",
                                reason="installs fresh venvs and runs the default job twice (minutes): set OSIMCAL_FRESH_VENV=1 "
                                       "(CI's .ci/run does)")

ENV = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "PYTHON", "PYTEST"))}
ENV.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
           PATH=os.pathsep.join(p for p in os.environ["PATH"].split(os.pathsep) if not p.startswith(sys.prefix)))


def readme_commands() -> list[str]:
    """The two fenced commands of the README's 'Two commands' section, in order."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## Two commands", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"```\n(.*?)\n```", section, flags=re.S)
    assert len(commands) == 2, commands
    return commands


def _clean_copy(target: Path) -> Path:
    """The repository's tracked files (as a fresh clone has them) copied to `target`."""
    listed = subprocess.run(["git", "-C", str(REPO), "ls-files", "-z"], capture_output=True, timeout=60)
    if listed.returncode != 0:
        pytest.skip(f"not a git checkout: {listed.stderr.decode()[:200]}")
    for name in listed.stdout.decode().split("\0"):
        if name and (REPO / name).is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, target / name)
    return target


def _bash(command: str, cwd: Path, **env) -> subprocess.CompletedProcess:
    done = subprocess.run(["bash", "-c", f"set -e; {command}"], cwd=cwd, capture_output=True, text=True, timeout=1800,
                          env=dict(ENV, **env))
    assert done.returncode == 0, f"{command}\n--- stdout\n{done.stdout[-3000:]}\n--- stderr\n{done.stderr[-3000:]}"
    return done


def _check_default_job(folder: Path, stdout: str, bootstrap: bool = True) -> None:
    summary = json.loads((folder / "calibration.json").read_text())
    truth = re.findall(r"truth [\d.]+ \(error ([-+][\d.]+)\)", stdout)
    assert len(truth) == 20 and max(abs(float(e)) for e in truth) < 2.0, truth
    measured = {name for name, entry in summary["lengths"].items() if entry["measured"]}
    assert 0 < len(measured) < 20  # the feet's talus->calcn (and more) follow their parent
    assert set(summary["uncertainty"]["lengths_m"]) == measured  # an interval for every measured length, only those
    assert summary["uncertainty"]["resamples"] == (20 if bootstrap else 0)
    html = (folder / "report.html").read_text(encoding="utf-8")
    assert 'id="osimcal-scene"' in html and "truth (mm)" in html


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    """A clean copy of the repository, beside a link to ../shared so that its tests find the data."""
    parent = tmp_path_factory.mktemp("fresh")
    copy = _clean_copy(parent / "osimcal")
    if (REPO.parent / "shared").is_dir():
        (parent / "shared").symlink_to(REPO.parent / "shared", target_is_directory=True)
    return copy


def test_readme_commands_in_a_fresh_venv(clone):
    first, second = readme_commands()
    done = _bash(first, clone)
    assert "running the default job" in done.stdout
    _check_default_job(clone / "osimcal_output" / "sample_calibration", done.stdout)
    done = _bash(second, clone, PYTEST_ADDOPTS="-p no:cacheprovider tests/test_cli.py::test_version "
                                               "tests/test_cli.py::test_help_has_every_command_and_an_example_each")
    assert re.search(r"\b2 passed\b", done.stdout) and "failed" not in done.stdout, done.stdout[-1500:]


def test_pip_install_runs_the_default_job_from_any_folder(clone, tmp_path):
    venv = tmp_path / "venv"
    _bash(f"python3 -m venv '{venv}' && '{venv}/bin/pip' install --quiet '{clone}'", tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = _bash(f"'{venv}/bin/osimcal' --version && '{venv}/bin/osimcal' calibrate --bootstrap 0", elsewhere)
    assert done.stdout.startswith("osimcal ") and "running the default job" in done.stdout
    _check_default_job(elsewhere / "osimcal_output" / "sample_calibration", done.stdout, bootstrap=False)
    installed = _bash(f"'{venv}/bin/python' -c 'import osimcal, pathlib; print(pathlib.Path(osimcal.__file__).parent)'", tmp_path)
    package = Path(installed.stdout.strip())
    assert (package / "shipped" / "osim" / "wholebody.osim").is_file() and not str(package).startswith(str(clone))
    # report run again on the folder gives the run's own report: the truth columns the default job asked for too
    lengths = elsewhere / "osimcal_output" / "sample_calibration" / "report_lengths.csv"
    first = lengths.read_text()
    _bash(f"'{venv}/bin/osimcal' -q report osimcal_output/sample_calibration", elsewhere)
    assert "truth_mm" in first.splitlines()[0] and "minus_truth_mm" in first.splitlines()[0] and lengths.read_text() == first
    # the run is refused a second time into the same folder, and says how to replace it
    again = subprocess.run(["bash", "-c", f"'{venv}/bin/osimcal' -q calibrate --bootstrap 0"], cwd=elsewhere, capture_output=True,
                           text=True, timeout=600, env=ENV)
    assert again.returncode == 2 and "--overwrite" in again.stderr, again.stderr
