import sys

import numpy as np
import pytest

from osimcal.errors import ConfigError
from osimcal.mocap.matching import apply_match, match_markers, read_mapping
from osimcal.mocap.trajectories import MarkerTrajectories

STATIC_ONLY = ["R.Knee.Lat", "R.Knee.Med", "R.Ankle.Lat", "R.Ankle.Med",
               "L.Knee.Lat", "L.Knee.Med", "L.Ankle.Lat", "L.Ankle.Med"]


def _model_marker_names(path):
    from lxml import etree

    return [m.get("name") for m in etree.parse(str(path)).iter("Marker")]


def test_gait2392_walk_against_its_marker_set(shared):
    from osimcal.mocap import read_trc

    walk = read_trc(shared("gait2392", "subject01_walk1.trc"))
    model = _model_marker_names(shared("gait2392", "gait2392_Scale_MarkerSet.xml"))
    match = match_markers(walk.names, model)
    assert len(model) == 39 and len(match.pairs) == 31
    assert all(d == m for d, m in match.pairs) and set(match.how.values()) == {"exact"}
    assert match.model_without_data == STATIC_ONLY  # the scaling-only markers
    assert "R.Temple" in match.data_unmatched and len(match.data_unmatched) == 10
    report = match.report()
    assert report.splitlines()[0] == "matched 31 of 39 model markers (31 exact)"
    assert "model markers without data (8): R.Knee.Lat" in report


def test_mapping_from_toml_prefixes_and_order(tmp_path):
    path = tmp_path / "map.toml"
    path.write_text('[markers]\nLASI = "L.ASIS"\n"R.ASI" = "R.ASIS"\n')
    assert read_mapping(path) == {"LASI": "L.ASIS", "R.ASI": "R.ASIS"}
    data = ["Subj:LASI", "Subj:R.ASI", "Subj:C7", "Subj:*12"]
    model = ["R.ASIS", "L.ASIS", "C7", "Top.Head"]
    match = match_markers(data, model, mapping=path)
    assert match.pairs == [("Subj:R.ASI", "R.ASIS"), ("Subj:LASI", "L.ASIS"), ("Subj:C7", "C7")]
    assert match.how == {"R.ASIS": "mapping", "L.ASIS": "mapping", "C7": "exact"}
    assert match.model_without_data == ["Top.Head"] and match.data_unmatched == ["Subj:*12"]
    assert match_markers(data, model, strip_prefix=False).pairs == []


def test_mapping_errors_name_the_markers(tmp_path):
    data, model = ["LASI", "RASI", "C7"], ["L.ASIS", "R.ASIS", "C7"]
    with pytest.raises(ConfigError, match="data markers the trial does not have: LKNE") as info:
        match_markers(data, model, {"LASI": "L.ASIS", "LKNE": "L.Knee"})
    assert "model markers the model does not have: L.Knee" in str(info.value)
    with pytest.raises(ConfigError, match="same model marker: L.ASIS"):
        match_markers(data, model, {"LASI": "L.ASIS", "RASI": "L.ASIS"})
    with pytest.raises(ConfigError, match=r"contradicts exact name matches: LASI -> C7 \(but C7 matches C7"):
        match_markers(data, model, {"LASI": "C7"})
    path = tmp_path / "bad.toml"
    path.write_text('LASI = "L.ASIS"\nLKNE = "nowhere"\n')
    with pytest.raises(ConfigError, match=f"{path}: the marker mapping names data markers .*LKNE"):
        match_markers(data, model, path)


@pytest.mark.parametrize("text, what", [
    ("R.ASIS = 'RASI'\n", "quote labels that contain dots"),
    ("LASI = 3\n", "must map to a model marker name"),
    ("LASI = \n", "not valid TOML"),
    ("", "the mapping is empty"),
])
def test_bad_mapping_files(tmp_path, text, what):
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=what) as info:
        read_mapping(path)
    assert str(path) in str(info.value)


def test_missing_toml_library_is_a_clear_error(tmp_path, monkeypatch):
    path = tmp_path / "m.toml"
    path.write_text('A = "B"\n')
    monkeypatch.setitem(sys.modules, "tomllib", None)
    monkeypatch.setitem(sys.modules, "tomli", None)
    with pytest.raises(ConfigError, match="pip install tomli"):
        read_mapping(path)


def test_case_insensitive_fallback_is_optional_and_unambiguous():
    assert match_markers(["lasi", "C7"], ["LASI", "C7"]).pairs == [("C7", "C7")]
    match = match_markers(["lasi", "C7"], ["LASI", "C7"], case_insensitive=True)
    assert match.pairs == [("lasi", "LASI"), ("C7", "C7")] and match.how["LASI"] == "case"
    ambiguous = match_markers(["lasi", "Lasi"], ["LASI"], case_insensitive=True)
    assert ambiguous.pairs == [] and ambiguous.model_without_data == ["LASI"]


def test_prefix_collision_is_an_error():
    with pytest.raises(ConfigError, match=r"markers equal \(LASI\)"):
        match_markers(["A:LASI", "B:LASI"], ["LASI"])


def test_apply_match_renames_and_keeps_values():
    pos = np.random.default_rng(0).normal(size=(4, 3, 3))
    traj = MarkerTrajectories(np.arange(4) / 10, ["S:LASI", "S:C7", "S:*1"], pos, 10.0, "t.c3d")
    out = apply_match(traj, match_markers(traj.names, ["C7", "L.ASIS"], {"LASI": "L.ASIS"}))
    assert out.names == ("C7", "L.ASIS")
    np.testing.assert_array_equal(out.positions[:, 0], pos[:, 1])
    np.testing.assert_array_equal(out.positions[:, 1], pos[:, 0])
    assert out.metadata["renamed"] == {"S:C7": "C7", "S:LASI": "L.ASIS"}
    with pytest.raises(ConfigError, match="t.c3d: no marker matches the model"):
        apply_match(traj, match_markers(traj.names, ["Nope"]))
