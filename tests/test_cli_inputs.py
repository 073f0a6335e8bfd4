"""`osimcal calibrate` on awkward inputs, in-process: two trials with the same file name in different
folders, a folder with a space in its name. The job: the shipped whole-body model on 0.4 s of the
shipped throw1 (as .trc), one iteration, no polish, no bootstrap (a few seconds)."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from osimcal.cli import main
from osimcal.errors import OsimcalWarning
from osimcal.mocap import read_markers, write_trc

from .conftest import REPO, shared_path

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


def _ik_gait2392(tmp_path, *extra) -> int:
    """osimcal ik on 0.1 s of gait2392's subject01_walk1 (its Scale marker set), errors to tmp_path/e.sto."""
    folder = shared_path("gait2392")
    return main(["ik", str(folder / "gait2392_simbody.osim"), *extra, "--markers", str(folder / "gait2392_Scale_MarkerSet.xml"),
                 "--start", "0.5", "--end", "0.6", "-o", str(tmp_path / "m.mot"), "--errors", str(tmp_path / "e.sto"),
                 "-q", "--accept-poor", "--overwrite"])


def _error_markers(sto: Path) -> list[str]:
    header = sto.read_text().split("endheader\n", 1)[1].splitlines()[0].split("\t")
    return header[header.index("failed") + 1:]


@pytest.mark.parametrize("with_setup", [False, True])
def test_ik_weight_changes_one_marker_and_the_others_stay_tracked(tmp_path, capsys, with_setup):
    """ik --weight Sternum=10, as calibrate --weight: the other markers keep their weight (the setup's
    IKTaskSet, else 1) and stay tracked (once: only Sternum was tracked, every frame failed)."""
    folder = shared_path("gait2392")
    setup = ["--setup", str(folder / "subject01_Setup_IK.xml")] if with_setup else [str(folder / "subject01_walk1.trc")]
    assert _ik_gait2392(tmp_path, *setup) == 0
    every = _error_markers(tmp_path / "e.sto")
    assert _ik_gait2392(tmp_path, *setup, "--weight", "Sternum=10") == 0
    assert _error_markers(tmp_path / "e.sto") == every and len(every) > 20
    assert _ik_gait2392(tmp_path, *setup, "--weight", "Sternum=0") == 0
    assert _error_markers(tmp_path / "e.sto") == [n for n in every if n != "Sternum"]


def test_ik_weights_leaving_too_few_markers_are_bad_input(tmp_path, capsys):
    """Weights that leave fewer than 3 of the markers the model and the trial share: exit 2 before any
    work, the message names --weight and the markers left (once: 'no marker of the trial matches')."""
    folder = shared_path("gait2392")
    trial = str(folder / "subject01_walk1.trc")
    capsys.readouterr()
    zero = [f"--weight={name}=0" for name in ("Sternum", "R.ASIS", "L.ASIS")]
    assert _ik_gait2392(tmp_path, trial, *zero) == 0  # the others stay tracked
    from osimcal.model import load_model

    names = load_model(folder / "gait2392_simbody.osim", markers=folder / "gait2392_Scale_MarkerSet.xml").marker_names
    kept = ("Sternum", "R.ASIS")
    zero = [f"--weight={name}=0" for name in names if name not in kept]
    capsys.readouterr()
    assert _ik_gait2392(tmp_path / "x", trial, *zero) == 2
    err = capsys.readouterr().err
    assert "--weight leaves 2 tracked markers (Sternum, R.ASIS)" in err and "IK needs 3" in err
    assert not (tmp_path / "x").exists()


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
    # a job started in the background by a shell (CI: `.ci/run &`) inherits SIGINT ignored, which Python
    # keeps: the child gets Ctrl-C's default back, as a terminal's foreground command has it
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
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


