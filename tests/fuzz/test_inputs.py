"""Crash and silent-garbage classes found by mutation fuzzing, each a regression test: the bad input
gives an osimcal error naming the file (and the element, line, frame or marker), never a traceback
from deep inside nor a result computed from garbage."""

from __future__ import annotations

import re
import shutil
import warnings

import numpy as np
import pytest

from osimcal.errors import MocapFormatError, OsimcalError, OsimcalWarning, OsimParseError
from osimcal.kinematics.motion import coordinates_from_motion
from osimcal.mocap import read_motion, read_trc
from osimcal.model import load_model


def _edited(src, dst, pattern, replacement, count=1):
    text = src.read_text(encoding="utf-8")
    new, n = re.subn(pattern, replacement, text, count=count)
    assert n >= 1, f"pattern {pattern!r} not found in {src}"
    dst.write_text(new, encoding="utf-8")
    return dst


@pytest.fixture
def arm26(shared):
    return shared("arm26", "arm26.osim")


def _refused(path, *words, error=OsimcalError, loader=load_model):
    with pytest.raises(error) as info:
        loader(path)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, message
    return message


MODEL_EDITS = {  # what the fuzzer found accepted or crashing: (pattern, replacement, count, words of the error)
    "duplicate joint names": (r'<CustomJoint name="r_elbow">', '<CustomJoint name="r_shoulder">', 1,
                              "joint name 'r_shoulder' is used twice"),
    "duplicate body names": (r'<Body name="r_ulna_radius_hand">', '<Body name="r_humerus">', 1, "body name 'r_humerus' is used twice"),
    "NaN in a function": (r"<coefficients>[^<]*</coefficients>", "<coefficients> nan 0</coefficients>", 1, "not finite"),
    "inverted range": (r"<range>[^<]*</range>", "<range>1 -1</range>", 1, "minimum above its maximum"),
    "negative mass": (r"<mass>[^<]*</mass>", "<mass>-2</mass>", 2, "negative mass"),
}


PATH_WRAP_EDITS = {  # the 10,000-case run of seed 7: ValueError at scaling/wrapping.py, read when scaling muscle paths
    "not numeric": ("1e -1", "<range> is not numeric: '1e -1'"),
    "NaN": ("-nan -1", "<range> is not finite"),
}


@pytest.mark.parametrize("edit", sorted(PATH_WRAP_EDITS))
def test_a_bad_path_wrap_range_is_refused_naming_the_line(arm26, tmp_path, edit):
    from osimcal.scaling.paths import force_paths

    value, words = PATH_WRAP_EDITS[edit]
    path = _edited(arm26, tmp_path / "wrap.osim", r"(?s)(<PathWrap [^>]*>(?:(?!</PathWrap>).)*?)<range>[^<]*</range>",
                   rf"\g<1><range>{value}</range>")
    message = _refused(path, words, error=OsimParseError, loader=lambda p: force_paths(load_model(p)))
    assert re.search(r"wrap\.osim:\d+:", message), "the error names the line"


@pytest.mark.parametrize("edit", sorted(MODEL_EDITS))
def test_model_edits_are_refused(arm26, tmp_path, edit):
    pattern, replacement, count, words = MODEL_EDITS[edit]
    _refused(_edited(arm26, tmp_path / "edited.osim", pattern, replacement, count=count), words, error=OsimParseError)


@pytest.mark.parametrize("tag,value", [("mass", "nan"), ("mass_center", "0 inf 0"), ("location", "0 NaN 0"),
                                       ("translation", "1e999 0 0"), ("gravity", "0 -nan 0"), ("axis", "0 0 inf")])
def test_non_finite_numbers_in_a_model_are_refused(arm26, tmp_path, tag, value):
    before = {"location": r'(<Marker name="r_acromion">.*?)', "translation": r"(<PhysicalOffsetFrame name=.*?)"}.get(tag, "()")
    path = _edited(arm26, tmp_path / "nan.osim", rf"(?s){before}<{tag}>[^<]*</{tag}>", rf"\g<1><{tag}>{value}</{tag}>")
    message = _refused(path, f"<{tag}> is not finite", error=OsimParseError)
    assert re.search(r"\.osim:\d+:", message), "the error names the line"


