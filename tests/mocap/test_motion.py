import numpy as np
import pytest

from osimcal.errors import MocapFormatError, OsimcalWarning
from osimcal.mocap.motion import coordinate_name, read_motion, write_motion

IK_HEADER = """Coordinates
version=1
nRows=3
nColumns=3
inDegrees=yes

Units are S.I. units (second, meters, Newtons, ...)
If the header above contains a line with 'inDegrees', this indicates whether rotational values are in degrees (yes) or radians (no).

endheader
time\ta\tb
"""


def test_reads_gait2392_reference_ik(shared):
    with pytest.warns(OsimcalWarning, match="no inDegrees line: degrees, as OpenSim's Storage reads a .mot without"):
        m = read_motion(shared("gait2392", "OutputReference", "subject01_walk1_ik.mot"))
    assert m.name == "first trial"
    assert m.values.shape == (211, 164) and m.n_rows == 211
    assert m.columns[:4] == ("pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_tilt")
    assert m.in_degrees  # SIMM-era .mot (no version, no inDegrees line): degrees, as OpenSim's Storage reads it
    assert m.header == {"nRows": "211", "nColumns": "165"}
    assert m.times[0] == 0.5 and m.times[-1] == pytest.approx(4.0)
    assert m.column("pelvis_tilt")[0] == pytest.approx(4.83227998552137540000)


def test_reads_arm26_reference_ik(shared):
    m = read_motion(shared("arm26", "OutputReference", "arm26_InverseKinematics.mot"))
    assert (m.name, m.in_degrees, m.columns) == ("Coordinates", True, ("r_shoulder_elev", "r_elbow_flex"))
    assert m.header["version"] == "1" and m.values.shape == (121, 2)
    np.testing.assert_allclose(m.values[1], [-0.03657365, 0.01417949])


def test_writes_opensim_ik_layout_exactly(tmp_path):
    path = tmp_path / "ik.mot"
    write_motion(path, [0.0, 0.01, 0.02], ["a", "b"], [[1.0, -2.5], [90.0, 0.0], [-0.03394423, 1e-9]],
                 in_degrees=True)
    text = path.read_text()
    assert text.startswith(IK_HEADER)
    assert text.splitlines()[11] == "    0.0000000000\t    1.0000000000\t   -2.5000000000"
    assert text.splitlines()[12].split("\t")[1] == "   90.0000000000"  # written as given, no conversion
    assert text.splitlines()[13].split("\t")[2] == "    0.0000000010"  # 0.1 nm / 1e-10 degree resolution


def test_opensim_reads_our_mot_unchanged(tmp_path, osim, shared):
    ref = read_motion(shared("arm26", "OutputReference", "arm26_InverseKinematics.mot"))
    path = tmp_path / "out.mot"
    write_motion(path, ref.times, ref.columns, ref.values, in_degrees=True, extra_header={"source": "osimcal"})
    table = osim.TimeSeriesTable(str(path))
    assert list(table.getColumnLabels()) == list(ref.columns)
    assert table.getTableMetaDataAsString("inDegrees") == "yes"
    assert table.getTableMetaDataAsString("source") == "osimcal"
    np.testing.assert_allclose(table.getMatrix().to_numpy(), ref.values, atol=5e-9, rtol=0)
    np.testing.assert_allclose(list(table.getIndependentColumn()), ref.times, atol=5e-9, rtol=0)
    back = read_motion(path)
    np.testing.assert_array_equal(back.values, ref.values)  # the reference has 8 decimals, we write 10
    assert back.header["source"] == "osimcal"


