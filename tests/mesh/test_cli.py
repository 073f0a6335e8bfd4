"""`osimcal convert MODEL.osim -o OUT.glb|OUT.osim`: the model branch of the convert command, and
the trial branch still working beside it."""

from __future__ import annotations

import json
import struct

import pytest

from osimcal.cli import main
from osimcal.model import load_model
from tests.mesh.legacy import rich_legacy_model


@pytest.fixture
def gait_args(shared):
    folder = shared("gait2392")
    return [str(folder / "gait2392_simbody.osim"), "--marker-set", str(folder / "gait2392_Scale_MarkerSet.xml"),
            "--motion", str(folder / "OutputReference" / "subject01_walk1_ik.mot")]


def _gltf(path):
    data = path.read_bytes()
    return json.loads(data[20:20 + struct.unpack_from("<I", data, 12)[0]])


def test_posed_and_animated_scenes(tmp_path, shared, gait_args, capsys):
    import trimesh

    trial = str(shared("gait2392", "subject01_walk1.trc"))
    geometry = str(shared("Geometry"))
    out = tmp_path / "pose.glb"
    assert main(["convert", *gait_args, "--frame", "40", "--markers", trial, "--geometry", geometry, "-o", str(out)]) == 0
    scene = trimesh.load(out)
    assert {"pelvis", "femur_r", "torso", "marker/R.ASIS", "measured/R.ASIS"} <= set(scene.graph.nodes)
    assert "animations" not in _gltf(out)
    out = tmp_path / "walk.glb"
    assert main(["convert", *gait_args, "--markers", trial, "--geometry", geometry, "-o", str(out)]) == 0
    (animation,) = _gltf(out)["animations"]
    assert len(animation["channels"]) >= 2 * 12
    assert main(["convert", *gait_args, "--frame", "999", "--geometry", geometry, "-o", str(tmp_path / "x.glb")]) == 2
    assert "--frame 999" in capsys.readouterr().err
    assert main(["convert", gait_args[0], "--frame", "3", "--geometry", geometry, "-o", str(tmp_path / "x.glb")]) == 2
    assert "--frame needs --motion" in capsys.readouterr().err
    out = tmp_path / "default.glb"  # no motion: the default pose, the trial's frame 5
    assert main(["convert", gait_args[0], "--markers", trial, "--frame", "5", "--geometry", geometry, "-o", str(out)]) == 0
    assert "measured/R.ASIS" in trimesh.load(out).graph.nodes


def test_missing_meshes_fail_unless_allowed(tmp_path, gait_args, capsys):
    out = tmp_path / "pose.glb"
    assert main(["convert", *gait_args, "--frame", "0", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "19 mesh file(s) not found" in err and "--allow-missing-meshes" in err and not out.exists()
    assert main(["convert", *gait_args, "--frame", "0", "--allow-missing-meshes", "-o", str(out)]) == 0
    assert "warning:" in capsys.readouterr().err and out.is_file()


def test_legacy_model_to_4x_and_baked(tmp_path, shared, capsys):
    old = tmp_path / "old.osim"
    old.write_text(rich_legacy_model())
    new = tmp_path / "out" / "new.osim"
    assert main(["convert", str(old), "-o", str(new)]) == 0
    assert "dropped 1 component(s): PrescribedController 'ctrl'" in capsys.readouterr().err
    model = load_model(new)
    assert model.version == 40000 and model.coordinate_names == load_model(old).coordinate_names
    baked = tmp_path / "baked" / "new.osim"
    assert main(["convert", str(old), "-o", str(baked), "--bake-meshes", "stl", "--geometry", str(shared("Geometry"))]) == 0
    files = sorted(p.name for p in (baked.parent / "Geometry").iterdir())
    assert files == ["femur_r_legacy.stl", "tibia_r_legacy.stl"]
    meshes = [m for b in load_model(baked).bodies for m in b.meshes]
    assert sorted(m.mesh_file for m in meshes) == ["Geometry/femur_r_legacy.stl", "Geometry/tibia_r_legacy.stl"]


def test_model_conversion_errors(tmp_path, shared, capsys):
    arm = str(shared("arm26", "arm26.osim"))
    assert main(["convert", arm, "-o", str(tmp_path / "arm.osim")]) == 2
    assert "already in the 4.x format" in capsys.readouterr().err
    assert main(["convert", arm, "-o", str(tmp_path / "arm.ply")]) == 2
    assert "not '.ply'" in capsys.readouterr().err
    copy = tmp_path / "copy" / "arm26.osim"
    copy.parent.mkdir()
    copy.write_bytes(shared("arm26", "arm26.osim").read_bytes())
    assert main(["convert", str(copy), "-o", str(copy), "--bake-meshes", "vtp", "--geometry", str(shared("Geometry"))]) == 2
    assert "overwrite the input" in capsys.readouterr().err
    assert sorted(p.name for p in copy.parent.iterdir()) == ["arm26.osim"]  # refused before baking


def test_trial_conversion_still_works(tmp_path, shared):
    out = tmp_path / "arm.trc"
    assert main(["convert", str(shared("arm26", "arm26_elbow_flex.trc")), "-o", str(out)]) == 0
    assert out.read_text().startswith("PathFileType")