def test_a_folder_is_a_clean_error_and_invalid_utf8_reads_as_in_opensim(arm26, tmp_path):
    _refused(tmp_path, "folder", error=OsimParseError)
    bad = tmp_path / "bad.osim"
    bad.write_bytes(arm26.read_bytes().replace(b"<credits>", b"<credits>\xff\xfe", 1))
    with pytest.warns(OsimcalWarning, match="not valid UTF-8"):  # OpenSim reads the bytes
        assert load_model(bad).document.getroot().find(".//credits").text.startswith("\xff\xfe")


@pytest.fixture
def trc(shared):
    return shared("arm26", "arm26_elbow_flex.trc")


@pytest.mark.parametrize("rate", ["inf", "1e308", "nan", "0", "-120", "fast"])
def test_a_trc_rate_that_is_not_a_rate_comes_from_the_times(trc, tmp_path, rate):
    """OpenSim reads such a file (its IK goes by the Time column): osimcal too, with a warning
    naming the file, line 3 and the rate it used (arm26's times step by 1/120 s)."""
    path = _edited(trc, tmp_path / "rate.trc", r"\n120\t120\t", f"\n{rate}\t120\t")
    with pytest.warns(OsimcalWarning, match=rf"rate\.trc:3: header DataRate={re.escape(rate)} is not a rate"):
        trial = read_trc(path)
    assert trial.rate == pytest.approx(120.0, rel=1e-6)
    assert np.array_equal(trial.positions, read_trc(trc).positions, equal_nan=True)


def test_a_bad_trc_rate_with_a_single_frame_is_refused(trc, tmp_path):
    lines = trc.read_text().splitlines(keepends=True)
    path = tmp_path / "one.trc"
    path.write_text("".join(lines[:7]).replace("\n120\t120\t", "\n0\t120\t"))
    _refused(path, "DataRate=0 is not a rate", error=MocapFormatError, loader=read_trc)


def test_trc_orig_data_start_frame_of_inf_reads_with_the_rows_frame_numbers(trc, tmp_path):
    """The 10,000-case run of seed 7: OverflowError in trc._first_frame."""
    path = _edited(trc, tmp_path / "start.trc", r"\n120\t120\t121\t3\tmm\t120\t1\t", "\n120\t120\t121\t3\tmm\t120\tinf\t")
    assert read_trc(path).metadata["first_frame"] == 1


def test_trc_infinite_cell_names_marker_and_line(trc, tmp_path):
    path = _edited(trc, tmp_path / "inf.trc", r"\n3\t0.016666667\t-12.85342531", "\n3\t0.016666667\tinf")
    message = _refused(path, "r_acromion", "not a finite lab position", error=MocapFormatError, loader=read_trc)
    assert ".trc:9:" in message


def test_trc_missing_cells_stay_missing(trc, tmp_path):
    path = _edited(trc, tmp_path / "nan.trc", r"\n3\t0.016666667\t-12.85342531", "\n3\t0.016666667\tNaN")
    trial = read_trc(path)
    assert np.isnan(trial.positions[2, 0]).all() and not np.isnan(trial.positions[3]).any()


@pytest.fixture
def mot(shared):
    return shared("arm26", "OutputReference", "arm26_InverseKinematics.mot")


@pytest.mark.parametrize("times,words", [(("0.00833333", "0.00000000"), "does not increase"),
                                          (("0.00833333", "-1.00000000"), "does not increase"),
                                          (("0.00833333", "inf"), "not finite")])
def test_motion_times_must_increase(mot, tmp_path, times, words):
    old, new = times
    path = _edited(mot, tmp_path / "t.mot", rf"\n\s*{old}\t", f"\n{new}\t")
    _refused(path, words, error=MocapFormatError, loader=read_motion)


def test_motion_infinite_value_and_nan_coordinate(mot, shared, tmp_path):
    path = _edited(mot, tmp_path / "inf.mot", r"(\n\s*0.00833333\t\s*)[-0-9.]+", r"\g<1>inf")
    _refused(path, "not finite", error=MocapFormatError, loader=read_motion)
    path = _edited(mot, tmp_path / "nan.mot", r"(\n\s*0.00833333\t\s*)[-0-9.]+", r"\g<1>nan")
    table = read_motion(path)  # NaN is a missing value in a table...
    with pytest.raises(MocapFormatError, match="a motion needs every value") as info:
        coordinates_from_motion(load_model(shared("arm26", "arm26.osim")), table)  # ...not in a motion
    assert str(path) in str(info.value)