@pytest.mark.parametrize("command", [["info"], ["fk", "MOTION", "-o", "OUT.trc"]])
def test_a_trial_given_as_the_model_is_named_not_an_osim_model(tmp_path, capsys, command):
    """A .c3d or .trc where a model goes: the file, its suffix and the commands that read it (once 'malformed XML')."""
    trc = _trial(tmp_path / "throw.trc", 0.0)
    for trial in (MODELS / "sample" / "throw1.c3d", trc):
        args = [a.replace("MOTION", str(MODELS / "sample" / "throw1_truth.mot")).replace("OUT", str(tmp_path / "o"))
                for a in command]
        assert main([args[0], str(trial), *args[1:]]) == 2
        err = capsys.readouterr().err
        assert f"{trial}: not an OpenSim model (.osim): its suffix is '{trial.suffix}', a marker trial" in err, err
        assert "ik, calibrate and convert read it" in err and "malformed XML" not in err, err
    assert not (tmp_path / "o.trc").exists()


def test_scale_setup_with_an_unassigned_model_takes_model_on_the_command_line(tmp_path, capsys, shared):
    """A ScaleTool setup whose <model_file> and <marker_set_file> are Unassigned (as Pose2Sim's): the error says how
    to give the model; MODEL --markers on the command line give the same scaled and placed model as the setup naming them."""
    import numpy as np

    from osimcal.model import load_model

    original = shared("gait2392", "subject01_Setup_Scale.xml")
    text = original.read_text()
    for tag in ("model_file", "marker_set_file"):
        text = re.sub(f"<{tag}>[^<]*</{tag}>", f"<{tag}>Unassigned</{tag}>", text)
    text = text.replace("subject01_static.trc", str(original.parent / "subject01_static.trc"))
    setup = tmp_path / "Setup_Scale_unassigned.xml"
    setup.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        assert main(["scale", "--setup", str(setup), "-o", str(tmp_path / "none")]) == 2
        err = capsys.readouterr().err
        assert "names no <model_file>" in err and "osimcal scale MODEL.osim --setup Setup_Scale_unassigned.xml" in err, err
        model, markers = original.parent / "gait2392_simbody.osim", original.parent / "gait2392_Scale_MarkerSet.xml"
        assert main(["scale", str(model), "--markers", str(markers), "--setup", str(setup), "-o", str(tmp_path / "a")]) == 0
        assert main(["scale", "--setup", str(original), "-o", str(tmp_path / "b")]) == 0
        a, b = (load_model(tmp_path / x / "subject01_simbody.osim") for x in "ab")
    assert not (tmp_path / "none").exists() and a.marker_names == b.marker_names and len(a.markers) == 39
    q = np.zeros((1, len(a.coordinates)))
    np.testing.assert_allclose(a.marker_positions(q), b.marker_positions(q), atol=1e-9)


def test_ik_rotate_turns_the_lab_as_convert_and_calibrate_do(tmp_path, capsys):
    """ik --rotate zup on the Z-up throw1.c3d solves the same motion as ik on the trial rotated by convert --rotate zup
    (one rotation, osimcal.mocap.lab_rotation, serves ik, convert and calibrate); inverse_kinematics refuses a rotation
    it cannot apply (a trial already read) instead of ignoring it, as it did for the CLI's rotate=."""
    from osimcal.ik import inverse_kinematics
    from osimcal.mocap import read_motion
    from osimcal.model import load_model

    c3d, model = MODELS / "sample" / "throw1.c3d", MODELS / "osim" / "wholebody.osim"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        trial = read_markers(c3d)
        window = ["--start", str(trial.times[0]), "--end", str(trial.times[0] + 0.05)]
        assert main(["-q", "convert", str(c3d), "--rotate", "zup", "-o", str(tmp_path / "rotated.trc")]) == 0
        assert main(["-q", "ik", str(model), str(c3d), "--rotate", "zup", *window, "-o", str(tmp_path / "a.mot")]) == 0
        assert main(["-q", "ik", str(model), str(tmp_path / "rotated.trc"), *window, "-o", str(tmp_path / "b.mot")]) == 0
        with pytest.raises(ValueError, match="rotate applies to a trial read from a path"):
            inverse_kinematics(load_model(model), trial, rotate="zup")
    a, b = read_motion(tmp_path / "a.mot"), read_motion(tmp_path / "b.mot")
    assert a.columns == b.columns and a.n_rows == b.n_rows >= 5
    for name in a.columns:
        np.testing.assert_allclose(a.column(name), b.column(name), atol=1e-3, err_msg=name)  # deg / m, .trc precision
    assert np.ptp(a.column("pelvis_ty")) < 0.5 and np.mean(a.column("pelvis_ty")) > 0.5, "upright in OpenSim's Y-up frame"


