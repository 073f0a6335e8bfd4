"""The prior on marker placement: classes from the names of the lab marker sets (OpenSim's, the
corpus's, the whole-body model's), from geometry where names say nothing, the overrides (sidecar
beside the model, setup file, command line), and the errors for bad overrides."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from osimcal.calibration.priors import CLASS_SIGMA, classify_name, marker_priors, read_prior_sidecar
from osimcal.cli import main
from osimcal.errors import ConfigError
from osimcal.model import load_model
from tests.conftest import shared_path

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.mark.parametrize("name, body, cls, sigma_mm", [
    ("R.Knee.Lat", "femur_r", "landmark", 5), ("L.Ankle.Med", "tibia_l", "landmark", 5), ("R.Heel", "calcn_r", "landmark", 5),
    ("R.ASIS", "pelvis", "landmark", 5), ("V.Sacral", "pelvis", "landmark", 5), ("R.Midfoot.Sup", "calcn_r", "landmark", 10), ("R.Thigh.Upper", "femur_r", "tracking", 30),
    ("L.Shank.Front", "tibia_l", "tracking", 30), ("Top.Head", "torso", "unclassified", 15),
    ("R.Acromium", "torso", "unclassified", 15),  # an acromion riding a torso without a scapula
    ("r_mknee_study", "femur_r", "landmark", 5), ("r_thigh1_study", "femur_r", "tracking", 30), ("RHJC_study", "pelvis", "unclassified", 15),
    ("RASI", "pelvis", "landmark", 5), ("LKNE", "femur_l", "landmark", 5), ("RTHI", "femur_r", "tracking", 30),
    ("RFHD", "head", "tracking", 30), ("RSHO", "scapula_r", "landmark", 5), ("RTARI", "foot_r", "landmark", 5),
    ("R.TH2", "femur_r", "tracking", 30), ("MidASIS", "pelvis", "unclassified", 15), ("LKnee", "femur_l", "unclassified", 15),
    ("r_humerus_epicondyle", "r_humerus", "landmark", 5), ("C7", "thorax", "landmark", 5),
])
def test_names_of_common_marker_sets(name, body, cls, sigma_mm):
    found = classify_name(name, body)
    assert found is not None and found[0] == cls and found[1] == pytest.approx(sigma_mm / 1000), found


def test_every_marker_of_the_shipped_and_shared_sets_gets_a_class():
    """gait2392's 39, the whole-body model's 40, OpenCap's 43: no gait2392 marker is left to the
    default, and the wands, clusters and headbands are tracking markers."""
    gait = load_model(shared_path("gait2392", "gait2392_simbody.osim"), markers=shared_path("gait2392", "gait2392_Scale_MarkerSet.xml"))
    priors = marker_priors(gait, {})
    assert all(p.source == "name rule" and p.reason != "no rule matched" for p in priors.values())
    assert sorted(n for n, p in priors.items() if p.cls == "tracking") == sorted(
        f"{s}.{seg}.{part}" for s in "RL" for seg in ("Thigh", "Shank") for part in ("Upper", "Front", "Rear"))
    wholebody = marker_priors(load_model(MODELS / "osim" / "wholebody.osim"), {})
    assert {n for n, p in wholebody.items() if p.cls == "tracking"} == {"RFHD", "LFHD", "RBHD", "LBHD"}
    lai = marker_priors(load_model(shared_path("corpus", "opencap", "LaiArnoldModified2017_contacts.osim")), {})
    assert sum(p.cls == "tracking" for p in lai.values()) == 12 and lai["RHJC_study"].cls == "unclassified"


def test_unnamed_markers_riding_one_segment_form_a_cluster():
    """Three markers with names that say nothing, on the thigh away from its joints: tracking
    ("cluster"); two such markers, or markers at a joint, stay unclassified."""
    import dataclasses

    model = load_model(MODELS / "osim" / "wholebody.osim")
    femur = model.body_index("femur_r")
    knee = next(j for j in model.joints if j.parent == femur).X_P_F[:3, 3]
    markers = list(model.markers)
    for i, (name, where) in enumerate([("P1", knee * 0.5 + [0.05, 0, 0]), ("P2", knee * 0.5 + [0, 0, 0.06]),
                                       ("P3", knee * 0.4 + [-0.05, 0, 0]), ("Q1", knee + [0.005, 0, 0])]):
        base = markers[model.marker_index("RKNE")]
        markers.append(dataclasses.replace(base, name=name, location=np.array(where), location_in_body=np.array(where)))
    priors = marker_priors(dataclasses.replace(model, markers=tuple(markers)), {})
    assert [priors[n].cls for n in ("P1", "P2", "P3")] == ["tracking"] * 3 and priors["P1"].source == "cluster"
    assert priors["Q1"].cls == "unclassified" and priors["Q1"].sigma == CLASS_SIGMA["unclassified"]
    two = marker_priors(dataclasses.replace(model, markers=tuple(markers[:-2])), {})
    assert two["P1"].cls == "unclassified"


def test_overrides_apply_in_order_and_say_where_from():
    model = load_model(MODELS / "osim" / "wholebody.osim")
    overrides = (("sidecar", {"RKNE": "tracking", "C7": {"sigma_m": 0.02}}, "x_marker_priors.json"),
                 ("setup", {"RKNE": {"class": "landmark", "sigma_m": 0.003}}, "setup.xml"),
                 ("cli", {"C7": "unclassified"}, "--marker-prior"))
    priors = marker_priors(model, {"RKNE": "xz"}, overrides, class_sigma={"unclassified": 0.012})
    assert (priors["RKNE"].cls, priors["RKNE"].sigma, priors["RKNE"].source, priors["RKNE"].free_axes) == ("landmark", 0.003, "setup", "xz")
    assert (priors["C7"].cls, priors["C7"].sigma, priors["C7"].source) == ("unclassified", 0.012, "cli")


@pytest.mark.parametrize("entry, message", [
    ({"NOPE": "landmark"}, "entry 'NOPE': no marker of that name"),
    ({"RKNE": {"sigma_m": 0.0}}, "entry 'RKNE': sigma must be a positive number"),
    ({"RKNE": {"sigma_m": float("nan")}}, "entry 'RKNE': sigma must be a positive number"),
    ({"RKNE": -0.01}, "entry 'RKNE': sigma must be a positive number"),
    ({"RKNE": "bone"}, "entry 'RKNE': unknown class 'bone'"),
    ({"RKNE": {"class": "landmark", "sigma_m": 5}}, r"entry 'RKNE': sigma 5 m for RKNE is not plausible .*give metres \(0.005 for 5 mm\)"),
])
def test_bad_sidecar_names_file_and_entry_and_writes_nothing(tmp_path, entry, message, capsys):
    model = tmp_path / "wb.osim"
    shutil.copy(MODELS / "osim" / "wholebody.osim", model)
    sidecar = tmp_path / "wb_marker_priors.json"
    sidecar.write_text(json.dumps(entry).replace("NaN", "NaN"))
    with pytest.raises(ConfigError, match=f"wb_marker_priors.json: {message}"):
        read_prior_sidecar(model, load_model(model).marker_names)
    trial = sorted((MODELS / "sample").glob("throw*.c3d"))[0]
    out = tmp_path / "out"
    assert main(["-q", "calibrate", str(model), str(trial), "--rotate", "zup", "-o", str(out)]) == 2
    assert "wb_marker_priors.json" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob(".out*")), "nothing written"


@pytest.mark.parametrize("option, message", [("RKNE=bone", "unknown class 'bone'"), ("RKNE=landmark:-1", "sigma must be a positive"),
                                             ("NOPE=tracking", "entry 'NOPE'"), ("RKNE", "expected MARKER=CLASS"),
                                             ("RKNE=landmark:5", "sigma 5 m for RKNE is not plausible for a marker offset"),
                                             ("RKNE=0.25", "sigma 0.25 m for RKNE"), ("RKNE=50", "give metres (0.05 for 50 mm)")])
def test_bad_command_line_prior_is_an_error(tmp_path, option, message, capsys):
    trial = sorted((MODELS / "sample").glob("throw*.c3d"))[0]
    out = tmp_path / "out"
    assert main(["-q", "calibrate", str(MODELS / "osim" / "wholebody.osim"), str(trial), "--rotate", "zup",
                 "--marker-prior", option, "-o", str(out)]) == 2
    assert message in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("option, spec", [("RKNE=0.005", 0.005), ("RKNE=5e-3", 0.005), ("RKNE=1E-2", 0.01), ("RKNE=+0.01", 0.01),
                                          ("RKNE=tracking", {"class": "tracking"}),
                                          ("RKNE=landmark:5e-3", {"class": "landmark", "sigma_m": 0.005})])
def test_command_line_prior_reads_any_spelling_of_a_number(option, spec):
    from osimcal.cli import _parse_marker_prior

    assert _parse_marker_prior(option) == ("RKNE", spec)


@pytest.mark.parametrize("table", [{"bone": 0.01}, {"landmark": -0.005}, {"tracking": float("nan")}, {"landmark": "5mm"},
                                   {"landmark": 5}])
def test_a_bad_class_sigma_is_refused_before_anything_runs(table):
    from osimcal.calibration import CalibrationOptions
    from osimcal.validate import check_options

    with pytest.raises(ConfigError, match="class_sigma"):
        check_options(CalibrationOptions(class_sigma=table))
    check_options(CalibrationOptions(class_sigma={"landmark": 0.004, "tracking": 0.02}))


def test_a_setup_prior_sd_in_mm_is_refused_naming_the_setup_and_marker(tmp_path, capsys):
    """A MarkerPriorSet sigma of 5 (5 m; meant as 5 mm) is refused as the command line's and the
    sidecar's are (one check, priors.check_sigma), naming the setup and the marker; a sigma of
    0.2 m (the bound) is taken."""
    from osimcal.calibration import write_setup
    from osimcal.cli import _calibration_setup, build_parser

    trial = sorted((MODELS / "sample").glob("throw*.c3d"))[0]
    argv = ["calibrate", str(MODELS / "osim" / "wholebody.osim"), str(trial), "-o", str(tmp_path / "out"),
            "--marker-prior", "RKNE=landmark:5"]
    setup, _ = _calibration_setup(build_parser(argv).parse_args(argv))
    path = write_setup(setup, tmp_path / "setup.xml")
    assert main(["-q", "calibrate", "--setup", str(path), "--rotate", "zup"]) == 2
    err = capsys.readouterr().err
    assert "setup.xml: MarkerPriorSet: entry 'RKNE': sigma 5 m for RKNE" in err and "give metres (0.005 for 5 mm)" in err
    assert not (tmp_path / "out").exists()
    from osimcal.calibration.priors import check_prior_entry
    assert check_prior_entry("RKNE", 0.2, "x", {"RKNE"}) == {"sigma_m": 0.2}