def test_non_finite_text_where_osimcal_does_not_read_is_a_warning_naming_it(arm26, tmp_path):
    """A muscle's force is not read by osimcal: OpenSim reads the file, so osimcal reads it too and
    says where the NaN is (file and line); an element it reads is refused (test above)."""
    path = _edited(arm26, tmp_path / "force.osim", r"<max_isometric_force>[^<]*<", "<max_isometric_force>nan<")
    line = next(i for i, text in enumerate(path.read_text().splitlines(), 1) if "<max_isometric_force>nan<" in text)
    with pytest.warns(OsimcalWarning, match=rf"force\.osim:{line}: <max_isometric_force> is not finite \('nan'\)"):
        load_model(path)
    path = _edited(arm26, tmp_path / "control.osim", r"<max_control>[^<]*<", "<max_control>Inf<") \
        if "<max_control>" in arm26.read_text() else arm26
    with warnings.catch_warnings():
        warnings.simplefilter("error", OsimcalWarning)
        load_model(path)  # inf where OpenSim means "no limit": not even a warning


@pytest.fixture
def ik_setup(shared, tmp_path):
    for name in ("arm26.osim", "arm26_elbow_flex.trc"):
        (tmp_path / name).symlink_to(shared("arm26", name))
    return shared("arm26", "arm26_Setup_InverseKinematics.xml")


@pytest.mark.parametrize("tag,value,words", [("time_range", "0 abc", "is not numeric"), ("time_range", "0 nan", "not finite"),
                                             ("time_range", "1 0", "minimum above its maximum"),
                                             ("constraint_weight", "heavy", "is not numeric"), ("accuracy", "nan", "not finite")])
def test_ik_setup_values_are_checked(ik_setup, tmp_path, tag, value, words):
    from osimcal.ik import read_ik_setup

    path = _edited(ik_setup, tmp_path / "setup.xml", rf"<{tag}>[^<]*</{tag}>", f"<{tag}>{value}</{tag}>")
    _refused(path, f"<{tag}>", words, error=OsimParseError, loader=read_ik_setup)


COORDINATE_TASK = ('<IKCoordinateTask name="r_elbow_flex"><apply>true</apply><weight>1</weight>'
                   '<value_type>from_file</value_type></IKCoordinateTask>\n      </objects>')


def _line(path, text: str) -> int:
    return next(i for i, row in enumerate(path.read_text().splitlines(), 1) if text in row)


def test_ik_setup_negative_weight_is_refused_as_opensim_does(ik_setup, tmp_path, osim, monkeypatch):
    """qa27 F8: an applied marker task with <weight>-5</weight> was left out silently; OpenSim 4.6
    stops on it ("Illegal marker weight -5"), and on a coordinate task's ("Illegal assembly goal
    weight"). An unapplied task's weight is not used, by either."""
    from osimcal.ik import read_ik_setup

    path = _edited(ik_setup, tmp_path / "setup.xml", r"<weight>[^<]*</weight>", "<weight>-5</weight>")
    _refused(path, f"{path}:{_line(path, '<weight>-5</weight>')}: ", '<IKMarkerTask name="r_acromion"> has a negative <weight> -5',
             error=OsimParseError, loader=read_ik_setup)
    monkeypatch.chdir(tmp_path)  # OpenSim finds the setup's model from the working directory
    tool = osim.InverseKinematicsTool(str(path))
    tool.setResultsDir("os")
    tool.setOutputMotionFileName("os/x.mot")
    with pytest.raises(RuntimeError):
        tool.run()
    coordinate = _edited(ik_setup, tmp_path / "coordinate.xml", "</objects>", COORDINATE_TASK.replace("<weight>1<", "<weight>-2<")
                         .replace("from_file", "default_value"))
    _refused(coordinate, f"{coordinate}:", '<IKCoordinateTask name="r_elbow_flex"> has a negative <weight> -2',
             error=OsimParseError, loader=read_ik_setup)
    unapplied = _edited(path, tmp_path / "unapplied.xml", r"<apply>[^<]*</apply>", "<apply>false</apply>")
    assert "r_acromion" in read_ik_setup(unapplied).tasks.disabled_markers


