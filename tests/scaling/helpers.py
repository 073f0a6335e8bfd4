"""Helpers for the scaling tests: OpenSim's own scaling as the oracle, and model comparisons."""

from __future__ import annotations

import numpy as np

from osimcal.kinematics.forward import apply_couplers
from osimcal.scaling.paths import force_paths
from osimcal.scaling.rules import PATH_LENGTH_PROPERTIES
from osimcal.scaling.wrapping import wrap_objects
from tests.builders import OpenSimOracle, random_poses

CASES = {
    "gait2392": ("gait2392", "gait2392_simbody.osim", "gait2392_Scale_MarkerSet.xml"),
    "arm26": ("arm26", "arm26.osim", None),
    "leg39": ("leg39", "leg39.osim", None),
}


def case_paths(shared, case):
    """(model path, marker-set path or None) of a shared case."""
    folder, model, markers = CASES[case]
    return shared(folder, model), (shared(folder, markers) if markers else None)


def random_factors(model, seed: int, low: float = 0.8, high: float = 1.25) -> dict:
    """Random non-uniform factors per body; uniform for bodies OpenSim requires so (parents of
    joints whose translational coordinate a CoordinateCouplerConstraint drives)."""
    rng = np.random.default_rng(seed)
    factors = {b.name: rng.uniform(low, high, 3) for b in model.bodies}
    for c in model.couplers:
        coordinate = model.coordinates[c.dependent]
        joint = model.joints[model.joint_names.index(coordinate.joint)]
        if coordinate.motion_type == "translational" and joint.parent >= 0:
            name = model.bodies[joint.parent].name
            factors[name] = np.full(3, factors[name][0])
    return factors


def opensim_scale(osim, model_path, marker_set, factors: dict, out_path, *, preserve=False, mass=-1.0):
    """Scale with OpenSim's own Model.scale (a ScaleSet of `factors`) and print the result."""
    model = osim.Model(str(model_path))
    if marker_set is not None:
        model.updateMarkerSet(osim.MarkerSet(str(marker_set)))
    state = model.initSystem()
    scale_set = osim.ScaleSet()
    for name, s in factors.items():
        scale = osim.Scale()
        scale.setSegmentName(name)
        scale.setScaleFactors(osim.Vec3(*[float(v) for v in np.broadcast_to(s, (3,))]))
        scale.setApply(True)
        scale_set.cloneAndAppend(scale)
    model.scale(state, scale_set, preserve, float(mass))
    model.printToXML(str(out_path))
    return out_path


def path_properties(model) -> dict:
    """{(force name, property): value} of the path-length-scaled properties of a model."""
    out = {}
    for fp in force_paths(model):
        for prop in PATH_LENGTH_PROPERTIES:
            node = fp.element.find(prop)
            if node is not None and (node.text or "").strip():
                out[(fp.name, prop)] = float(node.text)
    return out


def compare(ours, theirs, n_poses: int = 8, seed: int = 0) -> dict:
    """Max differences of two models with the same topology: marker positions and body poses (m,
    our FK on both, random poses), relative masses, inertias and path properties."""
    q = random_poses(ours, n_poses, seed)
    order = [theirs.coordinate_index(n) for n in ours.coordinate_names]
    q_theirs = np.zeros((n_poses, len(theirs.coordinates)))
    q_theirs[:, order] = q
    out = {"bodies": float(np.abs(ours.body_transforms(q) - theirs.body_transforms(q_theirs)).max())}
    if ours.markers:
        k = [theirs.marker_index(n) for n in ours.marker_names]
        out["markers"] = float(np.abs(ours.marker_positions(q) - theirs.marker_positions(q_theirs)[:, k]).max())
    b = {x.name: x for x in theirs.bodies}
    rel = lambda a, r: float(np.max(np.abs(np.asarray(a) - r)) / max(np.max(np.abs(r)), 1e-300))  # noqa: E731
    out["mass"] = max([rel(x.mass, b[x.name].mass) for x in ours.bodies if b[x.name].mass > 0] or [0.0])
    out["inertia"] = max([rel(x.inertia, b[x.name].inertia) for x in ours.bodies if np.any(b[x.name].inertia)] or [0.0])
    out["mass_center"] = max(float(np.abs(x.mass_center - b[x.name].mass_center).max()) for x in ours.bodies)
    meshes = [(m.mesh_file, m.scale_factors) for x in ours.bodies for m in x.meshes]
    theirs_meshes = [(m.mesh_file, m.scale_factors) for x in theirs.bodies for m in x.meshes]
    assert [m for m, _ in meshes] == [m for m, _ in theirs_meshes]
    out["meshes"] = max([float(np.abs(a - b).max()) for (_, a), (_, b) in zip(meshes, theirs_meshes)] or [0.0])
    ow, tw = wrap_objects(ours), wrap_objects(theirs)
    assert ow.keys() == tw.keys()
    out["wrap_objects"] = max([max(float(np.abs(np.asarray(v) - tw[k].size[n]).max()) for n, v in w.size.items())
                               for k, w in ow.items()] + [float(np.abs(w.X_B_W - tw[k].X_B_W).max()) for k, w in ow.items()] or [0.0])
    ours_p, theirs_p = path_properties(ours), path_properties(theirs)
    assert ours_p.keys() == theirs_p.keys()
    out["muscles"] = max([abs(v / theirs_p[k] - 1.0) for k, v in ours_p.items() if theirs_p[k] != 0] or [0.0])
    return out


