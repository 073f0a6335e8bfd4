import warnings

import numpy as np
import pytest

from osimcal import cli
from osimcal.errors import ConfigError, MocapFormatError, OsimcalWarning
from osimcal.mocap import fill_gaps, lab_rotation, lowpass, read_c3d, read_trc
from osimcal.mocap.convert import convert_trial
from osimcal.mocap.trajectories import MarkerTrajectories
from osimcal.mocap.trc import write_trc

from .helpers import trc_rows, trc_text, write_c3d


def _only(directory):
    return sorted(p.name for p in directory.iterdir())


def test_cli_converts_the_real_c3d(tmp_path, shared, capsys):
    c3d = shared("c3d", "ChgtDirection04.c3d")
    out = tmp_path / "trial.trc"
    with warnings.catch_warnings():
        warnings.simplefilter("error", OsimcalWarning)  # rotated Z-up data: no vertical-axis warning
        assert cli.main(["convert", str(c3d), "-o", str(out), "--rotate", "zup"]) == 0
    assert "10 unlabelled points left out" in capsys.readouterr().out
    back = read_trc(out)
    everything = read_c3d(c3d).rotated(lab_rotation("zup"))
    unlabelled = everything.metadata["unlabelled"]
    assert len(unlabelled) == 10 and all(n.startswith("*") for n in unlabelled)
    expected = everything.select([n for n in everything.names if n not in unlabelled])
    assert back.names == expected.names and back.rate == 200.0 and back.n_frames == 203
    assert back.metadata["units"] == "mm" and back.metadata["first_frame"] == 249
    np.testing.assert_array_equal(np.isnan(back.positions), np.isnan(expected.positions))
    np.testing.assert_allclose(back.positions, expected.positions, atol=1e-9, rtol=0)
    np.testing.assert_allclose(back.times, expected.times, atol=1e-8, rtol=0)
    assert _only(tmp_path) == ["trial.trc"]
    # --keep-unlabelled keeps every point
    assert cli.main(["convert", str(c3d), "-o", str(out), "--rotate", "zup", "--keep-unlabelled", "--overwrite"]) == 0
    assert read_trc(out).names == everything.names and "unlabelled" not in capsys.readouterr().out


def test_cli_opensim_reads_the_converted_c3d(tmp_path, shared, osim):
    out = tmp_path / "trial.trc"
    assert cli.main(["convert", str(shared("c3d", "ChgtDirection04.c3d")), "-o", str(out), "--rotate", "zup",
                     "--filter", "10", "--fill-gaps", "10"]) == 0
    table = osim.TimeSeriesTableVec3(str(out))
    assert table.getNumColumns() == 49 and table.getNumRows() == 203  # 59 points, 10 of them unlabelled
    assert list(table.getColumnLabels())[:2] == ["LBHD", "RBHD"]


