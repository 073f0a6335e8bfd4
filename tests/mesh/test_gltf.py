"""glTF scenes of posed models: read back with trimesh (nodes, poses, meshes, markers) and the
animation decoded from the file itself, compared with our forward kinematics."""

from __future__ import annotations

import json
import struct
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from osimcal.errors import OsimcalWarning
from osimcal.kinematics.motion import coordinates_from_motion
from osimcal.mesh.gltf import motion_animation, nearest_frame, posed_scene, write_glb
from osimcal.mesh.lookup import MeshNotFoundError
from osimcal.mesh.vtp import read_vtp
from osimcal.mocap import read_markers, read_motion
from osimcal.model import load_model
from tests.mesh.legacy import rich_legacy_model

FRAME = 40


@pytest.fixture(scope="module")
def gait(request):
    from tests.conftest import shared_path

    model = load_model(shared_path("gait2392", "gait2392_simbody.osim"), markers=shared_path("gait2392", "gait2392_Scale_MarkerSet.xml"))
    table = read_motion(shared_path("gait2392", "OutputReference", "subject01_walk1_ik.mot"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)  # the .mot also holds marker columns
        q = coordinates_from_motion(model, table)
    trial = read_markers(shared_path("gait2392", "subject01_walk1.trc"))
    return model, table, q, trial, shared_path("Geometry")


def _glb_json(path):
    data = path.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    gltf = json.loads(data[20:20 + length])
    rest = data[20 + length:]
    return gltf, rest[8:8 + struct.unpack_from("<I", rest, 0)[0]]


def _accessor(gltf, binary, index):
    acc = gltf["accessors"][index]
    view = gltf["bufferViews"][acc["bufferView"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc["type"]]
    values = np.frombuffer(binary, np.float32, acc["count"] * width, view.get("byteOffset", 0) + acc.get("byteOffset", 0))
    return values.reshape(acc["count"], width)


def test_posed_gait2392_reads_back_with_one_node_per_body_at_our_fk(gait, tmp_path):
    import trimesh

    model, table, q, trial, geometry = gait
    measured = nearest_frame(trial, table.times[FRAME])
    path = write_glb(posed_scene(model, q[FRAME], measured=measured, search_paths=[geometry]), tmp_path / "gait.glb")
    scene = trimesh.load(path)
    poses = model.body_transforms(q[FRAME][None])[0]
    nodes = list(scene.graph.nodes)
    for i, body in enumerate(model.bodies):
        assert nodes.count(body.name) == 1
        np.testing.assert_allclose(scene.graph[body.name][0], poses[i], atol=1e-12)
    assert len([n for n in nodes if "/" not in n and n not in ("world", "measured")]) == len(model.bodies)
    # model markers where our FK puts them, measured markers where the trial has them
    markers = model.marker_positions(q[FRAME][None])[0]
    for k, name in enumerate(model.marker_names):
        np.testing.assert_allclose(scene.graph[f"marker/{name}"][0][:3, 3], markers[k], atol=1e-12)
    for k, name in enumerate(measured.names):
        np.testing.assert_allclose(scene.graph[f"measured/{name}"][0][:3, 3], measured.positions[0, k], atol=1e-12)
    # a mesh: the file's vertices, scaled, in the mesh frame, at the body pose (float32 in glTF)
    femur = model.bodies[model.body_index("femur_r")]
    mesh = femur.meshes[0]
    node = f"femur_r/{mesh.name}"
    transform, geometry_name = scene.graph[node]
    world = trimesh.transform_points(scene.geometry[geometry_name].vertices, transform)
    source = read_vtp(geometry / mesh.mesh_file).vertices * mesh.scale_factors
    expected = trimesh.transform_points(source, poses[model.body_index("femur_r")] @ mesh.X_B_F)
    np.testing.assert_allclose(world, expected, atol=1e-6)
    assert len(scene.geometry) >= sum(len(b.meshes) for b in model.bodies)


def test_animation_samples_equal_our_fk(gait, tmp_path):
    model, table, q, trial, geometry = gait
    times, Q = table.times[:121], q[:121]
    scene = posed_scene(model, Q[0], search_paths=[geometry], measured=nearest_frame(trial, times[0]))
    path = write_glb(scene, tmp_path / "walk.glb", animation=motion_animation(model, times, Q, trial))
    gltf, binary = _glb_json(path)
    (animation,) = gltf["animations"]
    names = [n.get("name") for n in gltf["nodes"]]
    poses = model.body_transforms(Q)
    targets = {(names[c["target"]["node"]], c["target"]["path"]): animation["samplers"][c["sampler"]] for c in animation["channels"]}
    for i, body in enumerate(model.bodies):
        t = _accessor(gltf, binary, targets[(body.name, "translation")]["input"])[:, 0]
        np.testing.assert_allclose(t, times - times[0], atol=1e-6)
        p = _accessor(gltf, binary, targets[(body.name, "translation")]["output"])
        quat = _accessor(gltf, binary, targets[(body.name, "rotation")]["output"])
        np.testing.assert_allclose(p, poses[:, i, :3, 3], atol=1e-6)
        np.testing.assert_allclose(Rotation.from_quat(quat).as_matrix(), poses[:, i, :3, :3], atol=1e-6)
        node = gltf["nodes"][names.index(body.name)]  # the static pose (TRS) is the first frame
        assert "matrix" not in node
        np.testing.assert_allclose(node["translation"], poses[0, i, :3, 3], atol=1e-12)
        np.testing.assert_allclose(Rotation.from_quat(node["rotation"]).as_matrix(), poses[0, i, :3, :3], atol=1e-12)
    visible = _accessor(gltf, binary, targets[(f"measured/{trial.names[0]}", "scale")]["output"])
    assert visible.shape == (len(times), 3) and set(np.unique(visible)) <= {0.0, 1.0}


def test_embedded_gltf_and_missing_meshes(gait, tmp_path):
    import trimesh

    model, table, q, trial, geometry = gait
    with pytest.raises(MeshNotFoundError, match="femur_r.vtp"):
        posed_scene(model, q[0])  # meshes are in ../Geometry, not beside the model
    with pytest.warns(OsimcalWarning, match="not found.*left out"):
        bare = posed_scene(model, q[0], allow_missing=True, markers=())
    assert len(bare.geometry) == 0 and model.bodies[0].name in bare.graph.nodes
    path = write_glb(posed_scene(model, q[0], search_paths=[geometry], markers=["R.ASIS"]), tmp_path / "gait.gltf")
    assert path.read_bytes().lstrip().startswith(b"{")
    scene = trimesh.load(path)
    assert {b.name for b in model.bodies} <= set(scene.graph.nodes)
    assert [n for n in scene.graph.nodes if n.startswith("marker/")] == ["marker/R.ASIS"]


def test_array_of_measured_markers_skips_missing_rows(tmp_path, shared):
    import trimesh

    model = load_model(shared("arm26", "arm26.osim"))
    points = np.array([[0.1, 0.2, 0.3], [np.nan, np.nan, np.nan], [0.0, 1.0, 0.0]])
    scene = trimesh.load(write_glb(posed_scene(model, model.default_q, measured=points, search_paths=[shared("Geometry")]), tmp_path / "a.glb"))
    measured = sorted(n for n in scene.graph.nodes if n.startswith("measured/"))
    assert measured == ["measured/0", "measured/2"]
    np.testing.assert_allclose(scene.graph["measured/2"][0][:3, 3], points[2])


def test_legacy_model_meshes_sit_on_their_display_transform(tmp_path, shared):
    """3.x DisplayGeometry transforms (rx ry rz tx ty tz) become the mesh frame."""
    import trimesh

    path = tmp_path / "legacy.osim"
    path.write_text(rich_legacy_model())
    model = load_model(path)
    q = np.linspace(-0.3, 0.4, len(model.coordinates))
    scene = trimesh.load(write_glb(posed_scene(model, q, search_paths=[shared("Geometry")]), tmp_path / "l.glb"))
    X_B_F = np.eye(4)
    X_B_F[:3, :3] = Rotation.from_euler("XYZ", [0.1, 0.2, 0.3]).as_matrix()
    X_B_F[:3, 3] = [0.01, 0.02, 0.03]
    pose = model.body_transforms(q[None])[0][model.body_index("b1")]
    np.testing.assert_allclose(scene.graph["b1/b1_geom_1"][0], pose @ X_B_F, atol=1e-12)
    transform, name = scene.graph["b1/b1_geom_1"]
    source = read_vtp(shared("Geometry", "femur_r.vtp")).vertices * [2.2, 2.4, 2.6]
    np.testing.assert_allclose(trimesh.transform_points(scene.geometry[name].vertices, transform),
                               trimesh.transform_points(source, pose @ X_B_F), atol=1e-6)
