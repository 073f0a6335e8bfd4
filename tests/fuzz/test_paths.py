"""Path traversal: a model's mesh names and a setup's output names cannot make osimcal read or
write outside the mesh search folders and the output folder; one output is never named twice."""

from __future__ import annotations

import os
import re
import shutil

import pytest

from osimcal.atomic import contained, distinct_outputs, is_inside
from osimcal.calibration.calibrate import CalibrationOptions
from osimcal.calibration.output import write_calibration
from osimcal.calibration.run import calibrate
from osimcal.errors import ConfigError
from osimcal.mesh.lookup import copy_model_meshes, find_mesh
from osimcal.model import load_model
from osimcal.scaling import run_scale_setup


def _snapshot(root, skip=None):
    """{relative path: (size, mtime_ns)} of every file under root, except under `skip`."""
    out = {}
    for folder, _, files in os.walk(root):
        if skip is not None and is_inside(folder, skip):
            continue
        for name in files:
            path = os.path.join(folder, name)
            stat = os.stat(path)
            out[os.path.relpath(path, root)] = (stat.st_size, stat.st_mtime_ns)
    return out


@pytest.fixture
def hostile_arm26(shared, tmp_path):
    """arm26 two folders down, its first meshes renamed to reach files outside its folders."""
    home = tmp_path / "lab" / "model"
    home.mkdir(parents=True)
    (tmp_path / "victim.vtp").write_bytes(b"not yours")
    (tmp_path / "lab" / "secret.txt").write_text("secret")
    text = shared("arm26", "arm26.osim").read_text()
    for name, hostile in (("ground_ribs.vtp", "../../victim.vtp"), ("ground_spine.vtp", "../secret.txt"),
                          ("ground_skull.vtp", str(tmp_path / "lab" / "secret.txt"))):
        text = text.replace(f"<mesh_file>{name}</mesh_file>", f"<mesh_file>{hostile}</mesh_file>")
    (home / "arm26.osim").write_text(text)
    (home / "Geometry").mkdir()
    (home / "Geometry" / "ground_jaw.vtp").write_bytes(shared("Geometry", "ground_jaw.vtp").read_bytes())
    shutil.copy(shared("arm26", "arm26_elbow_flex.trc"), home)
    return home


def test_mesh_names_stay_inside_their_folders(hostile_arm26, tmp_path):
    model = load_model(hostile_arm26 / "arm26.osim")
    assert find_mesh("../../victim.vtp", model.path) is None
    assert find_mesh("../secret.txt", model.path) is None
    assert find_mesh(str(tmp_path / "lab" / "secret.txt"), model.path) is None
    assert find_mesh("ground_jaw.vtp", model.path) == hostile_arm26 / "Geometry" / "ground_jaw.vtp"
    out = hostile_arm26 / "out"
    before = _snapshot(tmp_path)
    with pytest.warns(UserWarning, match=r"outside the mesh folders, not read nor copied: \.\./\.\./victim\.vtp"):
        copies = copy_model_meshes(model, out)
    assert copies == [out / "Geometry" / "ground_jaw.vtp"]
    assert _snapshot(tmp_path, skip=out) == before  # nothing written anywhere else
    assert (tmp_path / "victim.vtp").read_bytes() == b"not yours"


def test_calibrate_writes_only_inside_its_output_folder(hostile_arm26, tmp_path):
    before = _snapshot(tmp_path)
    with pytest.warns(UserWarning, match="outside the mesh folders"):
        result = calibrate(hostile_arm26 / "arm26.osim", [hostile_arm26 / "arm26_elbow_flex.trc"],
                           options=CalibrationOptions(frames=8, polish_frames=10))
        out = hostile_arm26 / "out"
        written = write_calibration(result, out)
    assert all(is_inside(p, out) for p in written)
    assert _snapshot(tmp_path, skip=out) == before
    assert sorted(p.name for p in (out / "Geometry").iterdir()) == ["ground_jaw.vtp"]


@pytest.fixture
def scale_setup(shared, tmp_path):
    """gait2392's Scale setup copied with its inputs, its output model named `../../escaped.osim`."""
    folder = tmp_path / "a" / "b" / "setup"
    folder.mkdir(parents=True)
    for name in ("gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml", "subject01_static.trc", "subject01_Setup_Scale.xml"):
        shutil.copy(shared("gait2392", name), folder)
    setup = folder / "subject01_Setup_Scale.xml"
    text = setup.read_text()
    text, n = re.subn(r"<output_model_file>\s*subject01_scaledOnly.osim\s*</output_model_file>",
                      "<output_model_file>../../escaped.osim</output_model_file>", text)
    assert n == 1
    setup.write_text(text)
    return setup


@pytest.mark.parametrize("use_output_dir", [False, True])
def test_setup_output_names_cannot_leave_the_folder(scale_setup, tmp_path, use_output_dir):
    out = tmp_path / "a" / "b" / "setup" / "out" if use_output_dir else None
    before = _snapshot(tmp_path)
    with pytest.raises(ConfigError, match=r"escaped\.osim lies outside .*outputs are written only inside") as info:
        run_scale_setup(scale_setup, output_dir=out)
    assert str(scale_setup) in str(info.value)
    assert _snapshot(tmp_path) == before  # refused before anything was written


def test_helpers(tmp_path):
    assert is_inside(tmp_path / "a" / "b", tmp_path) and not is_inside(tmp_path / "a" / ".." / "..", tmp_path)
    assert not is_inside(str(tmp_path) + "x", tmp_path)
    with pytest.raises(ConfigError, match="lies outside"):
        contained(tmp_path / ".." / "x", [tmp_path], "test")
    distinct_outputs({"-o": tmp_path / "x.mot", "--errors": tmp_path / "y.sto"})
    with pytest.raises(ConfigError, match="-o and --errors name the same file"):
        distinct_outputs({"-o": tmp_path / "x.mot", "--errors": tmp_path / "." / "x.mot"})


def test_ik_setup_outputs_stay_in_the_setups_folders(shared, tmp_path, capsys):
    from osimcal import cli

    folder = tmp_path / "a" / "b"
    folder.mkdir(parents=True)
    for name in ("arm26.osim", "arm26_elbow_flex.trc"):
        (folder / name).symlink_to(shared("arm26", name))
    text = shared("arm26", "arm26_Setup_InverseKinematics.xml").read_text()
    setup = folder / "setup.xml"
    setup.write_text(re.sub(r"<output_motion_file>[^<]*</output_motion_file>",
                            "<output_motion_file>../../escaped.mot</output_motion_file>", text))
    before = _snapshot(tmp_path)
    assert cli.main(["-q", "ik", "--setup", str(setup)]) == 2
    err = capsys.readouterr().err
    assert "escaped.mot lies outside the setup's folder" in err and "-o FILE overrides <output_motion_file>" in err, err
    assert f"the setup's folder {folder.resolve()}: " in err and "results_directory> " not in err, err  # once "outside . or ."
    assert _snapshot(tmp_path) == before
    assert cli.main(["-q", "ik", "--setup", str(setup), "-o", str(folder / "here.mot")]) == 0  # -o decides
    assert (folder / "here.mot").is_file() and not (tmp_path / "escaped.mot").exists()