def test_cli_bad_input_returns_2_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "broken.c3d"
    bad.write_bytes(b"\x02\x50" + bytes(600))
    out = tmp_path / "sub" / "out.trc"
    assert cli.main(["convert", str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"osimcal: error: {bad}" in err and "not a readable C3D file" in err
    assert not out.exists() and _only(tmp_path) == ["broken.c3d"]
    assert cli.main(["convert", str(tmp_path / "absent.trc"), "-o", str(out)]) == 2
    assert "absent.trc: no such file" in capsys.readouterr().err
    assert cli.main(["convert", str(bad), "-o", str(out), "--rotate", "1,2,3"]) == 2
    assert "9 numbers" in capsys.readouterr().err


def test_unrotated_z_up_trial_warns(tmp_path, shared):
    with pytest.warns(OsimcalWarning, match="Z looks vertical"):
        convert_trial(shared("c3d", "ChgtDirection04.c3d"), tmp_path / "t.trc")


def test_filter_and_fill_equal_the_library_functions(tmp_path, shared):
    c3d = shared("c3d", "ChgtDirection04.c3d")
    summary = convert_trial(c3d, tmp_path / "f.trc", rotate="zup", filter_hz=10, fill_gaps=10)
    raw = read_c3d(c3d).rotated(lab_rotation("zup"))
    expected = lowpass(fill_gaps(raw.positions, raw.times, 10), 200.0, 10.0)
    back = read_trc(tmp_path / "f.trc")
    np.testing.assert_array_equal(np.isnan(back.positions), np.isnan(expected))
    np.testing.assert_allclose(back.positions, expected, atol=1e-9, rtol=0)
    gaps_before = np.isnan(raw.positions[..., 0]).sum()
    assert summary.gaps_filled == gaps_before - np.isnan(expected[..., 0]).sum() > 0
    assert not summary.streamed and summary.filter_hz == 10


def _trial(tmp_path, n=130):
    rng = np.random.default_rng(5)
    pos = np.cumsum(rng.normal(size=(n, 3, 3)), axis=0) * 0.01 + [0.0, 1.0, 0.0]
    pos[10:14, 2] = np.nan
    path = tmp_path / "in.trc"
    write_trc(path, MarkerTrajectories(np.arange(n) / 100.0, ["LASI", "RASI", "*3"], pos, 100.0))
    return path, read_trc(path)


def test_streamed_trc_with_mapping_and_rotation(tmp_path):
    path, src = _trial(tmp_path)
    mapping = tmp_path / "m.toml"
    mapping.write_text('LASI = "L.ASIS"\nRASI = "R.ASIS"\n')
    R = lab_rotation("0,0,1, 0,1,0, -1,0,0")
    summary = convert_trial(path, tmp_path / "out.trc", rotate="0,0,1,0,1,0,-1,0,0", mapping=mapping,
                            chunk_frames=40)
    assert summary.streamed and summary.n_frames == 130
    out = read_trc(tmp_path / "out.trc")
    assert out.names == ("L.ASIS", "R.ASIS", "*3")
    np.testing.assert_allclose(out.positions, src.positions @ R.T, atol=1e-9, rtol=0)
    whole = convert_trial(path, tmp_path / "whole.trc", rotate="0,0,1,0,1,0,-1,0,0", mapping=mapping)
    lines = [(tmp_path / name).read_text().splitlines()[1:] for name in ("out.trc", "whole.trc")]
    assert lines[0] == lines[1] and whole.streamed  # chunking does not change a byte


def test_bad_rows_late_in_a_streamed_trial_leave_nothing(tmp_path):
    rows = trc_rows(np.ones((120, 3)))
    rows[100] = rows[100].replace("1.000000", "x", 1)
    path = tmp_path / "late.trc"
    path.write_text(trc_text(["A"], rows))
    with pytest.raises(MocapFormatError, match="line 107|:107:"):
        convert_trial(path, tmp_path / "out.trc", chunk_frames=25)
    assert _only(tmp_path) == ["late.trc"]


def test_conversion_errors_write_nothing(tmp_path):
    path, _ = _trial(tmp_path)
    before = path.read_text()
    with pytest.raises(ConfigError, match="would overwrite the input"):
        convert_trial(path, path)
    assert path.read_text() == before
    with pytest.raises(ConfigError, match="data markers the trial does not have: LKNE"):
        convert_trial(path, tmp_path / "o.trc", mapping={"LKNE": "L.Knee"})
    with pytest.raises(ConfigError, match="contradicts exact"):
        convert_trial(path, tmp_path / "o.trc", mapping={"LASI": "RASI"})
    with pytest.raises(MocapFormatError, match=r"cannot convert '.mot' files \(supported: .c3d, .trc\)"):
        convert_trial(tmp_path / "x.mot", tmp_path / "o.trc")
    with pytest.raises(ConfigError, match="must be a .trc"):
        convert_trial(path, tmp_path / "o.csv")
    with pytest.raises(ConfigError, match="Nyquist"):
        convert_trial(path, tmp_path / "o.trc", filter_hz=80)
    assert _only(tmp_path) == ["in.trc"]


def _two_subjects(tmp_path):
    """A c3d of two subjects S1 and S2 sharing the labels RASI and LASI (50 frames, mm, Y up)."""
    path = tmp_path / "twosub.c3d"
    xyz = np.tile(np.array([[100.0, 900, 100], [100, 900, -100], [600, 900, 100], [600, 900, -100]]), (50, 1, 1))
    write_c3d(path, ["S1:RASI", "S1:LASI", "S2:RASI", "S2:LASI"], xyz)
    return path


def test_subjects_that_share_labels_convert_with_keep_prefix(tmp_path, capsys):
    """Without --keep-prefix the labels collide: the error names the CLI option (qa21 12a)."""
    path, out = _two_subjects(tmp_path), tmp_path / "two.trc"
    assert cli.main(["convert", str(path), "-o", str(out)]) == 2
    assert "makes labels equal (LASI, RASI)" in capsys.readouterr().err and not out.exists()
    assert cli.main(["convert", str(path), "-o", str(out), "--keep-prefix"]) == 0
    assert read_trc(out).names == ("S1:RASI", "S1:LASI", "S2:RASI", "S2:LASI")
    with pytest.raises(MocapFormatError, match="keep the prefixes with --keep-prefix"):
        read_c3d(path)


def test_a_mapping_may_name_the_full_label(tmp_path):
    """'Sub:A' as in the file maps the marker read as 'A' (prefix stripped); a key the trial does not
    have is named without a word about a model, which convert does not have (qa21 12b)."""
    path = tmp_path / "sub.c3d"
    write_c3d(path, ["Sub:A", "Sub:B"], np.tile(np.array([[0.0, 900, 0], [0, 1000, 0]]), (20, 1, 1)))
    out = tmp_path / "out.trc"
    convert_trial(path, out, mapping={"Sub:A": "RASI", "B": "LASI"})
    assert read_trc(out).names == ("RASI", "LASI")
    with pytest.raises(ConfigError, match="names data markers the trial does not have: Other:C") as info:
        convert_trial(path, out, mapping={"Other:C": "RASI"})
    assert "model" not in str(info.value)


def test_markers_of_several_subjects_are_noted(tmp_path):
    """A person and a box in one c3d (Vicon.c3d's Daphnee: and boite:): read as one trial, said (qa21 12c)."""
    path = tmp_path / "two.c3d"
    write_c3d(path, ["Daphnee:A", "boite:B"], np.tile(np.array([[0.0, 900, 0], [0, 100, 0]]), (20, 1, 1)))
    with pytest.warns(OsimcalWarning, match=r"two\.c3d: the markers of 2 subjects or objects \(Daphnee, boite\) "
                                            "are read as one trial"):
        assert read_c3d(path).names == ("A", "B")


def test_a_rotation_that_starts_with_a_minus_sign(tmp_path):
    """`--rotate -1,0,0,...` (a lab whose forward axis is -X) is a value, not an option (qa21 16)."""
    src, out = tmp_path / "in.trc", tmp_path / "out.trc"
    src.write_text(trc_text(["A", "B", "C", "D"], trc_rows(np.tile([[100.0, 1000, 50, 0, 900, 0, 50, 100, 0, 0, 1500, 20]], (5, 1)))))
    assert cli.main(["convert", str(src), "-o", str(out), "--rotate", "-1,0,0,0,1,0,0,0,-1"]) == 0
    np.testing.assert_allclose(read_trc(out).positions[0, 0], [-0.1, 1.0, -0.05])