def test_ik_tasks_reads_an_iktaskset_file(tmp_path, capsys, shared):
    """ik --tasks ik_tasks_walk.xml (walk3d's task set, no IK setup): the same motion as an IK setup that names the task
    set (<IKTaskSet file=...>, as OpenSim reads it); its unapplied markers are not tracked; the file given as --setup
    says to use --tasks; a broken task set names its file and line."""
    from osimcal.mocap import read_motion

    folder = shared("corpus", "opensim-core", "walk3d")
    model, trial, tasks = folder / "subject_walk_scaled.osim", folder / "markers_walk.trc", folder / "ik_tasks_walk.xml"
    setup = tmp_path / "setup_ik.xml"
    setup.write_text(f'<OpenSimDocument Version="40000"><InverseKinematicsTool name="w"><model_file>{model}</model_file>'
                     f'<marker_file>{trial}</marker_file><IKTaskSet file="{tasks}"/><time_range>0 0.2</time_range>'
                     '<report_errors>false</report_errors></InverseKinematicsTool></OpenSimDocument>')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        assert main(["-q", "ik", str(model), str(trial), "--tasks", str(tasks), "--end", "0.2", "-o", str(tmp_path / "a.mot"),
                     "--errors", str(tmp_path / "a.sto")]) == 0
        assert main(["-q", "ik", "--setup", str(setup), "-o", str(tmp_path / "b.mot")]) == 0
        a, b = read_motion(tmp_path / "a.mot"), read_motion(tmp_path / "b.mot")
        assert a.columns == b.columns and a.n_rows == b.n_rows == 21
        np.testing.assert_allclose(a.values, b.values, atol=1e-9)
        tracked = read_motion(tmp_path / "a.sto").columns
        assert "R.Shoulder" in tracked and "R.Biceps" not in tracked, tracked  # <apply>false</apply> in the task set
        capsys.readouterr()
        assert main(["-q", "ik", str(model), str(trial), "--setup", str(tasks), "-o", str(tmp_path / "c.mot")]) == 2
        assert f"{tasks}: is an IKTaskSet, not an IK setup" in capsys.readouterr().err
        broken = tmp_path / "broken_tasks.xml"
        broken.write_text(tasks.read_text().replace("</IKMarkerTask>", "</IKMarkerTsk>", 1))
        assert main(["-q", "ik", str(model), str(trial), "--tasks", str(broken), "-o", str(tmp_path / "d.mot")]) == 2
        err = capsys.readouterr().err
        assert re.search(rf"{re.escape(str(broken))}:\d+: malformed XML", err), err
    assert not (tmp_path / "c.mot").exists() and not (tmp_path / "d.mot").exists()
