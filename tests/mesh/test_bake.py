"""Baked meshes: files scaled by the model's scale_factors, a model that points at them with
scale factors 1, missing meshes as errors (or warnings), and OpenSim/Simbody reading the files."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from osimcal.errors import ConfigError, OsimcalWarning
from osimcal.mesh.bake import bake_meshes
from osimcal.mesh.lookup import MeshNotFoundError, find_model_meshes, load_mesh, mesh_elements
from osimcal.mesh.vtp import read_vtp
from osimcal.model import load_model
from osimcal.model.write import document_bytes
from tests.mesh.models import mesh_model, mesh_xml

SCALES = {"femur_r.vtp": (1.1, 0.9, 1.3), "tibia_r.vtp": (2.0, 2.0, 2.0), "pelvis.vtp": (0.5, 1.5, 1.0)}


@pytest.fixture
def scaled_model(tmp_path, shared):
    """A model whose meshes (on a body, an offset frame, the ground; one mirrored) are in
    ../shared/data/Geometry, found through a search path."""
    geometry = shared("Geometry")
    b1 = mesh_xml("femur", "femur_r.vtp", SCALES["femur_r.vtp"]) + mesh_xml("femur_mirror", "femur_r.vtp", (-1, 1, 1))
    text = mesh_model(b1=b1, extra=mesh_xml("tibia", "tibia_r.vtp", SCALES["tibia_r.vtp"]),
                      ground=mesh_xml("floor", "pelvis.vtp", SCALES["pelvis.vtp"]))
    path = tmp_path / "src" / "model.osim"
    path.parent.mkdir()
    path.write_text(text)
    return load_model(path), geometry


def _bounds_scaled(bounds, scale):
    corners = bounds * np.asarray(scale)
    return np.array([corners.min(0), corners.max(0)])


@pytest.mark.parametrize("fmt", ["vtp", "stl", "obj"])
def test_baked_meshes_have_the_scaled_bounds(scaled_model, tmp_path, fmt):
    model, geometry = scaled_model
    out = tmp_path / "out"
    baked = bake_meshes(model, out / "Geometry", fmt, [geometry], model_path=out / "baked.osim")
    assert baked.path == out / "baked.osim"
    elements = mesh_elements(baked.document)
    assert len(elements) == 4
    seen = set()
    for frame, el, mesh_file in elements:
        assert el.findtext("scale_factors").split() == ["1", "1", "1"]
        assert mesh_file.startswith("Geometry/") and mesh_file.endswith(f".{fmt}")
        source = el.get("name")
        original = {"femur": "femur_r.vtp", "femur_mirror": "femur_r.vtp", "tibia": "tibia_r.vtp", "floor": "pelvis.vtp"}[source]
        scale = (-1, 1, 1) if source == "femur_mirror" else SCALES[original]
        new = load_mesh(out / mesh_file)
        want = _bounds_scaled(read_vtp(geometry / original).bounds, scale)
        np.testing.assert_allclose(new.bounds, want, rtol=1e-6 if fmt != "vtp" else 1e-12, atol=1e-9)
        seen.add(mesh_file)
    assert len(seen) == 4  # the mirrored femur got its own file
    # the mirrored copy keeps outward normals: its faces are flipped
    mirror = load_mesh(out / next(m for _, e, m in elements if e.get("name") == "femur_mirror"))
    original = read_vtp(geometry / "femur_r.vtp")
    assert np.sign(mirror.volume) == np.sign(original.volume)
    # the baked model finds its meshes next to itself, with no search path
    assert all(p is not None for p in find_model_meshes(baked).values())
    assert all(np.array_equal(m.scale_factors, [1, 1, 1]) for b in baked.bodies for m in b.meshes)


def test_baked_vtp_keeps_polygons_and_is_ascii(scaled_model, tmp_path):
    model, geometry = scaled_model
    baked = bake_meshes(model, tmp_path / "g", "vtp", [geometry])
    femur = next(m for _, e, m in mesh_elements(baked.document) if e.get("name") == "femur")
    text = (tmp_path / "g" / femur).read_text()
    assert 'format="ascii"' in text and 'format="binary"' not in text
    assert len(read_vtp(tmp_path / "g" / femur).faces) == len(read_vtp(geometry / "femur_r.vtp").faces)


def test_simbody_reads_the_baked_files(scaled_model, tmp_path, osim):
    """OpenSim draws meshes with Simbody's reader, which only accepts ASCII .vtp."""
    model, geometry = scaled_model
    for fmt in ("vtp", "stl", "obj"):
        baked = bake_meshes(model, tmp_path / fmt, fmt, [geometry])
        for _, _, mesh_file in mesh_elements(baked.document):
            mesh = osim.PolygonalMesh()
            mesh.loadFile(str(tmp_path / fmt / mesh_file))
            ours = load_mesh(tmp_path / fmt / mesh_file)
            if fmt == "vtp":  # Simbody keeps polygons; we count triangles
                assert mesh.getNumVertices() == len(ours.vertices)
            else:
                assert mesh.getNumFaces() == len(ours.faces)


