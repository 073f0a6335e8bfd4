"""The command line as a person meets it: --version, help with an example for every command,
a reader that stops early (SIGPIPE), quiet success lines, name lists on marker mismatches, and
OpenSim's IK setup outputs (output_motion_file, report_errors, results_directory)."""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import osimcal
from osimcal import cli
from osimcal.errors import OsimcalWarning
from osimcal.mocap import read_motion

from .conftest import REPO

WHOLEBODY = REPO / "models" / "osim" / "wholebody.osim"
COMMANDS = ("info", "fk", "ik", "calibrate", "convert", "scale", "report")


def _osimcal(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "osimcal", *args], capture_output=True, text=True, timeout=300, **kwargs)


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"osimcal {osimcal.__version__}" == f"osimcal {importlib.metadata.version('osimcal')}"


def test_help_has_every_command_and_an_example_each(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    top = capsys.readouterr().out
    assert top.split("\n\n")[1].strip().endswith("outputs."), "the description is whole"
    for command in COMMANDS:
        assert f"\n    {command} " in top and f"  osimcal {command}" in top, command
    for command in COMMANDS:
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        text = capsys.readouterr().out
        example = text.split("example:\n", 1)[1].splitlines()[0].strip()
        assert example.startswith(f"osimcal {command}"), (command, example)
        assert "-q, --quiet" in text


def test_a_command_parses_alike_with_only_its_own_options(capsys):
    """build_parser(argv) adds the options of argv's command only: the same namespace and help."""
    argv = ["-q", "ik", "model.osim", "trial.trc", "--start", "0.5", "--weight", "A=2"]
    assert vars(cli.build_parser().parse_args(argv)) == vars(cli.build_parser(argv).parse_args(argv))
    for command in COMMANDS:
        texts = []
        for parser in (cli.build_parser(), cli.build_parser([command, "--help"])):
            with pytest.raises(SystemExit):
                parser.parse_args([command, "--help"])
            texts.append(capsys.readouterr().out)
        assert texts[0] == texts[1], command


def _piped(reader: str) -> subprocess.CompletedProcess:
    command = f"set -o pipefail; '{sys.executable}' -m osimcal info '{WHOLEBODY}' --json | {reader}"
    return subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=120)


def test_reader_that_stops_early_gets_no_traceback():
    """`osimcal info --json | head -1`: the first line and no traceback. A reader that is gone before
    osimcal writes (`| true`) makes every run meet the closed pipe: the shell's SIGPIPE status, 141."""
    done = _piped("head -1")
    assert done.stdout == "{\n" and done.stderr == "" and done.returncode in (0, cli.EXIT_BROKEN_PIPE), done.stderr[-500:]
    done = _piped("true")
    assert done.stderr == "" and done.returncode == cli.EXIT_BROKEN_PIPE, done.stderr[-500:]


