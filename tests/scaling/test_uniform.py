"""uniform_scale and the model height it divides by."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from osimcal.errors import ConfigError
from osimcal.model import load_model
from osimcal.model.write import write_model
from osimcal.scaling import model_height, run_scale_setup, scale_model, uniform_scale
from osimcal.scaling.uniform import measure_height
from tests.conftest import shared_path
from tests.scaling.helpers import compare


@pytest.fixture
def gait(shared):
    return load_model(shared("gait2392", "gait2392_simbody.osim"), markers=shared("gait2392", "gait2392_Scale_MarkerSet.xml"))


def test_model_height_from_meshes_and_markers(gait, shared):
    height, what = measure_height(gait, search_paths=[shared("Geometry")])
    assert height == pytest.approx(1.6845, abs=5e-4) and what.startswith("19 body meshes")
    # from the head marker to the heel / toe markers: a little less
    markers_only = model_height(gait, meshes=False)
    assert markers_only == pytest.approx(1.6744, abs=5e-4) and markers_only < height
    with pytest.warns(Warning, match="mesh"):
        assert model_height(gait) == pytest.approx(markers_only)  # meshes not found next to the model


def test_uniform_scale_is_one_factor_on_every_body(gait, shared, tmp_path):
    height = model_height(gait, search_paths=[shared("Geometry")])
    scaled = uniform_scale(gait, 1.80, 75.0, search_paths=[shared("Geometry")])
    factor = 1.80 / height
    expected = scale_model(gait, {b.name: factor for b in gait.bodies}, mass=75.0)
    assert max(compare(scaled, expected).values()) == 0.0
    assert sum(b.mass for b in scaled.bodies) == pytest.approx(75.0, rel=1e-12)
    assert model_height(scaled, search_paths=[shared("Geometry")]) == pytest.approx(1.80, rel=1e-12)
    # the mass distribution is kept: every body mass x the same factor
    ratios = [a.mass / b.mass for a, b in zip(scaled.bodies, gait.bodies)]
    assert np.ptp(ratios) < 1e-12
    write_model(scaled, tmp_path / "scaled.osim")


def test_uniform_scale_loads_in_opensim(osim, shared, tmp_path):
    model = load_model(shared("arm26", "arm26.osim"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path = write_model(uniform_scale(model, 1.7, model_height_m=1.6), tmp_path / "arm.osim")
    osim.Model(str(path)).initSystem()


@pytest.mark.parametrize("height", [0.0, -1.7, float("nan"), 1800.0, "tall"])
def test_bad_heights(gait, height):
    with pytest.raises(ConfigError, match="height"):
        uniform_scale(gait, height, model_height_m=1.7)


def test_bad_mass_and_model_height(gait):
    with pytest.raises(ConfigError, match="mass"):
        uniform_scale(gait, 1.8, 0.0, model_height_m=1.7)
    with pytest.raises(ConfigError, match="height"):
        uniform_scale(gait, 1.8, model_height_m=-1.0)


def test_setup_outputs_go_beside_the_setup_by_default(tmp_path, shared):
    for name in ("gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml", "subject01_static.trc", "subject01_Setup_Scale.xml"):
        (tmp_path / name).write_bytes(shared("gait2392", name).read_bytes())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = run_scale_setup(tmp_path / "subject01_Setup_Scale.xml")
    assert {p.name for p in run.written} == {"subject01_scaledOnly.osim", "subject01_scaleSet_applied.xml",
                                             "subject01_static_output.mot", "subject01_simbody.osim"}
    assert all(p.parent == tmp_path for p in run.written)
    assert (tmp_path / "gait2392_simbody.osim").read_bytes() == shared("gait2392", "gait2392_simbody.osim").read_bytes()


def test_a_height_from_body_origins_alone_is_refused(shared, tmp_path, capsys):
    """No mesh found (gait2392's meshes are in ../Geometry, not searched) and no markers: the body
    origins give 1.017 m (factor 1.77 for 1.80 m); that is bad input naming the model file, where
    the meshes were looked for and the CLI options, in the API and the CLI alike."""
    from osimcal.cli import main

    path = shared("gait2392", "gait2392_simbody.osim")
    bare = load_model(path)
    with pytest.raises(ConfigError, match=r"no markers.*--model-height H.*--geometry DIR.*--markers SET\.xml"):
        uniform_scale(bare, 1.80)
    with pytest.raises(ConfigError, match="meshes not used"):
        model_height(bare, meshes=False)
    out = tmp_path / "u.osim"
    assert main(["scale", str(path), "--height", "1.80", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "19 mesh file(s)" in err and f"looked in {path.parent}" in err
    assert "--model-height H" in err and "--geometry DIR" in err and "--markers SET.xml" in err
    assert not out.exists()
    # what is named there works: the mesh folder gives the true factor, the markers a close one
    assert main(["scale", str(path), "--height", "1.80", "--geometry", str(shared("Geometry")), "-o", str(out)]) == 0
    assert "factor 1.0726" in capsys.readouterr().out
    markers = shared("gait2392", "gait2392_Scale_MarkerSet.xml")
    assert main(["scale", str(path), "--height", "1.80", "--markers", str(markers), "-o", str(out), "--overwrite"]) == 0
    printed = capsys.readouterr()
    assert "factor 1.0750" in printed.out
    assert re.search(r"19 mesh\(es\) not found.*--model-height H.*--geometry DIR", printed.err)
    assert main(["scale", str(path), "--height", "1.80", "--model-height", "1.6845", "-o", str(out), "--overwrite"]) == 0


REPO = __import__("pathlib").Path(__file__).resolve().parents[2]
WHOLE_BODIES = [("gait2392", "gait2392_simbody.osim"), ("gait2392", "OutputReference", "subject01_simbody.osim"),
                ("corpus", "opensim-core", "walk3d", "subject_walk_scaled.osim"),
                ("corpus", "opensim-core", "gait2392_walks", "subject01_gait2392_scaled.osim"),
                ("corpus", "opensim-core", "tracking10dof", "subject01.osim"),
                ("corpus", "opensim-models", "gait10dof18musc_pipeline", "subject01.osim"),
                ("corpus", "opencap", "LaiUhlrich2022.osim"), ("corpus", "pose2sim", "Model_Pose2Sim_simple.osim")]


def test_a_model_that_is_not_a_standing_body_has_no_height(shared, tmp_path, capsys):
    """arm26's markers span 0.573 m (a factor 3.14 for 1.80 m, once written with exit 0): bad input
    naming the model, the extent, what it was measured from, the factor and --model-height; with
    its meshes (0.993 m) its root body is too high in it for a trunk and head, as a legs-only
    model's (leg39, 100 %). In the API, the CLI's scale and calibrate alike; nothing written. The
    stature given is never checked."""
    from osimcal.calibration import calibrate
    from osimcal.cli import main

    arm = shared("arm26", "arm26.osim")
    out = tmp_path / "s.osim"
    assert main(["scale", str(arm), "--height", "1.80", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(arm) in err and "not a standing body" in err and "0.573 m" in err and "3 markers" in err
    assert "factor would be 3.141" in err and "--model-height H" in err and "0.9-2.2 m" in err
    assert not out.exists()
    assert main(["scale", str(arm), "--height", "1.80", "--geometry", str(shared("Geometry")), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "0.993 m" in err and "36 body meshes" in err and "root body 'base' at 73 %" in err and not out.exists()
    with pytest.raises(ConfigError, match=r"leg39\.osim: not a standing body.*'pelvis' at 100 %.*trunk and head"):
        uniform_scale(load_model(shared("leg39", "leg39.osim")), 1.80)
    trial = shared("arm26", "arm26_elbow_flex.trc")
    assert main(["-q", "calibrate", str(arm), str(trial), "--height", "1.80", "-o", str(tmp_path / "c")]) == 2
    assert "not a standing body" in capsys.readouterr().err and not (tmp_path / "c").exists()
    with pytest.raises(ConfigError, match="factor would be 3.141"):
        calibrate(arm, [trial], height=1.80)
    assert main(["scale", str(arm), "--height", "1.80", "--model-height", "1.75", "-o", str(out)]) == 0
    assert "factor 1.028571" in capsys.readouterr().out


@pytest.mark.parametrize("parts", WHOLE_BODIES, ids=lambda p: p[-1])
def test_whole_body_models_stand(shared, parts):
    """Every whole-body model of ../shared and models/ (meshes where they are found, else markers)
    is a standing body: its measured height is kept."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_model(shared(*parts))
        assert 1.3 < model_height(model, search_paths=[shared("Geometry")]) < 1.95


def test_a_body_measured_to_its_shoulders_has_no_height(tmp_path, capsys):
    """OpenCap's LaiArnold2017 model has no head marker: without its meshes its extent ends at
    C7_study, 1.645 m against the 1.898 m its meshes give (a factor 13 % too large, once written
    with exit 0). That is bad input naming the marker, with --geometry and --model-height as the
    ways out; with the meshes found it stands. So with constraintTest's markers (its top one
    R.Shoulder)."""
    from osimcal.cli import main

    path = shared_path("corpus", "opencap", "LaiArnoldModified2017_contacts.osim")
    geometry = shared_path("Geometry")
    if not path.exists() or not geometry.is_dir():
        pytest.skip(f"needs ../shared: {path}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_model(path)
        with pytest.raises(ConfigError, match=r"highest point the marker 'C7_study' \(1\.645 m.*not a head marker.*--model-height"):
            model_height(model)
        assert model_height(model, search_paths=[geometry]) == pytest.approx(1.898, abs=2e-3)
        constraint = load_model(shared_path("corpus", "opensim-core", "ik", "constraintTest_ikOnly.osim"))
        with pytest.raises(ConfigError, match=r"highest point the marker 'R\.Shoulder' \(1\.461 m"):
            model_height(constraint, search_paths=[geometry])  # 155 of its meshes not there either
    out = tmp_path / "s.osim"
    assert main(["scale", str(path), "--height", "1.70", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "C7_study" in err and "--geometry DIR" in err and "factor would be 1.034" in err and not out.exists()
    assert main(["scale", str(path), "--height", "1.70", "--geometry", str(geometry), "-o", str(out)]) == 0
    assert "factor 0.8955" in capsys.readouterr().out


def test_a_head_marker_ends_the_extent():
    """The top marker's name decides whether an extent without a mesh above it reaches the head."""
    from osimcal.scaling.uniform import HEAD_MARKER

    assert all(HEAD_MARKER.search(n) for n in ("Top.Head", "Head", "RFHD", "LBHD", "Vertex", "head_top"))
    assert not any(HEAD_MARKER.search(n) for n in ("C7_study", "R.Shoulder", "r_acromion", "CLAV", "STRN", "T10"))


@pytest.mark.parametrize("name", ["wholebody.osim", "wholebody_sc.osim"])
def test_shipped_whole_body_models_stand(name):
    assert model_height(load_model(REPO / "models" / "osim" / name)) == pytest.approx(1.8006, abs=1e-3)


def test_a_model_height_in_cm_is_refused_by_scale_and_the_api(tmp_path, capsys):
    """--model-height 170 (cm) is refused by `scale` as by `calibrate` (one check, check_height), not
    taken as a 170 m model that scales by 0.01; the Python API refuses it too."""
    from osimcal.cli import main
    from tests.conftest import REPO
    wholebody = REPO / "models" / "osim" / "wholebody.osim"
    out = tmp_path / "s.osim"
    assert main(["scale", str(wholebody), "--height", "1.7", "--model-height", "170", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "model height 170 m is not plausible" in err and "looks like cm" in err
    assert not out.exists()
    with pytest.raises(ConfigError, match=r"model height 170 m is not plausible.*looks like cm"):
        uniform_scale(load_model(wholebody), 1.7, model_height_m=170.0)