def opensim_fk_error(osim, path, model, n_poses: int = 5, seed: int = 1, marker_set=None) -> float:
    """Max |OpenSim FK - our FK| (m) of body origins and markers of the model file at `path`."""
    oracle = OpenSimOracle(osim, path, marker_set)
    q = apply_couplers(model, random_poses(model, n_poses, seed))
    bodies = model.body_names
    worst = 0.0
    for row in q:
        oracle.pose(dict(zip(model.coordinate_names, row)))
        X = oracle.body_poses(bodies)
        worst = max(worst, float(np.abs(X[:, :3, 3] - model.body_transforms(row[None])[0][:, :3, 3]).max()))
        if model.markers:
            x = oracle.marker_positions(model.marker_names)
            worst = max(worst, float(np.abs(x - model.marker_positions(row[None])[0]).max()))
    return worst


def _free_point_joint(name: str) -> str:
    """A CustomJoint ground -> body `name` with three translations (coordinates name_tx, _ty, _tz)."""
    axes = ["rotation1", "rotation2", "rotation3", "translation1", "translation2", "translation3"]
    coords = "".join(f'<Coordinate name="{name}_{a}"><default_value>0</default_value><range>-10 10</range></Coordinate>' for a in "xyz")
    spatial = ""
    for k, axis_name in enumerate(axes):
        axis = " ".join("1" if j == k % 3 else "0" for j in range(3))
        if k < 3:
            spatial += f'<TransformAxis name="{axis_name}"><coordinates></coordinates><axis>{axis}</axis><Constant name="function"><value>0</value></Constant></TransformAxis>'
        else:
            spatial += (f'<TransformAxis name="{axis_name}"><coordinates>{name}_{"xyz"[k - 3]}</coordinates><axis>{axis}</axis>'
                        '<LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction></TransformAxis>')
    return (f'<CustomJoint name="j_{name}"><socket_parent_frame>/ground</socket_parent_frame><socket_child_frame>/bodyset/{name}</socket_child_frame>'
            f'<coordinates>{coords}</coordinates><SpatialTransform>{spatial}</SpatialTransform></CustomJoint>')


def wrap_model(wrap_objects: str, path_wraps) -> str:
    """An .osim (text): a PathSpring from a point on body `a` to one on body `b` (each free to
    translate from the ground origin), over `path_wraps` [(wrap object name, method)] of the
    ground's `wrap_objects` (XML)."""
    bodies = "".join(f'<Body name="{n}"><mass>1</mass><mass_center>0 0 0</mass_center><inertia>1 1 1 0 0 0</inertia></Body>' for n in "ab")
    wraps = "".join(f'<PathWrap name="pw{k}"><wrap_object>{w}</wrap_object><method>{m}</method><range>-1 -1</range></PathWrap>'
                    for k, (w, m) in enumerate(path_wraps))
    points = "".join(f'<PathPoint name="p{n}"><socket_parent_frame>/bodyset/{n}</socket_parent_frame><location>0 0 0</location></PathPoint>' for n in "ab")
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><Model name="wraps">
<Ground name="ground"><WrapObjectSet name="wrapobjectset"><objects>{wrap_objects}</objects></WrapObjectSet></Ground>
<gravity>0 -9.80665 0</gravity><length_units>meters</length_units><force_units>N</force_units>
<BodySet name="bodyset"><objects>{bodies}</objects></BodySet>
<JointSet name="jointset"><objects>{_free_point_joint("a")}{_free_point_joint("b")}</objects></JointSet>
<ForceSet name="forceset"><objects><PathSpring name="spring"><GeometryPath name="path"><PathPointSet><objects>{points}</objects></PathPointSet>
<PathWrapSet><objects>{wraps}</objects></PathWrapSet></GeometryPath><resting_length>1</resting_length><stiffness>1</stiffness>
<dissipation>0</dissipation></PathSpring></objects></ForceSet>
</Model></OpenSimDocument>
"""


def opensim_path_lengths(osim, path, force: str, model, q) -> np.ndarray:
    """OpenSim's GeometryPath length of force `force` at each coordinate row of q (N, n)."""
    om = osim.Model(str(path))
    state = om.initSystem()
    owner = om.getForceSet().get(force)
    for cast in (osim.PathActuator, osim.PathSpring, osim.Ligament):
        typed = cast.safeDownCast(owner)
        if typed is not None:
            gp = typed.getGeometryPath()
            break
    coords = om.getCoordinateSet()
    out = []
    for row in q:
        for i in range(coords.getSize()):
            c = coords.get(i)
            c.setValue(state, float(row[model.coordinate_index(c.getName())]), False)
        om.realizePosition(state)
        out.append(gp.getLength(state))
    return np.array(out)