def test_reads_opensim_4x_sto_with_full_paths(tmp_path, osim):
    table = osim.TimeSeriesTable()
    table.setColumnLabels(["/jointset/r_shoulder/r_shoulder_elev/value", "/jointset/r_elbow/r_elbow_flex/speed"])
    for i in range(4):
        table.appendRow(0.01 * i, osim.RowVector([0.1 * i, -0.2 * i]))
    table.addTableMetaDataString("inDegrees", "no")
    path = tmp_path / "states.sto"
    osim.STOFileAdapter().write(table, str(path))
    m = read_motion(path)
    assert m.name == "" and m.in_degrees is False
    assert m.header["DataType"] == "double" and "OpenSimVersion" in m.header
    assert m.columns[0] == "/jointset/r_shoulder/r_shoulder_elev/value"
    np.testing.assert_allclose(m.column("r_shoulder_elev"), [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(m.values[:, 1], [0.0, -0.2, -0.4, -0.6])


def test_whitespace_separated_and_coordinate_name(tmp_path):
    path = tmp_path / "ws.mot"
    path.write_text("walk\nnRows=2\nnColumns=3\ninDegrees=no\nendheader\ntime  knee  hip\n0.0  1.0  2.0\n"
                    "0.1   3.0   nan\n")
    m = read_motion(path)
    assert m.columns == ("knee", "hip") and m.in_degrees is False
    assert np.isnan(m.values[1, 1]) and m.values[1, 0] == 3.0
    assert coordinate_name("/jointset/hip_r/hip_flexion_r/value") == "hip_flexion_r"
    assert coordinate_name("hip_flexion_r") == "hip_flexion_r"
    assert coordinate_name("/jointset/hip_r/hip_flexion_r/speed") == "/jointset/hip_r/hip_flexion_r/speed"
    with pytest.raises(KeyError, match="no column 'ankle'"):
        m.column("ankle")


BODY = "time\ta\tb\n0.0\t1\t2\n0.1\t3\t4\n"


@pytest.mark.parametrize("text, what, line", [
    ("Coordinates\nnRows=2\n" + BODY, "no 'endheader' line", None),
    ("x\nendheader\n" + BODY + "0.2\t5\n", "data row has 2 values but there are 3 columns", 6),
    ("x\nendheader\n" + BODY + "0.2\t5\t6", None, None),  # a complete last row without newline is fine
    ("x\nendheader\n" + BODY + "0.2\t5", r"truncated", 6),
    ("x\nendheader\n" + BODY.replace("0.1\t3\t4", "0.1\t\t4"), r"empty cell in column 2 \('a'\) \(time being 1\)", 5),
    ("x\nendheader\n" + BODY.replace("0.1\t3\t4", "0.1\t3\t"), r"empty cell in column 3 \('b'\)", 5),
    ("x\nendheader\n" + BODY.replace("\t3\t", "\tthree\t"), "column 'a' value 'three' is not a number", 5),
    ("x\ninDegrees=maybe\nendheader\n" + BODY, "inDegrees='maybe'", 2),
    ("x\nendheader\nframe\ta\n0\t1\n", "first column should be 'time'", 3),
    ("x\nendheader\ntime\ta\n", "empty table", 3),
    ("x\nendheader\n\n", "no column-name line", 2),
])
def test_bad_motion_files(tmp_path, text, what, line):
    path = tmp_path / "bad.mot"
    path.write_text(text)
    if what is None:
        assert read_motion(path).n_rows == 3
        return
    with pytest.raises(MocapFormatError, match=what) as info:
        read_motion(path)
    assert info.value.line == line and str(info.value).startswith(str(path))


def test_nrows_disagreement_warns(tmp_path):
    path = tmp_path / "short.mot"
    path.write_text("x\nnRows=5\nendheader\n" + BODY)
    with pytest.warns(OsimcalWarning, match="nRows=5 but the file has 2 data rows"):
        assert read_motion(path).n_rows == 2


def test_ncolumns_disagreement_warns_and_the_column_line_counts(tmp_path, osim):
    """OpenSim's STOFileAdapter reads walk3d's coordinates.sto (nColumns=40, 32 columns) by its
    column line; so does osimcal, with a warning."""
    path = tmp_path / "wide.sto"
    path.write_text("x\nnColumns=40\ninDegrees=no\nendheader\n" + BODY)
    with pytest.warns(OsimcalWarning, match=":2: the header says nColumns=40 but the column line has 3 names"):
        table = read_motion(path)
    theirs = osim.TimeSeriesTable(str(path))
    assert table.columns == tuple(theirs.getColumnLabels())
    np.testing.assert_array_equal(table.values, theirs.getMatrix().to_numpy())


def test_write_motion_rejects_bad_input(tmp_path):
    path = tmp_path / "w.mot"
    with pytest.raises(ValueError, match="shape"):
        write_motion(path, [0, 1], ["a"], [[1, 2]], in_degrees=False)
    with pytest.raises(ValueError, match="'time' is written automatically"):
        write_motion(path, [0], ["time"], [[1]], in_degrees=False)
    with pytest.raises(ValueError, match="tab/newline"):
        write_motion(path, [0], ["a\tb"], [[1]], in_degrees=False)
    with pytest.raises(ValueError, match="times must increase"):
        write_motion(path, [0, 0], ["a"], [[1], [2]], in_degrees=False)
    with pytest.raises(ValueError, match="not a key=value line"):
        write_motion(path, [0], ["a"], [[1]], in_degrees=False, extra_header={"bad key": 1})
    assert not path.exists()


# Header forms x inDegrees lines x extensions, each read by OpenSim 4.6's Storage (GUI, AnalyzeTool, IK
# coordinate file) and by osimcal: the same degrees flag, except where Storage overrides an explicit
# radians line of a SIMM .mot (no version line), where osimcal believes the line (as TimeSeriesTable does).
FORMS = {"simm": ["walk", "nRows=2", "nColumns=3"], "v0": ["walk", "version=0", "nRows=2", "nColumns=3"],
         "v1": ["walk", "version=1", "nRows=2", "nColumns=3"],
         "4x": ["version=3", "OpenSimVersion=4.6", "DataType=double"], "bare": ["walk", "DataType=double"]}
FLAGS = {"none": [], "yes": ["inDegrees=yes"], "no": ["inDegrees=no"], "Yes": ["inDegrees=Yes"], "y": ["inDegrees=y"],
         "true": ["inDegrees=true"], "1": ["inDegrees=1"], "lower_no": ["indegrees=no"],
         "lower_yes": ["indegrees=yes"], "spaced": ["inDegrees = yes"], "angles": ["Angles are in degrees."],
         "angles_rad": ["Angles are in radians."]}


@pytest.mark.parametrize("ext", [".mot", ".sto"])
@pytest.mark.parametrize("flag", FLAGS)
@pytest.mark.parametrize("form", FORMS)
def test_degrees_flag_is_read_as_opensim_storage_reads_it(osim, tmp_path, form, flag, ext):
    import warnings

    path = tmp_path / f"{form}_{flag}{ext}"
    path.write_text("\n".join(FORMS[form] + FLAGS[flag] + ["endheader", BODY]))
    table = osim.TimeSeriesTable(str(path))
    exact_yes = table.hasTableMetaDataKey("inDegrees") and table.getTableMetaDataAsString("inDegrees") == "yes"
    if form == "bare":  # no version, no nRows/nColumns: Storage refuses the file, TimeSeriesTable reads it
        with pytest.raises(Exception):
            osim.Storage(str(path))
        storage = exact_yes
    else:
        storage = osim.Storage(str(path)).isInDegrees()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ours = read_motion(path).in_degrees
    said = [str(w.message) for w in caught if issubclass(w.category, OsimcalWarning)]
    simm_radians = form in ("simm", "v0") and ext == ".mot" and flag in ("no", "true", "1", "angles_rad")
    if simm_radians:  # Storage: degrees whatever the line says; TimeSeriesTable and osimcal: radians
        assert storage and not ours and not exact_yes
        assert any("add version=1 to the header" in m for m in said)
    else:
        assert ours == storage
    if storage != exact_yes or flag.startswith("lower") or flag in ("true", "1"):
        assert said, "OpenSim's readers disagree or the line is odd: a warning must say so"
    if flag.startswith("lower"):
        assert any("is ignored, as OpenSim ignores it" in m for m in said)
    if flag in ("yes", "no") and not simm_radians:
        assert not said
    if form == "bare" and (storage != exact_yes or flag not in ("yes", "no", "angles_rad", "none")):
        assert any("OpenSim's Storage cannot read it" in m for m in said)


def test_a_4x_sto_without_indegrees_is_radians_as_opensim_writes_it(osim, tmp_path):
    """STOFileAdapter writes no inDegrees line for a table without that metadata: the values are
    radians (OpenSim reads them so); osimcal read them as degrees before (qa27r R1)."""
    table = osim.TimeSeriesTable()
    table.setColumnLabels(["pelvis_tilt", "knee_angle_r"])
    for i in range(3):
        table.appendRow(0.01 * i, osim.RowVector([0.213, -0.5 * i]))
    path = tmp_path / "q.sto"
    osim.STOFileAdapter().write(table, str(path))
    assert "inDegrees" not in path.read_text()
    assert osim.Storage(str(path)).isInDegrees() is False
    m = read_motion(path)
    assert m.in_degrees is False and m.header["version"] == "3"
    np.testing.assert_allclose(m.column("pelvis_tilt"), 0.213)