def test_convert_model_says_what_it_wrote(tmp_path, capsys, shared):
    from .builders import legacy_model_30000

    legacy = tmp_path / "legacy.osim"
    legacy.write_text(legacy_model_30000())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        assert cli.main(["convert", str(shared("arm26", "arm26.osim")), "-o", str(tmp_path / "arm.glb"), "--allow-missing-meshes"]) == 0
        assert cli.main(["convert", str(legacy), "-o", str(tmp_path / "new.osim")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == [f"wrote {tmp_path / 'arm.glb'}: a posed scene", f"wrote {tmp_path / 'new.osim'}"]


def test_marker_mismatch_lists_the_names(tmp_path, capsys):
    trial = tmp_path / "lab.trc"
    from osimcal.mocap import MarkerTrajectories, write_trc

    times = np.arange(20) / 100.0
    write_trc(trial, MarkerTrajectories(times, ("LabA", "LabB"), np.random.default_rng(0).normal(size=(20, 2, 3)), 100.0, "", {}))
    assert cli.main(["-q", "calibrate", str(WHOLEBODY), str(trial), "--height", "1.8", "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "no model marker appears in the trials" in err and "LabA, LabB" in err and "RFWT" in err and "LTARI" in err
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out.*")), "nothing left behind"


def _arm26_setup(shared, folder: Path, *, report_errors: str | None, name: str = "elbow", results: str = "results") -> Path:
    """arm26's IK setup copied into `folder`, its files pointing back at ../shared."""
    text = shared("arm26", "arm26_Setup_InverseKinematics.xml").read_text()

    def element(tag, value):
        return re.sub(f"<{tag}>[^<]*</{tag}>", "" if value is None else f"<{tag}>{value}</{tag}>", text)

    text = text.replace('name="arm26"', f'name="{name}"')
    text = element("model_file", shared("arm26", "arm26.osim"))
    text = element("marker_file", shared("arm26", "arm26_elbow_flex.trc"))
    text = element("results_directory", results)
    text = element("output_motion_file", "motion/arm_ik.mot")
    text = element("report_errors", report_errors)
    setup = folder / "setup_ik.xml"
    setup.write_text(text)
    return setup


def test_ik_setup_outputs_as_opensim_writes_them(shared, tmp_path, capsys):
    """report_errors (true by default) -> <results_directory>/<name>_ik_marker_errors.sto, the
    motion at <output_motion_file>, both relative to the setup's folder (OpenSim 4.6's
    InverseKinematicsTool::run); -o moves both; false writes no errors."""
    folder = tmp_path / "setups"
    folder.mkdir()
    setup = _arm26_setup(shared, folder, report_errors=None)
    (tmp_path / "elsewhere").mkdir()
    done = subprocess.run([sys.executable, "-m", "osimcal", "-q", "ik", "--setup", str(setup)], capture_output=True, text=True,
                          cwd=tmp_path / "elsewhere", timeout=300)
    assert done.returncode == 0, done.stderr
    errors = folder / "results" / "elbow_ik_marker_errors.sto"
    assert sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()) == [
        "motion/arm_ik.mot", "results/elbow_ik_marker_errors.sto", "setup_ik.xml"]
    assert not list((tmp_path / "elsewhere").iterdir())
    table = read_motion(errors)
    assert table.columns[:3] == ("total_squared_error", "marker_error_RMS", "marker_error_max")
    markers = [c for c in table.columns[3:] if c != "failed"]
    distances = np.column_stack([table.column(m) for m in markers])
    # the file's values are written to 1e-8 (m, m^2)
    np.testing.assert_allclose(table.column("total_squared_error"), np.nansum(distances**2, axis=1), rtol=0, atol=2e-8)
    np.testing.assert_allclose(table.column("marker_error_max"), np.nanmax(distances, axis=1), rtol=0, atol=2e-8)
    assert table.column("marker_error_max").mean() > 1e-4, "errors large enough for the comparison to mean something"
    assert read_motion(folder / "motion" / "arm_ik.mot").n_rows == table.n_rows
    # -o: both outputs beside it, nothing near the setup
    out = tmp_path / "run" / "walk.mot"
    assert cli.main(["-q", "ik", "--setup", str(setup), "-o", str(out)]) == 0
    assert sorted(p.name for p in out.parent.iterdir()) == ["elbow_ik_marker_errors.sto", "walk.mot"]
    # report_errors false: no errors file
    quiet = tmp_path / "quiet"
    quiet.mkdir()
    assert cli.main(["-q", "ik", "--setup", str(_arm26_setup(shared, quiet, report_errors="false"))]) == 0
    assert sorted(p.relative_to(quiet).as_posix() for p in quiet.rglob("*") if p.is_file()) == ["motion/arm_ik.mot", "setup_ik.xml"]
    capsys.readouterr()


def _writing_commands(shared, tmp_path: Path) -> dict:
    """{name: (argv, outputs)} of every command that writes files (calibrate's folder has its own test)."""
    arm, trial = shared("arm26", "arm26.osim"), shared("arm26", "arm26_elbow_flex.trc")
    motion = shared("arm26", "OutputReference", "arm26_InverseKinematics.mot")
    scale_setup = shared("gait2392", "subject01_Setup_Scale.xml")
    scaled = tmp_path / "scaled"
    return {
        "ik": (["ik", arm, trial, "--end", "0.1", "-o", tmp_path / "a.mot", "--errors", tmp_path / "a.sto"],
               [tmp_path / "a.mot", tmp_path / "a.sto"]),
        "ik --setup": (["ik", "--setup", _arm26_setup(shared, tmp_path, report_errors=None), "--end", "0.1"],
                       [tmp_path / "motion" / "arm_ik.mot", tmp_path / "results" / "elbow_ik_marker_errors.sto"]),
        "fk": (["fk", arm, motion, "-o", tmp_path / "fk.trc"], [tmp_path / "fk.trc"]),
        "scale": (["scale", arm, "--height", "1.8", "--model-height", "1.5", "-o", tmp_path / "u.osim"], [tmp_path / "u.osim"]),
        "scale --setup": (["scale", "--setup", scale_setup, "-o", scaled],
                          [scaled / n for n in ("subject01_scaledOnly.osim", "subject01_scaleSet_applied.xml",
                                                "subject01_static_output.mot", "subject01_simbody.osim")]),
        "convert": (["convert", trial, "-o", tmp_path / "c.trc"], [tmp_path / "c.trc"]),
        "convert .glb": (["convert", arm, "-o", tmp_path / "arm.glb", "--allow-missing-meshes"], [tmp_path / "arm.glb"]),
    }


@pytest.mark.parametrize("command", ["ik", "ik --setup", "fk", "scale", "scale --setup", "convert", "convert .glb"])
def test_an_existing_output_is_replaced_only_with_overwrite(shared, tmp_path, capsys, command):
    """The output-folder policy for every command that writes files: a second run into the same outputs is exit 2
    naming the file and --overwrite, and touches nothing (once scale --setup and ik replaced them); --overwrite replaces."""
    argv, outputs = _writing_commands(shared, tmp_path)[command]
    argv = ["-q", *map(str, argv)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert cli.main(argv) == 0
        assert all(p.is_file() for p in outputs), outputs
        for p in outputs:
            p.write_bytes(b"a previous run")
        capsys.readouterr()
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert f"output {outputs[0]}" in err and "--overwrite" in err, err
        assert all(p.read_bytes() == b"a previous run" for p in outputs)
        assert cli.main([*argv, "--overwrite"]) == 0
    assert all(p.read_bytes() != b"a previous run" for p in outputs)


def test_options_may_come_between_the_positionals(capsys):
    """qa21 10: `calibrate MODEL --height 1.8 TRIAL` and `ik MODEL --markers SET.xml TRIAL` failed with
    'unrecognized arguments: TRIAL' under the top-level usage."""
    import pytest

    from osimcal.cli import build_parser

    argv = ["calibrate", "m.osim", "--height", "1.8", "--mass", "72.6", "walk1.trc", "walk2.trc", "-o", "x"]
    args = build_parser(argv).parse_args(argv)
    assert (args.model, args.trials, args.height, args.mass, args.output) == ("m.osim", ["walk1.trc", "walk2.trc"], 1.8, 72.6, "x")
    argv = ["ik", "m.osim", "--markers", "set.xml", "walk1.trc", "-o", "x.mot"]
    args = build_parser(argv).parse_args(argv)
    assert (args.model, args.markers, args.trial, args.output) == ("m.osim", "set.xml", "walk1.trc", "x.mot")
    argv = ["ik", "m.osim", "walk1.trc", "--bogus"]
    with pytest.raises(SystemExit) as info:
        build_parser(argv).parse_args(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and "usage: osimcal ik" in err and "osimcal ik: error: unrecognized arguments: --bogus" in err, err


def test_every_rotate_option_has_one_help_naming_every_form():
    """qa27 F14: `--rotate yup` is accepted (identity) but --help named only 'zup', 'none' or 9
    numbers, in three different texts (ik, calibrate, convert). One text, naming 'yup' too; each
    form it names is read as it says."""
    import argparse

    from osimcal.mocap import lab_rotation

    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    helps = {name: a.help for name, p in sub.choices.items() for a in p._actions if "--rotate" in a.option_strings}
    assert set(helps) == {"ik", "calibrate", "convert"} and len(set(helps.values())) == 1, helps
    text = helps["ik"]
    assert all(f"'{form}'" in text for form in ("zup", "yup", "none", "1,0,0,0,0,1,0,-1,0")), text
    assert np.array_equal(lab_rotation("yup"), np.eye(3)) and np.array_equal(lab_rotation("none"), np.eye(3))
    p = np.array([1.0, 2.0, 3.0])
    assert np.array_equal(lab_rotation("zup") @ p, [1.0, 3.0, -2.0])
    assert np.array_equal(lab_rotation("1,0,0,0,0,1,0,-1,0"), lab_rotation("zup"))