def test_baked_subject_model_loads_in_opensim(tmp_path, shared, osim):
    model = load_model(shared("gait2392", "OutputReference", "subject01_simbody.osim"))
    out = tmp_path / "subject01_baked.osim"
    baked = bake_meshes(model, tmp_path / "Geometry", "vtp", [shared("Geometry")], model_path=out)
    out.write_bytes(document_bytes(baked))
    femur = next(m for m in model.bodies[model.body_index("femur_r")].meshes)
    new = next(m for m in baked.bodies[baked.body_index("femur_r")].meshes)
    np.testing.assert_allclose(load_mesh(tmp_path / new.mesh_file).bounds,
                               read_vtp(shared("Geometry", femur.mesh_file)).bounds * femur.scale_factors, rtol=1e-12)
    opensim_model = osim.Model(str(out))
    opensim_model.initSystem()
    assert opensim_model.getBodySet().getSize() == len(model.bodies)


def test_missing_meshes_fail_or_are_dropped(scaled_model, tmp_path):
    model, geometry = scaled_model
    text = model.path.read_text().replace("tibia_r.vtp", "no_such_mesh.vtp")
    model.path.write_text(text)
    model = load_model(model.path)
    with pytest.raises(MeshNotFoundError, match="no_such_mesh.vtp"):
        bake_meshes(model, tmp_path / "a", "stl", [geometry])
    with pytest.warns(OsimcalWarning, match="no_such_mesh.vtp.*left out"):
        baked = bake_meshes(model, tmp_path / "b", "stl", [geometry], allow_missing=True)
    names = [e.get("name") for _, e, _ in mesh_elements(baked.document)]
    assert "tibia" not in names and "femur" in names
    with pytest.raises(ConfigError, match="unknown mesh format 'fbx'"):
        bake_meshes(model, tmp_path / "c", "fbx", [geometry])


def test_sources_are_never_overwritten(tmp_path, shared):
    """Baking into the model's own folder: mesh 'sub/femur.vtp' of model 'm' would be written as
    femur_m.vtp, which is the source of another mesh."""
    folder = tmp_path / "model_dir"
    (folder / "sub").mkdir(parents=True)
    shutil.copy(shared("Geometry", "femur_r.vtp"), folder / "femur_m.vtp")
    shutil.copy(shared("Geometry", "tibia_r.vtp"), folder / "sub" / "femur.vtp")
    meshes = mesh_xml("a", "femur_m.vtp", (2, 2, 2)) + mesh_xml("b", "sub/femur.vtp", (2, 2, 2))
    (folder / "model.osim").write_text(mesh_model(b1=meshes).replace('name="test_PinJoint"', 'name="m"'))
    before = (folder / "femur_m.vtp").read_bytes()
    with pytest.raises(ConfigError, match="overwrite the input"):
        bake_meshes(load_model(folder / "model.osim"), folder, "vtp")
    assert (folder / "femur_m.vtp").read_bytes() == before
