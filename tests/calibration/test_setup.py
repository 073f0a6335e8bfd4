"""Calibration setup files: the printed template reads back, options and paths round-trip."""

from __future__ import annotations

from pathlib import Path

import pytest

from osimcal.calibration import CalibrationOptions, CalibrationSetup, read_setup, write_setup
from osimcal.cli import main
from osimcal.errors import OsimcalWarning, OsimParseError


def test_print_setup_is_a_readable_template(tmp_path, capsys):
    assert main(["calibrate", "--print-setup"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "Setup_Calibrate.xml"
    path.write_text(text)
    setup = read_setup(path)
    assert setup.options == CalibrationOptions()
    assert setup.model_file == tmp_path / "generic.osim" and setup.height == pytest.approx(1.80)
    assert "<!--" in text  # commented


def test_setup_round_trip(tmp_path):
    options = CalibrationOptions(frames=12, subset="diverse", seed=4, bootstrap=7, factor_bounds=(0.7, 1.3),
                                 symmetric=True, uncertain={"RASI": "xz", "C7": "y"}, weights={"RASI": 2.0},
                                 tied=("talus_r",), static_use="dynamic", polish_frames=25)
    setup = CalibrationSetup(model_file=tmp_path / "m.osim", marker_set_file=tmp_path / "set.xml",
                             trial_files=(tmp_path / "a.c3d", tmp_path / "b.trc"), static_file=tmp_path / "s.trc",
                             static_time_range=(1.0, 2.0), height=1.7, mass=70.0, lab_axes="zup", filter_cutoff=5.0,
                             results_directory=tmp_path / "out", options=options)
    written = write_setup(setup, tmp_path / "setup.xml")
    again = read_setup(written)
    assert again == setup


def test_relative_paths_are_relative_to_the_setup(tmp_path):
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "s.xml").write_text(
        '<OpenSimDocument Version="40600"><OsimcalCalibrationTool name="x">'
        "<model_file>models/m.osim</model_file><trial_files>t1.c3d t2.c3d</trial_files>"
        "<frames>10</frames></OsimcalCalibrationTool></OpenSimDocument>")
    setup = read_setup(folder / "s.xml")
    assert setup.model_file == folder / "models" / "m.osim"
    assert setup.trial_files == (folder / "t1.c3d", folder / "t2.c3d")
    assert setup.options.frames == 10


def test_bad_setup_values(tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text('<OpenSimDocument><OsimcalCalibrationTool><frames>many</frames></OsimcalCalibrationTool></OpenSimDocument>')
    with pytest.raises(OsimParseError, match="frames"):
        read_setup(path)
    path.write_text("<OpenSimDocument><ScaleTool/></OpenSimDocument>")
    with pytest.raises(OsimParseError, match="OsimcalCalibrationTool"):
        read_setup(path)


def test_missing_trial_file_is_reported(tmp_path, capsys):
    model = Path(__file__).resolve().parents[2] / "models" / "osim" / "wholebody.osim"
    code = main(["calibrate", str(model), str(tmp_path / "missing.c3d"), "-o", str(tmp_path / "out")])
    assert code == 2 and "missing.c3d" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def _effective_priors(options) -> dict:
    """{marker: {"class", "sigma_m"}} the setup's and command line's prior tables give (later ones win)."""
    from osimcal.calibration.priors import as_spec

    out = {}
    for source, table, *_ in options.marker_priors:
        if source in ("setup", "cli"):
            out.update({name: as_spec(spec) for name, spec in table.items()})
    return out


def test_every_marker_prior_form_of_the_command_line_round_trips(tmp_path):
    """--marker-prior MARKER=SIGMA_M, MARKER=CLASS and MARKER=CLASS:SIGMA_M are written to the setup of the
    run and read back as the same priors (a bare sigma once crashed the write after a whole calibration)."""
    from osimcal.cli import _calibration_setup, build_parser

    argv = ["calibrate", str(tmp_path / "m.osim"), str(tmp_path / "t.trc"), "-o", str(tmp_path / "out"),
            "--marker-prior", "Sternum=0.05", "--marker-prior", "RASI=landmark", "--marker-prior", "C7=tracking:0.02",
            "--marker-prior", "LASI=5e-3"]
    setup, _ = _calibration_setup(build_parser(argv).parse_args(argv))
    again = read_setup(write_setup(setup, tmp_path / "setup.xml"))
    expected = {"Sternum": {"sigma_m": 0.05}, "RASI": {"class": "landmark"},
                "C7": {"class": "tracking", "sigma_m": 0.02}, "LASI": {"sigma_m": 0.005}}
    assert _effective_priors(setup.options) == expected
    assert _effective_priors(again.options) == expected


def test_paths_with_spaces_round_trip_and_old_lists_still_read(tmp_path):
    setup = CalibrationSetup(model_file=tmp_path / "my models" / "m.osim",
                             trial_files=(tmp_path / "my data" / "walk 1.trc", tmp_path / "b.trc", tmp_path / "x\ty.c3d"),
                             geometry=(tmp_path / "Geometry files",), results_directory=tmp_path / "space run")
    again = read_setup(write_setup(setup, tmp_path / "setup.xml"))
    assert again.trial_files == setup.trial_files and again.geometry == setup.geometry
    assert again.model_file == setup.model_file and again.results_directory == setup.results_directory
    old = tmp_path / "old.xml"  # as earlier versions wrote them: unquoted, space-separated
    old.write_text('<OpenSimDocument Version="40600"><OsimcalCalibrationTool name="x">'
                   "<trial_files>t1.c3d\n   sub/t2.trc  </trial_files></OsimcalCalibrationTool></OpenSimDocument>")
    assert read_setup(old).trial_files == (tmp_path / "t1.c3d", tmp_path / "sub" / "t2.trc")


def test_unknown_element_names_file_line_and_the_closest_element(tmp_path):
    path = tmp_path / "s.xml"
    path.write_text('<OpenSimDocument Version="40600">\n<OsimcalCalibrationTool name="x">\n'
                    "  <!-- a comment -->\n  <frames>10</frames>\n  <bootstap>20</bootstap>\n"
                    "</OsimcalCalibrationTool></OpenSimDocument>")
    with pytest.raises(OsimParseError, match=r"s\.xml:5: unknown element <bootstap>.*did you mean 'bootstrap'\?"):
        read_setup(path)
    path.write_text('<OpenSimDocument><OsimcalCalibrationTool><frame_count>5</frame_count></OsimcalCalibrationTool></OpenSimDocument>')
    with pytest.raises(OsimParseError, match="unknown element <frame_count>"):
        read_setup(path)
    path.write_text('<OpenSimDocument><OsimcalCalibrationTool><regularisation>1</regularisation>'
                    "<frames>7</frames></OsimcalCalibrationTool></OpenSimDocument>")
    with pytest.warns(OsimcalWarning, match="<regularisation> is no longer used"):
        assert read_setup(path).options.frames == 7