def test_scale_setup_that_names_no_output(tmp_path, capsys, shared):
    """qa21 4: a ScaleTool setup whose outputs are all Unassigned and whose MarkerPlacer is off (Pose2Sim's LSTM
    setup) exited 0 and wrote nothing. Without -o it is bad input naming why and how to give an output; with -o DIR
    the scaled model goes there under a default name (the ScaleTool's name + _scaled), the same model as the setup
    naming an <output_model_file> writes."""
    import numpy as np

    from osimcal.model import load_model

    original = shared("gait2392", "subject01_Setup_Scale.xml")
    text = original.read_text().replace("subject01_static.trc", str(original.parent / "subject01_static.trc"))
    for file in ("gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml"):
        text = re.sub(rf">\s*{file}\s*<", f">{original.parent / file}<", text)
    text = re.sub(r"(<MarkerPlacer[^>]*>\s*(<!--.*?-->\s*)?<apply>)\s*true\s*<", r"\1false<", text, flags=re.S)  # placer off
    named = tmp_path / "named.xml"
    named.write_text(text)
    unassigned = re.sub(r"<output_(model|scale)_file>[^<]*</output_(model|scale)_file>",
                        lambda m: f"<output_{m.group(1)}_file>Unassigned</output_{m.group(1)}_file>", text)
    setup = tmp_path / "nothing.xml"
    setup.write_text(unassigned)
    before = sorted(p.name for p in tmp_path.iterdir())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        assert main(["scale", "--setup", str(setup)]) == 2
        err = capsys.readouterr().err
        assert "nothing would be written" in err and "<output_model_file> and <output_scale_file> are Unassigned" in err, err
        assert "the MarkerPlacer is off" in err and "-o DIR" in err and "subject01_scaled.osim" in err, err
        assert sorted(p.name for p in tmp_path.iterdir()) == before
        assert main(["scale", "--setup", str(setup), "-o", str(tmp_path / "out")]) == 0
        assert "wrote " in capsys.readouterr().out
        assert main(["scale", "--setup", str(named), "-o", str(tmp_path / "ref")]) == 0
    a = load_model(tmp_path / "out" / "subject01_scaled.osim")
    (b_path,) = [p for p in (tmp_path / "ref").glob("*.osim")]
    b = load_model(b_path)
    q = np.zeros((1, len(a.coordinates)))
    np.testing.assert_allclose(a.marker_positions(q), b.marker_positions(q), atol=1e-9)


def test_a_reversed_time_range_is_said_to_be_reversed(tmp_path, capsys):
    """ik --start 0.3 --end 0.1 and calibrate --static-range 0.3 0.1: both times lie in the trial;
    the error says the range is reversed (not 'no frame in the time range'), and nothing is written."""
    trial = _trial(tmp_path / "walk.trc", 0.0)
    model = MODELS / "osim" / "wholebody.osim"
    assert main(["ik", str(model), str(trial), "-o", str(tmp_path / "m.mot"), "--rotate", "zup",
                 "--start", "0.3", "--end", "0.1"]) == 2
    assert "--start 0.3 is after --end 0.1" in capsys.readouterr().err
    assert _calibrate([trial], tmp_path / "out", "--static", str(trial), "--static-range", "0.3", "0.1") == 2
    assert "--static-range START 0.3 is after END 0.1" in capsys.readouterr().err
    assert not list(tmp_path.glob("m.mot")) and not (tmp_path / "out").exists()


def test_a_cut_off_above_one_trials_nyquist_names_that_trial(tmp_path, capsys):
    """Two trials, the second at a quarter of the rate: a cut-off between the two Nyquist frequencies
    is refused naming the slow trial's file and its rate, and nothing is written."""
    import dataclasses

    fast = read_markers(_trial(tmp_path / "fast.trc", 0.0))
    slow = tmp_path / "slow.trc"
    write_trc(slow, dataclasses.replace(fast, times=fast.times[::4], positions=fast.positions[::4], rate=fast.rate / 4,
                                        source=""))
    cutoff = 0.3 * fast.rate  # below the fast trial's Nyquist (0.5 rate), above the slow one's (0.125 rate)
    assert _calibrate([tmp_path / "fast.trc", slow], tmp_path / "out", "--filter", f"{cutoff:g}") == 2
    err = capsys.readouterr().err
    assert f"slow.trc ({fast.rate / 4:g} Hz): filter cut-off {cutoff:g} Hz must be between" in err
    assert f"Nyquist frequency {fast.rate / 8:g} Hz" in err and not (tmp_path / "out").exists()