def test_ik_setup_from_file_task_without_a_coordinate_file(ik_setup, tmp_path, capsys):
    """qa27 F8: a from_file coordinate task without <coordinate_file> was refused without the setup's
    name or line (and only after the check of the outputs)."""
    from osimcal.ik import read_ik_setup

    path = _edited(ik_setup, tmp_path / "setup.xml", "</objects>", COORDINATE_TASK)
    message = _refused(path, f"{path}:{_line(path, 'IKCoordinateTask')}: coordinate task 'r_elbow_flex' takes its value from "
                       "the coordinate file", "names no <coordinate_file>", error=OsimParseError, loader=read_ik_setup)
    (tmp_path / "arm26_InverseKinematics.mot").write_text("an earlier output")
    (tmp_path / "arm26_ik_marker_errors.sto").write_text("an earlier output")
    from osimcal import cli

    assert cli.main(["-q", "ik", "--setup", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "exists already" not in err, err


def test_ik_output_check_comes_after_the_inputs_checks(ik_setup, tmp_path, capsys):
    """qa27 F8: an existing output was named before a setup's own errors: each edit needed a fresh output."""
    from osimcal import cli

    path = _edited(ik_setup, tmp_path / "setup.xml", r'<IKMarkerTask name="r_acromion">', '<IKMarkerTask name="r_acromium">')
    (tmp_path / "arm26_InverseKinematics.mot").write_text("an earlier output")
    assert cli.main(["-q", "ik", "--setup", str(path)]) == 2
    err = capsys.readouterr().err
    assert "<IKTaskSet> leaves 2 tracked markers" in err and "exists already" not in err, err
    assert (tmp_path / "arm26_InverseKinematics.mot").read_text() == "an earlier output"


def test_ik_setup_inf_where_opensim_allows_it(ik_setup, tmp_path):
    from osimcal.ik import read_ik_setup

    path = _edited(ik_setup, tmp_path / "setup.xml", r"<time_range>[^<]*</time_range>", "<time_range>-Inf Inf</time_range>")
    setup = read_ik_setup(path)
    assert setup.time_range == (-np.inf, np.inf) and setup.constraint_weight == np.inf


@pytest.mark.parametrize("tag,value,words", [("bootstrap", "-1", "option bootstrap"), ("seed", "-5", "option seed"),
                                             ("bootstrap", "1000000", "option bootstrap"), ("frames", "2147483648", "option frames"),
                                             ("factor_bounds", "1.2 0.8", "factor_bounds"), ("max_displacement", "nan", "max_displacement"),
                                             ("tolerance", "0", "option tolerance"), ("height", "180", "looks like cm"),
                                             ("mass", "1,5", "is not numeric"), ("height", "inf", "not finite")])
def test_calibration_setup_values_are_checked(tmp_path, tag, value, words):
    from osimcal.calibration.setup import read_setup, template

    text = template()
    if f"<{tag}>" not in text:
        text = text.replace("</OsimcalCalibrationTool>", f"<{tag}>{value}</{tag}></OsimcalCalibrationTool>")
    text = re.sub(rf"<{tag}>[^<]*</{tag}>", f"<{tag}>{value}</{tag}>", text)
    path = tmp_path / "setup.xml"
    path.write_text(text)
    _refused(path, words, error=OsimParseError, loader=read_setup)


@pytest.mark.parametrize("tag,value", [("subset", "randm"), ("sex", "man"), ("anthropometry", "strong"), ("static_use", "all")])
def test_calibration_setup_words_name_the_file_and_line(tmp_path, tag, value):
    """qa27 F4: <subset>Random</subset> and <sex>Male</sex> were refused without the setup's name;
    a word of a known choice in another case is that word."""
    from osimcal.calibration.setup import read_setup, template

    text = re.sub(rf"<{tag}>[^<]*</{tag}>", f"<{tag}>{value}</{tag}>", template())
    line = next(i for i, row in enumerate(text.splitlines(), 1) if f"<{tag}>" in row)
    path = tmp_path / "setup.xml"
    path.write_text(text)
    _refused(path, f"{path}:{line}: <{tag}> must be one of", f"got '{value}'", error=OsimParseError, loader=read_setup)
    path.write_text(text.replace(f"<{tag}>{value}<", f"<{tag}>{dict(subset='Random', sex='Male', anthropometry='Full', static_use='Static')[tag]}<"))
    assert getattr(read_setup(path).options, tag) == dict(subset="random", sex="male", anthropometry="full", static_use="static")[tag]


@pytest.mark.parametrize("table,words", [({"R.Heel": "xq"}, "entry 'R.Heel': free axes must be letters of 'xyz'"),
                                         ({"R.Heell": "xy"}, "entry 'R.Heell': no marker of that name in the model (did you mean 'R.Heel'?)"),
                                         (["R.Heel"], "expected an object")])
def test_a_free_axes_sidecar_error_names_the_file(shared, tmp_path, table, words):
    """qa27 F13: a free-axes sidecar's bad entry was refused without the sidecar's name (and a
    misspelt marker without the closest name)."""
    import json

    from osimcal.calibration.run import calibrate
    from osimcal.errors import ConfigError

    model = tmp_path / "leg39.osim"
    shutil.copy(shared("leg39", "leg39.osim"), model)
    sidecar = tmp_path / "leg39_free_axes.json"
    sidecar.write_text(json.dumps(table))
    with pytest.raises(ConfigError) as info:
        calibrate(model, [shared("leg39", "leg39_swing_short.trc")], height=1.26, model_height=1.8)
    assert str(info.value).startswith(f"{sidecar}: ") and words in str(info.value), str(info.value)


@pytest.mark.parametrize("options,tag", [({"uncertain": {"R.Heell": "xz"}}, "UncertainMarker"),
                                         ({"weights": {"R.Heell": 2.0}}, "IKMarkerTask"),
                                         ({"marker_priors": (("setup", {"R.Heell": {"class": "landmark"}}),)}, "MarkerPrior")])
def test_a_calibration_setup_naming_a_marker_the_model_lacks(shared, tmp_path, capsys, options, tag):
    """qa27 F4 (the other setup errors without the setup's name): a misspelt marker of the setup's
    UncertainMarkerSet, IKTaskSet or MarkerPriorSet is named with the setup's line before any work."""
    from osimcal import cli
    from osimcal.calibration.calibrate import CalibrationOptions
    from osimcal.calibration.setup import CalibrationSetup, write_setup

    path = write_setup(CalibrationSetup(model_file=shared("leg39", "leg39.osim"), trial_files=(shared("leg39", "leg39_swing_short.trc"),),
                                        height=1.26, model_height=1.8, results_directory=tmp_path / "out",
                                        options=CalibrationOptions(**options)), tmp_path / "setup.xml")
    line = next(i for i, row in enumerate(path.read_text().splitlines(), 1) if f'<{tag} name="R.Heell"' in row)
    assert cli.main(["-q", "calibrate", "--setup", str(path)]) == 2
    err = capsys.readouterr().err
    assert f'{path}:{line}: <{tag} name="R.Heell">: no marker of that name in the model' in err and "(did you mean 'R.Heel'?)" in err, err
    assert not (tmp_path / "out").exists()


def test_a_calibration_setup_negative_weight_names_its_line(tmp_path):
    from osimcal.calibration.setup import read_setup, template

    text = template().replace("<IKTaskSet>\n      <objects/>", '<IKTaskSet><objects><IKMarkerTask name="a">'
                              "<apply>true</apply>\n<weight>-2</weight></IKMarkerTask></objects>")
    path = tmp_path / "setup.xml"
    path.write_text(text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if "<weight>-2" in row)
    _refused(path, f"{path}:{line}: ", "negative <weight> -2", error=OsimParseError, loader=read_setup)


def test_calibrate_options_are_checked_at_the_door(shared):
    from osimcal.calibration.calibrate import CalibrationOptions
    from osimcal.calibration.run import calibrate
    from osimcal.errors import ConfigError

    model = shared("arm26", "arm26.osim")
    for options, words in ((CalibrationOptions(bootstrap=-1), "bootstrap"), (CalibrationOptions(seed=-5), "seed"),
                           (CalibrationOptions(isotropy=float("nan")), "isotropy"),
                           (CalibrationOptions(weights={"r_acromion": float("nan")}), "r_acromion")):
        with pytest.raises(ConfigError, match=words):
            calibrate(model, [shared("arm26", "arm26_elbow_flex.trc")], options=options)
    with pytest.raises(ConfigError, match="height"):
        calibrate(model, [shared("arm26", "arm26_elbow_flex.trc")], height=float("inf"))


def test_filter_cutoff_too_low_is_refused():
    from osimcal.errors import ConfigError
    from osimcal.mocap import lowpass

    with pytest.raises(ConfigError, match="cut-off 1e-09 Hz must be between"):
        lowpass(np.zeros((50, 1, 3)), 100.0, 1e-9)


def test_scale_measurement_of_one_marker_with_itself(shared, tmp_path):
    from osimcal.errors import ConfigError
    from osimcal.scaling import run_scale_setup

    for name in ("gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml", "subject01_static.trc"):
        (tmp_path / name).symlink_to(shared("gait2392", name))
    setup = _edited(shared("gait2392", "subject01_Setup_Scale.xml"), tmp_path / "setup.xml",
                    r"<markers>\s*R\.ASIS\s+L\.ASIS\s*</markers>", "<markers> R.ASIS R.ASIS </markers>")
    with pytest.raises(ConfigError, match=r"setup\.xml: measurement '.*': markers R\.ASIS and R\.ASIS coincide"):
        run_scale_setup(setup, write=False)


def test_scaling_that_overflows_is_refused(arm26):
    from osimcal.errors import ConfigError
    from osimcal.scaling.rules import scale_model

    model = load_model(arm26)
    with pytest.raises(ConfigError, match="not finite"):
        scale_model(model, {b.name: 1e308 for b in model.bodies})


@pytest.mark.parametrize("attribute", ["NumberOfStrips", "NumberOfPolys", "NumberOfPoints"])
def test_vtp_counts_must_be_whole_numbers(shared, tmp_path, attribute):
    from osimcal.mesh.vtp import MeshFormatError, read_vtp

    source = shared("Geometry", "treadmill.vtp")
    path = _edited(source, tmp_path / "bad.vtp", rf'{attribute}="[^"]*"', f'{attribute}="many"')
    _refused(path, f"{attribute}='many' is not a whole number", error=MeshFormatError, loader=read_vtp)
    path = _edited(source, tmp_path / "neg.vtp", rf'{attribute}="[^"]*"', f'{attribute}="-3"')
    _refused(path, "must be at least 0", error=MeshFormatError, loader=read_vtp)


def test_vtp_components_and_points_are_checked(shared, tmp_path):
    from osimcal.mesh.vtp import MeshFormatError, read_vtp

    source = shared("Geometry", "treadmill.vtp")
    path = _edited(source, tmp_path / "comp.vtp", r'NumberOfComponents="3"', 'NumberOfComponents="x"')
    _refused(path, "NumberOfComponents='x'", error=MeshFormatError, loader=read_vtp)
    path = _edited(source, tmp_path / "nan.vtp", r"-0\.25 -\.05 -0\.25", "nan -.05 -0.25")
    _refused(path, "point 0 has a coordinate that is not finite", error=MeshFormatError, loader=read_vtp)


@pytest.mark.parametrize("pattern,replacement,words", [
    (r"(?s)(<PathPoint name=.*?<location>)[^<]*(</location>)", r"\g<1>0 2147483648 0\g<2>", "at most 1000 m"),  # wrapping crawled
    (r"<max_isometric_force>[^<]*<", "<max_isometric_force>1e300<", r"at most 1e\+12"),
    (r'<PathWrap name="[^"]*">(\s*<!--[^>]*-->)?\s*<wrap_object>[^<]*<', r'<PathWrap name="x">\g<1><wrap_object>nowhere<', "unknown wrap object"),
])
def test_absurd_values_and_references_name_the_model(arm26, tmp_path, pattern, replacement, words):
    from osimcal.errors import OsimcalError
    from osimcal.scaling.rules import scale_model

    path = _edited(arm26, tmp_path / "absurd.osim", pattern, replacement)
    with pytest.raises(OsimcalError, match=words) as info:
        scale_model(load_model(path), {"r_humerus": 1.1})
    assert str(path) in str(info.value)


def test_a_model_that_spans_kilometres_is_refused(shared, tmp_path):
    gait = shared("gait2392", "gait2392_simbody.osim")
    path = _edited(gait, tmp_path / "far.osim", r"(?s)(<Coordinate name=\"pelvis_ty\">.*?<default_value>)[^<]*<",
                   r"\g<1>5000<")
    _refused(path, "spans", "in its default pose", error=OsimParseError)


def test_trc_header_frame_count_inf_is_ignored(trc, tmp_path):
    path = _edited(trc, tmp_path / "inf.trc", r"\n120\t120\t121\t", "\n120\t120\tinf\t")
    assert read_trc(path).n_frames == 121


def test_fk_of_a_single_pose(shared, tmp_path, capsys):
    from osimcal import cli

    mot = shared("arm26", "OutputReference", "arm26_InverseKinematics.mot")
    lines = mot.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    one = tmp_path / "pose.mot"
    one.write_text("\n".join(lines[:end + 3]).replace("nRows=121", "nRows=1") + "\n")
    out = tmp_path / "pose.trc"
    assert cli.main(["-q", "fk", str(shared("arm26", "arm26.osim")), str(one), "-o", str(out)]) == 0
    assert read_trc(out).n_frames == 1


def test_scale_setup_names_itself_for_missing_files_and_absurd_mass(shared, tmp_path):
    from osimcal.scaling import run_scale_setup

    setup = shared("gait2392", "subject01_Setup_Scale.xml")
    for name in ("gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml"):
        (tmp_path / name).symlink_to(shared("gait2392", name))
    _refused(_edited(setup, tmp_path / "s1.xml", r"<marker_file>\s*subject01_static.trc\s*</marker_file>",
                     "<marker_file>gone.trc</marker_file>"), "names a file that does not exist", error=OsimParseError,
             loader=lambda p: run_scale_setup(p, write=False))
    _refused(_edited(setup, tmp_path / "s2.xml", r"<mass>[^<]*</mass>", "<mass>72600</mass>"), "<mass>", "not plausible",
             error=OsimParseError, loader=lambda p: run_scale_setup(p, write=False))


def _run_opensim_ik(osim, setup, folder, name):
    """OpenSim 4.6's IK tool on `setup` (run from its folder), its motion written to folder/name.mot."""
    tool = osim.InverseKinematicsTool(str(setup))
    tool.setResultsDir(str(folder))
    tool.setOutputMotionFileName(str(folder / f"{name}.mot"))
    assert tool.run()
    return read_motion(folder / f"{name}.mot")


def test_an_ik_setup_task_naming_a_marker_the_model_lacks_names_its_line(ik_setup, tmp_path, capsys, osim, monkeypatch):
    """An applied IKMarkerTask naming a marker the model lacks (r_acromiom): OpenSim 4.6's IK tool
    ignores the task silently, so that r_acromion is not tracked: its motion equals the one with
    r_acromion's task unapplied. osimcal ignores it too, with a warning naming the setup's line and
    the marker meant; arm26 is then left 2 markers, which osimcal refuses (exit 2, IK needs 3, where
    OpenSim runs on 2 with a warning), the error naming the task and its line."""
    from osimcal import cli

    monkeypatch.chdir(tmp_path)  # OpenSim finds the setup's model from the working directory
    misnamed = _edited(ik_setup, tmp_path / "misnamed.xml", 'IKMarkerTask name="r_acromion"', 'IKMarkerTask name="r_acromiom"')
    unapplied = _edited(ik_setup, tmp_path / "unapplied.xml", r"<apply>[^<]*</apply>", "<apply>false</apply>")
    (tmp_path / "os").mkdir()
    misnamed_motion, unapplied_motion = (_run_opensim_ik(osim, p, tmp_path / "os", p.stem) for p in (misnamed, unapplied))
    assert np.array_equal(misnamed_motion.values, unapplied_motion.values)
    line = _line(misnamed, "r_acromiom")
    assert cli.main(["-q", "ik", "--setup", str(misnamed), "-o", str(tmp_path / "x.mot")]) == 2
    err = capsys.readouterr().err
    told = (f'{misnamed}:{line}: <IKMarkerTask name="r_acromiom">: no marker of that name in the model {tmp_path / "arm26.osim"} '
            "(did you mean 'r_acromion'?)")
    assert "leaves 2 tracked markers" in err and f"IK needs 3; {told}" in err, err
    assert f"warning: {told}: ignored, as OpenSim's IK tool ignores it" in err, err


def test_a_misnamed_ik_task_is_ignored_as_opensim_ignores_it(shared, tmp_path, capsys, osim, monkeypatch):
    """gait2392's subject01 IK setup with the R.Acromium task misspelt (R.Acromiun), 0.5-0.6 s:
    OpenSim 4.6 ignores the task (its motion equals the one with R.Acromium's task unapplied);
    osimcal warns naming the setup's line and the marker meant, and tracks the same markers as
    with the task unapplied (equal motions)."""
    from osimcal import cli

    (tmp_path / "subject01_simbody.osim").symlink_to(shared("gait2392", "OutputReference", "subject01_simbody.osim"))
    (tmp_path / "subject01_walk1.trc").symlink_to(shared("gait2392", "subject01_walk1.trc"))
    monkeypatch.chdir(tmp_path)
    short = _edited(shared("gait2392", "subject01_Setup_IK.xml"), tmp_path / "short.xml", r"<time_range>[^<]*</time_range>",
                    "<time_range>0.5 0.6</time_range>")
    misnamed = _edited(short, tmp_path / "misnamed.xml", 'IKMarkerTask name="R.Acromium"', 'IKMarkerTask name="R.Acromiun"')
    unapplied = _edited(short, tmp_path / "unapplied.xml", r'(<IKMarkerTask name="R.Acromium">\s*(<!--.*?-->\s*)?<apply>)[^<]*',
                        r"\1false")
    (tmp_path / "os").mkdir()
    theirs_misnamed, theirs_unapplied = (_run_opensim_ik(osim, p, tmp_path / "os", p.stem) for p in (misnamed, unapplied))
    assert np.array_equal(theirs_misnamed.values, theirs_unapplied.values)
    motions = {}
    for setup in (misnamed, unapplied):
        out = tmp_path / f"{setup.stem}.mot"
        assert cli.main(["-q", "ik", "--setup", str(setup), "-o", str(out), "--errors", str(tmp_path / f"{setup.stem}.sto")]) == 0
        motions[setup.stem] = read_motion(out).values
        err = capsys.readouterr().err
        if setup is misnamed:
            assert (f'{misnamed}:{_line(misnamed, "R.Acromiun")}: <IKMarkerTask name="R.Acromiun">: no marker of that name in '
                    f"the model {tmp_path / 'subject01_simbody.osim'} (did you mean 'R.Acromium'?): ignored, as OpenSim's IK tool ignores it") in err, err
    assert np.array_equal(motions["misnamed"], motions["unapplied"])


def test_a_misnamed_scale_placement_task_is_ignored_as_opensim_ignores_it(shared, tmp_path, capsys, osim, monkeypatch):
    """gait2392's subject01 scale setup with the MarkerPlacer's R.Acromium task misspelt
    (R.Acromiun): OpenSim 4.6's ScaleTool ignores the task silently (its placed markers equal those
    with R.Acromium's task unapplied); osimcal ignores it too (equal placed markers), with a warning
    naming the setup's line and the marker meant."""
    from osimcal import cli

    for name in ("gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml", "subject01_static.trc"):
        (tmp_path / name).symlink_to(shared("gait2392", name))
    monkeypatch.chdir(tmp_path)
    setups = {}
    for stem in ("misnamed", "unapplied"):
        path = _edited(shared("gait2392", "subject01_Setup_Scale.xml"), tmp_path / f"{stem}.xml", "subject01_simbody.osim",
                       f"{stem}.osim")
        if stem == "misnamed":
            setups[stem] = _edited(path, path, 'IKMarkerTask name="R.Acromium"', 'IKMarkerTask name="R.Acromiun"')
        else:
            setups[stem] = _edited(path, path, r'(<IKMarkerTask name="R.Acromium">\s*(<!--.*?-->\s*)?<apply>)[^<]*', r"\1false")
    placed = {}
    for stem, setup in setups.items():
        assert osim.ScaleTool(str(setup)).run()
        theirs = load_model(tmp_path / f"{stem}.osim")
        assert cli.main(["-q", "scale", "--setup", str(setup), "-o", str(tmp_path / f"ours_{stem}")]) == 0
        err = capsys.readouterr().err
        ours = load_model(tmp_path / f"ours_{stem}" / f"{stem}.osim")
        placed[stem] = (theirs.marker_positions(theirs.default_q[None]), ours.marker_positions(ours.default_q[None]))
        told = (f'{setup}:{_line(setup, "R.Acromiun") if stem == "misnamed" else 0}: <IKMarkerTask name="R.Acromiun">: no '
                "marker of that name in the model (did you mean 'R.Acromium'?): ignored, as OpenSim's ScaleTool ignores it")
        assert (told in err) == (stem == "misnamed"), err
    assert np.array_equal(placed["misnamed"][0], placed["unapplied"][0])  # OpenSim: the same markers placed
    assert np.array_equal(placed["misnamed"][1], placed["unapplied"][1])  # osimcal too
