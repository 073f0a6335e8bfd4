import numpy as np
import pytest

from osimcal.errors import ConfigError, MocapFormatError, OsimcalWarning
from osimcal.mocap.trajectories import MarkerTrajectories
from osimcal.mocap.trc import (TrcWriter, count_trc_frames, iter_trc_chunks, read_trc, read_trc_header,
                               write_trc)

from .helpers import assert_reads_as_opensim, trc_rows, trc_text


def _write(tmp_path, text, name="t.trc"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_reads_gait2392_walk_in_metres(shared):
    t = read_trc(shared("gait2392", "subject01_walk1.trc"))
    assert (t.n_frames, t.n_markers, t.rate) == (151, 41, 60.0)
    assert t.names[:3] == ("R.ASIS", "L.ASIS", "V.Sacral")
    np.testing.assert_allclose(t.positions[0, 0], [0.61724762, 1.05527502, 0.17078198], rtol=0, atol=1e-12)
    assert t.times[0] == 0 and t.times[-1] == pytest.approx(2.5)
    assert t.metadata["units"] == "mm" and t.metadata["first_frame"] == 1
    assert not np.isnan(t.positions).any()


def test_reads_trailing_tabs_and_negative_times(shared):
    t = read_trc(shared("leg39", "leg39_swing_short.trc"))
    assert (t.n_frames, t.n_markers) == (14, 41)
    assert t.times[0] == pytest.approx(-0.033333333)
    assert np.isfinite(t.positions).all()


def test_missing_cells_and_partial_markers(tmp_path):
    rows = [
        "1\t0.00\t1\t2\t3\t4\t5\t6\t7\t8\t9",
        "2\t0.01\t\t\t\t4\tnan\t6\t7\t8\t9",  # A empty; B has a 'nan' -> B missing entirely
        "3\t0.02\t1\t2\t3\tNaN\t-nan(ind)\tNaNQ\t7\t8\t9\t",  # one trailing tab is allowed
        "4\t0.03\t1\t2\t3\t4\t5\t\t\t\t\t",  # C blank, then one trailing tab
        "5\t0.04\t1\t2\t3\t4\t5\t6\t \t  \t ",
    ]
    t = read_trc(_write(tmp_path, trc_text(["A", "B", "C"], rows)))
    missing = np.isnan(t.positions)
    assert missing.any(axis=2).tolist() == [[0, 0, 0], [1, 1, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]]
    assert (missing.any(axis=2) == missing.all(axis=2)).all()
    np.testing.assert_allclose(t.positions[0, 2], [0.007, 0.008, 0.009])


def test_header_values_in_runs_of_tabs_and_spaces(tmp_path):
    text = trc_text(["A", "B"], ["1\t0\t1\t2\t3\t4\t5\t6", "2\t0.01\t1\t2\t3\t4\t5\t6"]).split("\n")
    text[0] = "PathFileType  4\t(X/Y/Z) C:\\x.trc"
    text[2] = "\t\t".join(f"  {v}" for v in text[2].split("\t"))
    t = read_trc(_write(tmp_path, "\r\n".join(text)))
    assert (t.n_frames, t.names, t.rate) == (2, ("A", "B"), 100.0)
    np.testing.assert_allclose(t.positions[1, 1], [0.004, 0.005, 0.006])


def test_a_blank_line_ends_the_data_as_in_opensim(tmp_path):
    rows = ["1\t0\t1\t2\t3", "2\t0.01\t1\t2\t3", "", "3\t0.02\t1\t2\t3", "4\t0.03\t1\t2\t3"]
    with pytest.warns(OsimcalWarning, match=":9: a blank line ends the data, as in OpenSim; the 2 lines after"):
        t = read_trc(_write(tmp_path, trc_text(["A"], rows, num_frames=2)))
    assert t.n_frames == 2 and count_trc_frames(tmp_path / "t.trc") == 2


def test_latin1_marker_names(tmp_path):
    path = tmp_path / "t.trc"
    path.write_bytes(trc_text(["Caf\xe9"], ["1\t0\t1\t2\t3"]).encode("latin-1"))
    assert read_trc(path).names == ("Caf\xe9",)


@pytest.mark.parametrize("units, scale", [("mm", 1e-3), ("cm", 1e-2), ("m", 1.0)])
def test_units_are_converted_to_metres(tmp_path, units, scale):
    t = read_trc(_write(tmp_path, trc_text(["A"], ["1\t0\t1.5\t-2\t3"], units=units)))
    np.testing.assert_allclose(t.positions[0, 0], np.array([1.5, -2, 3]) * scale)
    assert t.metadata["units"] == units


def test_numframes_disagreement_trusts_the_rows(tmp_path):
    path = _write(tmp_path, trc_text(["A"], ["1\t0\t1\t2\t3", "2\t0.01\t1\t2\t3"], num_frames=7))
    with pytest.warns(OsimcalWarning, match="NumFrames=7 but the file has 2 data rows"):
        t = read_trc(path)
    assert t.n_frames == 2


@pytest.mark.parametrize("text, line, what", [
    (trc_text(["A", "B"], ["1\t0\t1\t2\t3\t4\t5\t6"], num_markers=3), 4, "NumMarkers=3 but line 4 names 2"),
    (trc_text(["A"], ["1\t0\t1\t2\t3", "2\t0.01\t1\t2\t3\t4\t5\t6"]), 8, "has 8 columns but the header names 1"),
    (trc_text(["A", "B"], ["1\t0\t1\t2\t3\t4\t5\t6", "2\t0.01\t1\t2\t3"]), 8, "has 5 columns but the header names 2"),
    (trc_text(["A"], ["1\t0\t1\t2\t3\t\t"]), 7, "has 6 columns but the header names 1"),
    (trc_text(["A"], ["1\t0\t1\t2\t3"], units="furlong"), 3, "unknown Units 'furlong'"),
    (trc_text(["A"], ["1\t0\t1\t2\t3"]).replace("CameraRate\t", ""), 2, "line 2 should name the keys"),
    (trc_text(["A"], ["1\t0\t1\t2\t3"]).replace("\t1\tmm", "\t1 mm"), 3, "line 3 has 7 tab-separated values"),
    (trc_text(["A"], ["1\t0\t1\t2\t3"]).replace("Frame#", "Frame"), 4, "line 4 should start with 'Frame#'"),
    (trc_text(["A"], ["1\t0\t1\t2\t3"]).replace("Y1", "y1"), 5, "label 2 should be 'Y1', got 'y1'"),
    (trc_text(["A"], []), 6, "empty trial"),
    (trc_text(["A"], ["1\t0\t1\t2\t3", "2\t0.01\t1\tabc\t3"]), 8, r"column 4 \(A Y\) is not a number: 'abc'"),
    (trc_text(["A"], ["1\t0\t1\t2\t3", "2\t0\t1\t2\t3"]), 8, "time does not increase"),
    (trc_text(["A", "A"], ["1\t0\t1\t2\t3\t1\t2\t3"]), 4, "duplicate marker names on line 4: A"),
    ("\x00\x01binary garbage\n", 1, "not a TRC file"),
    ("", 1, "empty file"),
    ("PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\n", 2, "file ends inside the TRC header"),
])
def test_bad_files_name_file_line_and_problem(tmp_path, text, line, what):
    path = _write(tmp_path, text)
    with pytest.raises(MocapFormatError, match=what) as info:
        read_trc(path)
    assert info.value.line == line
    assert str(info.value).startswith(f"{path}:{line}: ")


def test_truncated_file_is_an_error(tmp_path, shared):
    text = shared("gait2392", "subject01_walk1.trc").read_text()
    cut = text[: text.index("\n", len(text) // 2) + 40]  # ends inside a data row
    path = _write(tmp_path, cut)
    with pytest.raises(MocapFormatError, match="truncated") as info:
        read_trc(path)
    assert info.value.line == cut.count("\n") + 1


def test_chunks_concatenate_to_the_whole_trial(shared):
    path = shared("gait2392", "subject01_walk1.trc")
    whole = read_trc(path)
    chunks = list(iter_trc_chunks(path, chunk_frames=50))
    assert [c.n_frames for c in chunks] == [50, 50, 50, 1]
    assert [c.metadata["first_frame"] for c in chunks] == [1, 51, 101, 151]
    np.testing.assert_array_equal(np.concatenate([c.positions for c in chunks]), whole.positions)
    np.testing.assert_array_equal(np.concatenate([c.times for c in chunks]), whole.times)
    assert count_trc_frames(path) == 151
    assert read_trc_header(path).names == whole.names


def _synthetic(n=40, m=4, seed=0):
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(n, m, 3)) * 0.5
    pos[3:7, 1] = np.nan
    pos[-1, 3] = np.nan
    return MarkerTrajectories(np.arange(n) / 120.0, [f"M{i}" for i in range(m)], pos, 120.0)


@pytest.mark.parametrize("units", ["mm", "m"])
def test_write_read_round_trip(tmp_path, units):
    t = _synthetic()
    path = tmp_path / "out.trc"
    write_trc(path, t, units=units)
    back = read_trc(path)
    assert back.names == t.names and back.rate == t.rate and back.metadata["units"] == units
    np.testing.assert_array_equal(np.isnan(back.positions), np.isnan(t.positions))
    np.testing.assert_allclose(back.positions, t.positions, atol=1e-9, rtol=0)
    np.testing.assert_allclose(back.times, t.times, atol=1e-8, rtol=0)
    assert "\tnan\tnan\tnan\t" in path.read_text()


def test_opensim_reads_our_trc_unchanged(tmp_path, osim, shared):
    for t in (_synthetic(), read_trc(shared("gait2392", "subject01_walk1.trc"))):
        path = tmp_path / "out.trc"
        write_trc(path, t)
        table = osim.TimeSeriesTableVec3(str(path))
        assert list(table.getColumnLabels()) == list(t.names)
        assert float(table.getTableMetaDataAsString("DataRate")) == t.rate
        assert table.getTableMetaDataAsString("Units") == "mm"
        assert table.getNumRows() == t.n_frames
        values = np.array([[list(table.getRowAtIndex(i)[j].to_numpy()) for j in range(t.n_markers)]
                           for i in range(t.n_frames)])
        np.testing.assert_array_equal(np.isnan(values), np.isnan(t.positions))
        np.testing.assert_allclose(values, t.positions * 1000, atol=5e-7, rtol=0)  # %.6f in mm
        np.testing.assert_allclose(list(table.getIndependentColumn()), t.times, atol=5e-9, rtol=0)


def test_chunked_writer_equals_write_trc(tmp_path):
    t = _synthetic(n=25)
    write_trc(tmp_path / "a.trc", t)
    with open(tmp_path / "b.trc", "w") as handle:
        writer = TrcWriter(handle, t.names, t.rate, t.n_frames, file_name="a.trc")
        for start in range(0, 25, 7):
            writer.write(t.times[start:start + 7], t.positions[start:start + 7])
        writer.close()
    assert (tmp_path / "a.trc").read_text() == (tmp_path / "b.trc").read_text()


def test_writer_checks_declared_frames_and_refuses_its_source(tmp_path):
    with open(tmp_path / "c.trc", "w") as handle:
        writer = TrcWriter(handle, ["A"], 100, 3)
        writer.write([0.0], np.zeros((1, 1, 3)))
        with pytest.raises(ValueError, match="declares 3 frames but 1 were written"):
            writer.close()
    path = tmp_path / "src.trc"
    path.write_text(trc_text(["A"], trc_rows([[1, 2, 3]])))
    t = read_trc(path)
    with pytest.raises(ConfigError, match="would overwrite the input"):
        write_trc(path, t)
    assert read_trc(path).positions.tolist() == t.positions.tolist()


_K = "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n"
_V = "100\t100\t2\t2\tmm\t100\t1\t2\n"
_L = "Frame#\tTime\tA\t\t\tB\t\t\t\n"
_X = "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
_R1, _R2 = "1\t0.0\t1\t2\t3\t4\t5\t6\n", "2\t0.01\t7\t8\t9\t10\t11\t12\n"


def _variant(keys=_K, values=_V, labels=_L, axes=_X, rows=(_R1, _R2), gap="\n", first="PathFileType\t4\t(X/Y/Z)\tx.trc\n"):
    return first + keys + values + labels + axes + gap + "".join(rows)


# Header and row variants that OpenSim 4.6's TRCFileAdapter reads, or refuses (measured with it).
_VARIANTS = {
    "plain": _variant(),
    "no gap line": _variant(gap=""),
    "crlf": _variant().replace("\n", "\r\n"),
    "values in runs of tabs, padded": _variant(values=_V.replace("\t", "\t\t  ")),
    "keys with a leading tab": _variant(keys="\t" + _K),
    "keys separated by spaces": _variant(keys=_K.replace("\t", " ")),
    "values separated by spaces": _variant(values=_V.replace("\t", " ")),
    "labels separated by spaces": _variant(labels=_L.replace("\t", " ")),
    "keys reordered": _variant(keys=_K.replace("DataRate\tCameraRate", "CameraRate\tDataRate")),
    "lowercase time": _variant(labels=_L.replace("Time", "time")),
    "axis labels missing": _variant(axes=""),
    "extra axis labels": _variant(axes=_X.replace("\n", "\tX3\tY3\n")),
    "blank line between keys and values": _variant(keys=_K + "\n"),
    "tab-only line before the data": _variant(gap="\t\t\t\n"),
    "NumMarkers 2.0": _variant(values=_V.replace("\t2\tmm", "\t2.0\tmm")),
    "NumMarkers disagrees": _variant(values=_V.replace("\t2\tmm", "\t3\tmm")),
    "name with a space": _variant(labels=_L.replace("B", "B C")),
    "one trailing tab": _variant(rows=(_R1.replace("\n", "\t\n"), _R2)),
    "two trailing tabs": _variant(rows=(_R1.replace("\n", "\t\t\n"), _R2)),
    "trailing tab and CR": _variant(rows=(_R1.replace("\n", "\t\r\n"), _R2)),
    "short row": _variant(rows=("1\t0.0\t1\t2\t3\n", _R2)),
    "long row": _variant(rows=(_R1.replace("\n", "\t7\n"), _R2)),
    "last marker blank, no trailing tab": _variant(rows=("1\t0.0\t1\t2\t3\t\t\t\n", _R2)),
    "last marker blank, trailing tab": _variant(rows=("1\t0.0\t1\t2\t3\t\t\t\t\n", _R2)),
    "blank and space-only cells": _variant(rows=("1\t0.0\t\t2\t3\t4\t \t6\n", _R2)),
    "NaN spellings": _variant(rows=("1\t0.0\tnan\t NaN \tNAN\t-nan\tnan(ind)\tNaNQ\n", _R2)),
    "partial NaN": _variant(rows=("1\t0.0\tnan\t2\t3\t4\t5\t6\n", _R2)),
    "E-format and signs": _variant(rows=("1\t0.0\t-2.73E-01\t+5\t.5e1\t5.\t1e-3\t  7  \n", _R2)),
    "row with an empty Frame#": _variant(rows=(_R1, "\t0.01\t7\t8\t9\t10\t11\t12\n")),
    "blank line inside the data": _variant(rows=(_R1, "\n", _R2)),
    "CRLF blank line inside the data": _variant(rows=(_R1, "\n", _R2)).replace("\n", "\r\n"),
    "tab-only line inside the data": _variant(rows=(_R1, "\t\t\n", _R2)),
    "no final line end": _variant(rows=(_R1, _R2.rstrip("\n"))),
    "short last row without a line end": _variant(rows=(_R1, "2\t0.01\t7\t8")),
    "time decreases": _variant(rows=(_R2, _R1.replace("0.0", "0.02"))),
    "leading space before PathFileType": " " + _variant(),
}


@pytest.mark.parametrize("name", list(_VARIANTS))
def test_reads_what_opensim_reads_and_refuses_what_it_refuses(tmp_path, osim, name):
    path = tmp_path / "v.trc"
    path.write_bytes(_VARIANTS[name].encode())
    assert_reads_as_opensim(osim, path)


def test_a_header_rate_that_disagrees_with_the_times_gives_way_to_them(tmp_path):
    """DataRate 50 over 0.01 s steps: the Time column's 100 Hz is used (OpenSim's IK and filters go
    by the times), with a warning naming the file, both rates and the one used; a 6 Hz filter is
    then a 6 Hz filter (with 50 Hz it cut at 12 Hz), and the output header says 100."""
    from osimcal.mocap.convert import convert_trial
    from osimcal.mocap.filtering import lowpass

    t = np.arange(200) / 100.0
    xyz = np.stack([1000 + 50 * np.sin(2 * np.pi * 12 * t), 900 + 20 * np.sin(2 * np.pi * 1 * t), 0 * t + 5], axis=1)
    path = _write(tmp_path, trc_text(["A"], trc_rows(xyz), rate=50), name="rate50.trc")
    with pytest.warns(OsimcalWarning, match=r"rate50\.trc:3: header DataRate=50 disagrees with the Time column "
                                            r"\(mean step 0\.01 s, 100 Hz\); using 100 Hz"):
        trial = read_trc(path)
    assert trial.rate == pytest.approx(100.0)
    out = tmp_path / "out.trc"
    with pytest.warns(OsimcalWarning, match="DataRate=50 disagrees"):
        convert_trial(path, out, filter_hz=6.0)
    filtered = read_trc(out)
    assert filtered.rate == pytest.approx(100.0)
    np.testing.assert_allclose(filtered.positions, lowpass(trial.positions, 100.0, 6.0), atol=2e-6)
    assert np.ptp(filtered.positions[20:-20, 0, 0]) < 0.05 * np.ptp(trial.positions[:, 0, 0])  # 12 Hz is gone (at 50 Hz: halved)


def test_rounded_times_agree_with_their_rate(shared, recwarn):
    """gait2392's 60 Hz times are rounded to 0.017 / 0.016 s steps: no rate warning."""
    assert read_trc(shared("gait2392", "subject01_walk1.trc")).rate == 60.0
    assert not [w for w in recwarn if "DataRate" in str(w.message)]


def test_rows_with_an_empty_frame_cell_are_named(tmp_path):
    """Lines before the first data row with an empty Frame# cell are skipped as OpenSim skips them:
    a warning says so; when every line is such, the error says why no row was found (qa27r R5: it said
    'no data rows after the header (empty trial)' above 151 full rows)."""
    rows = trc_rows(np.arange(12.0).reshape(4, 3) + 100.0)
    blank = ["\t" + r.split("\t", 1)[1] for r in rows]
    path = tmp_path / "blank_frames.trc"
    path.write_text(trc_text(["A"], blank))
    with pytest.raises(MocapFormatError, match=r"blank_frames.trc:7: the 4 lines after the header start with an "
                                               r"empty Frame# cell: no data row found"):
        read_trc(path)
    path.write_text(trc_text(["A"], blank[:2] + rows[2:], num_frames=4))
    with pytest.warns(OsimcalWarning, match=r"blank_frames.trc:7: 2 line\(s\) before the first data row start with an "
                                            "empty Frame# cell and are skipped, as OpenSim skips them"):
        assert read_trc(path).n_frames == 2


def test_a_time_column_in_milliseconds_is_bad_input(tmp_path):
    """Times 1000 times the DataRate's period (0, 16.667, 33.333 ... at 60 Hz) are milliseconds: refused
    (qa27 F17: read as a 0.06 Hz trial, a 3000 s motion, with only the generic rate warning)."""
    rows = trc_rows(np.arange(30.0).reshape(10, 3) + 100.0, rate=60)
    in_ms = ["\t".join([r.split("\t")[0], f"{float(r.split(chr(9))[1]) * 1000:.6f}", *r.split("\t")[2:]]) for r in rows]
    path = tmp_path / "ms.trc"
    path.write_text(trc_text(["A"], in_ms, rate=60))
    with pytest.raises(MocapFormatError, match=r"ms.trc:3: the Time column steps by 16.6667, 1000 times the period of "
                                               r"the header's DataRate=60 Hz: the times look like milliseconds"):
        read_trc(path)
    path.write_text(trc_text(["A"], rows, rate=60))
    assert read_trc(path).rate == pytest.approx(60.0, rel=1e-3)


def test_samples_written_as_zeros_are_named(tmp_path):
    """A marker exactly at (0, 0, 0) in some frames is read as data (as OpenSim reads it), with a warning
    naming the marker and frames (qa27r R6: only IK's health said 'off by 958 mm ... lost, stuck')."""
    values = np.arange(60.0).reshape(10, 6) + 100.0
    values[3:6, 3:6] = 0.0
    path = tmp_path / "zeros.trc"
    path.write_text(trc_text(["A", "B"], trc_rows(values)))
    with pytest.warns(OsimcalWarning, match=r"zeros.trc: markers exactly at \(0, 0, 0\): B in frames 3-5: missing "
                                            "samples written as zeros"):
        trial = read_trc(path)
    assert (trial.positions[3:6, 1] == 0).all()
