"""Turn the raw components read from an .osim document (either format) into a `Model`.

Both readers (4.x in `parse.py`, 3.x in `parse3x.py`) produce the same raw description: frames
by component path, joints with their axis specifications, bodies, markers and couplers. This
module resolves frames to their base bodies, orders the bodies as a tree from the ground,
decides motion types, and checks every reference, raising `OsimParseError` naming the file,
line and component when something is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import OsimParseError, UnsupportedComponentError
from ..kinematics.transforms import euler_xyz, transform
from ..validate import bad_range, duplicates
from .functions import Constant, LinearFunction
from .types import (
    COUPLED,
    GROUND,
    ROTATIONAL,
    TRANSLATIONAL,
    Body,
    Coordinate,
    Coupler,
    Frame,
    Joint,
    Marker,
    Mesh,
    Model,
    PointConstraint,
    TransformAxis,
    readonly,
)

__all__ = ["RawFrame", "RawJoint", "RawBody", "RawMarker", "RawCoupler", "RawPointConstraint", "RawModel", "assemble", "offset"]


@dataclass(eq=False)
class RawFrame:
    """A frame by component path: `parent` is None for ground and bodies (the bases)."""

    path: str
    parent: str | None
    X_parent_F: np.ndarray
    line: int | None = None
    meshes: list = field(default_factory=list)  # (name, mesh_file, scale_factors)


@dataclass(eq=False)
class RawJoint:
    """A joint as read: frames by component path, coordinates and axes as the XML gives them."""

    name: str
    type: str
    parent_frame: str
    child_frame: str
    coordinates: list  # of dict(name, default, range, clamped, locked, motion_type or None, line)
    axes: list  # of (kind, axis(3), coordinate name or None, function or None, line)
    line: int | None = None
    ellipsoid_radii: np.ndarray | None = None
    winging_origin: np.ndarray | None = None
    curve_length: float | None = None


@dataclass(eq=False)
class RawBody:
    """A body as read: mass (kg), mass centre (m) and inertia in the body frame."""

    name: str
    path: str
    mass: float
    mass_center: np.ndarray
    inertia: np.ndarray
    line: int | None = None


@dataclass(eq=False)
class RawMarker:
    """A marker as read: its frame by component path, location (m) in it, and where it was read."""

    name: str
    frame: str
    location: np.ndarray
    fixed: bool
    source: str
    line: int | None = None


@dataclass(eq=False)
class RawCoupler:
    """A CoordinateCouplerConstraint as read: q[dependent] = scale_factor * function(q[independent])."""

    name: str
    dependent: str
    independent: list
    function: object
    scale_factor: float
    line: int | None = None


@dataclass(frozen=True, eq=False)
class RawPointConstraint:
    """A PointConstraint as read: a point (m) on each of two frames that should coincide."""

    name: str
    frame_1: str
    location_1: np.ndarray
    frame_2: str
    location_2: np.ndarray
    line: int | None = None


@dataclass(eq=False)
class RawModel:
    """A whole model as read, before `assemble` orders and indexes it."""

    name: str
    path: object
    version: int
    document: object
    frames: dict  # path -> RawFrame
    bodies: list
    joints: list
    markers: list
    couplers: list
    length_units: str = "meters"
    gravity: np.ndarray | None = None
    point_constraints: list = field(default_factory=list)


def offset(translation, orientation) -> np.ndarray:
    """Transform of an offset frame: translation (3,) and body-fixed XYZ orientation (3,) rad."""
    return transform(euler_xyz(orientation), translation)


def _resolve_frames(raw: RawModel, body_index: dict) -> dict:
    """Resolve every frame to (base body index, X_B_F), detecting cycles and unknown parents."""
    resolved: dict[str, Frame] = {}

    def resolve(path: str, chain: tuple) -> Frame:
        if path in resolved:
            return resolved[path]
        frame = raw.frames[path]
        if frame.parent is None:
            result = Frame(path, body_index[path], readonly(np.eye(4)), readonly(np.zeros((3, 3))))
        else:
            if frame.parent in chain:
                raise OsimParseError(raw.path, f"offset frames form a cycle: {' -> '.join(chain + (frame.parent,))}", frame.line)
            if frame.parent not in raw.frames:
                raise OsimParseError(raw.path, f"frame '{path}' has an unknown parent frame '{frame.parent}'", frame.line)
            base = resolve(frame.parent, chain + (path,))
            scaling = base.scaling + base.X_B_F[:3, :3] * frame.X_parent_F[:3, 3]  # R diag(t): see Frame.scaling
            result = Frame(path, base.body, readonly(base.X_B_F @ frame.X_parent_F), readonly(scaling))
        resolved[path] = result
        return result

    for path in raw.frames:
        resolve(path, ())
    return resolved


def _frame(raw: RawModel, frames: dict, path: str, what: str, line) -> Frame:
    if path not in frames:
        raise OsimParseError(raw.path, f"{what} refers to an unknown frame '{path}'", line)
    return frames[path]


def _motion_type(coordinate: str, axes: list) -> str:
    """OpenSim 4.6's rule for a CustomJoint (``CustomJoint::constructCoordinates``), axes in order
    rotation1..3, translation1..3: an axis that moves by the coordinate through a LinearFunction of
    slope exactly +1 or -1 makes it rotational or translational (the last such axis wins); any other
    axis it drives makes it coupled unless a pure axis already typed it. (A coordinate no axis uses
    is undefined in OpenSim; it is coupled here: neither converts to degrees.)"""
    motion = None
    for kind, _axis, name, function, _line in axes:
        if name != coordinate:
            continue
        if isinstance(function, LinearFunction) and function.slope in (1.0, -1.0):
            motion = ROTATIONAL if kind == "rotation" else TRANSLATIONAL
        elif motion is None:
            motion = COUPLED
    return motion or COUPLED


def _check_collinear(raw: RawModel, joint: RawJoint, axes: list) -> None:
    for kind in ("rotation", "translation"):
        vectors = [a for k, a, *_ in axes if k == kind]
        for i in range(len(vectors)):
            for j in range(i + 1, len(vectors)):
                if np.linalg.norm(np.cross(vectors[i], vectors[j])) < 1e-12:
                    raise OsimParseError(raw.path, f"CustomJoint '{joint.name}' has collinear {kind} axes", joint.line)


CLAMP_TOLERANCE = float(np.sqrt(np.finfo(float).eps))
"""SimTK::SqrtEps: how far OpenSim lets a clamped coordinate's default lie outside its range."""


def _clamped_default(c: dict) -> str | None:
    """Why a clamped coordinate's default value lies outside its range (OpenSim 4.6 refuses the model:
    'Default coordinate value is greater than range maximum'), or None."""
    lo, hi, value = float(c["range"][0]), float(c["range"][1]), float(c["default"])
    if c["clamped"] and not lo - CLAMP_TOLERANCE < value < hi + CLAMP_TOLERANCE:
        return (f"default_value {value:g} lies outside its clamped range [{lo:g}, {hi:g}] (OpenSim refuses the "
                "model): move the default inside the range or unclamp the coordinate")
    return None


def _build_joint(raw: RawModel, rj: RawJoint, frames: dict, coord_index: dict, coordinates: list):
    """Joint record (with parent/child as frame base bodies) and its coordinates."""
    parent = _frame(raw, frames, rj.parent_frame, f"joint '{rj.name}' parent", rj.line)
    child = _frame(raw, frames, rj.child_frame, f"joint '{rj.name}' child", rj.line)
    if child.body == GROUND:
        raise UnsupportedComponentError(raw.path, f"joint '{rj.name}' has the ground as its child (reversed joints are not supported)", rj.line)
    names = [c["name"] for c in rj.coordinates]
    axes = []
    for kind, axis, cname, function, line in rj.axes:
        norm = np.linalg.norm(axis)
        if norm == 0:
            raise OsimParseError(raw.path, f"joint '{rj.name}' has a zero {kind} axis", line)
        if cname is not None and cname not in names:
            raise OsimParseError(raw.path, f"joint '{rj.name}' {kind} axis uses coordinate '{cname}', which the joint does not define", line)
        if function is None:
            function = LinearFunction(1.0, 0.0) if cname is not None else Constant(0.0)
        axes.append((kind, np.asarray(axis, dtype=float) / norm, cname, function, line))
    if rj.type == "CustomJoint":
        _check_collinear(raw, rj, axes)
    indices = []
    for c in rj.coordinates:
        if c["name"] in coord_index:
            raise OsimParseError(raw.path, f"coordinate '{c['name']}' is defined twice", c["line"])
        problem = bad_range(float(c["range"][0]), float(c["range"][1])) or _clamped_default(c)
        if problem:
            raise OsimParseError(raw.path, f"coordinate '{c['name']}': {problem}", c["line"])
        motion = c["motion_type"] or _motion_type(c["name"], axes)
        coord_index[c["name"]] = len(coordinates)
        indices.append(len(coordinates))
        coordinates.append(
            Coordinate(c["name"], rj.name, float(c["default"]), (float(c["range"][0]), float(c["range"][1])), c["clamped"], c["locked"], motion, c["line"])
        )
    records = tuple(TransformAxis(k, readonly(a), -1 if n is None else coord_index[n], f) for k, a, n, f, _ in axes)
    joint = Joint(
        name=rj.name,
        type=rj.type,
        parent=parent.body,
        child=child.body,
        X_P_F=parent.X_B_F,
        X_B_M=child.X_B_F,
        axes=records,
        coordinates=tuple(indices),
        parent_frame=rj.parent_frame,
        child_frame=rj.child_frame,
        ellipsoid_radii=None if rj.ellipsoid_radii is None else readonly(rj.ellipsoid_radii),
        winging_origin=None if rj.winging_origin is None else readonly(rj.winging_origin),
        curve_length=rj.curve_length,
        line=rj.line,
    )
    return joint


def _tree_order(raw: RawModel, joints_by_child: dict, parents: dict) -> list[int]:
    """Raw body indices ordered from the ground outwards; errors for orphans and loops."""
    order, placed = [], {GROUND}
    remaining = list(range(len(raw.bodies)))
    while remaining:
        progress = [b for b in remaining if parents[b] in placed]
        if not progress:
            names = ", ".join(raw.bodies[b].name for b in remaining)
            raise OsimParseError(raw.path, f"bodies not connected to the ground (a cycle in the joint tree?): {names}")
        for b in progress:
            order.append(b)
            placed.add(b)
            remaining.remove(b)
    return order


def _order_couplers(raw: RawModel, couplers: list) -> tuple:
    """Couplers ordered so that a dependent coordinate is computed before it is used."""
    ordered, known = [], set()
    dependents = {c.dependent for c in couplers}
    pending = list(couplers)
    while pending:
        ready = [c for c in pending if c.independent not in dependents or c.independent in known]
        if not ready:
            raise OsimParseError(raw.path, "coordinate coupler constraints form a cycle: " + ", ".join(c.name for c in pending))
        for c in ready:
            ordered.append(c)
            known.add(c.dependent)
            pending.remove(c)
    return tuple(ordered)


def _check_plausible(raw: RawModel) -> None:
    """Unique body and joint names, body masses >= 0 (osimcal.validate's rules)."""
    for kind, items in (("body", raw.bodies), ("joint", raw.joints)):
        dups = duplicates(item.name for item in items)
        if dups:
            line = next(item.line for item in items[::-1] if item.name == dups[0])
            raise OsimParseError(raw.path, f"{kind} name '{dups[0]}' is used twice: {kind} names must be unique", line)
    for b in raw.bodies:
        if not b.mass >= 0:
            raise OsimParseError(raw.path, f"body '{b.name}' has a negative mass ({b.mass:g} kg)", b.line)


def assemble(raw: RawModel) -> Model:
    """Build the immutable `Model` from a raw description (see module docstring)."""
    _check_plausible(raw)
    raw_index = {b.path: i for i, b in enumerate(raw.bodies)}
    # First pass: frame bases with raw body indices, to order the tree.
    base_index = {"/ground": GROUND, **raw_index}
    frames_raw = _resolve_frames(raw, base_index)
    parents, joints_by_child = {}, {}
    for rj in raw.joints:
        child = _frame(raw, frames_raw, rj.child_frame, f"joint '{rj.name}' child", rj.line).body
        parent = _frame(raw, frames_raw, rj.parent_frame, f"joint '{rj.name}' parent", rj.line).body
        if child == GROUND:
            raise UnsupportedComponentError(raw.path, f"joint '{rj.name}' has the ground as its child (reversed joints are not supported)", rj.line)
        if child in joints_by_child:
            raise OsimParseError(raw.path, f"body '{raw.bodies[child].name}' is the child of two joints ('{joints_by_child[child].name}', '{rj.name}'): closed loops are not supported", rj.line)
        joints_by_child[child] = rj
        parents[child] = parent
    for i, b in enumerate(raw.bodies):
        if i not in parents:
            raise OsimParseError(raw.path, f"body '{b.name}' is not the child of any joint", b.line)
    order = _tree_order(raw, joints_by_child, parents)
    new_index = {raw.bodies[old].path: new for new, old in enumerate(order)}
    frames = _resolve_frames(raw, {"/ground": GROUND, **new_index})

    coord_index, coordinates, joints = {}, [], []
    joint_of_body = {}
    # Coordinates follow the joint-set order (as OpenSim lists them); joints are stored in tree order.
    built = {}
    for rj in raw.joints:
        built[rj.name] = _build_joint(raw, rj, frames, coord_index, coordinates)
    for new, old in enumerate(order):
        joint = built[joints_by_child[old].name]
        joint_of_body[new] = len(joints)
        joints.append(joint)

    bodies = []
    for new, old in enumerate(order):
        rb = raw.bodies[old]
        meshes = []
        for frame_path, rf in raw.frames.items():
            f = frames[frame_path]
            if f.body == new:
                for name, mesh_file, scale in rf.meshes:
                    meshes.append(Mesh(name, mesh_file, readonly(scale), frame_path, f.X_B_F))
        bodies.append(Body(rb.name, rb.mass, readonly(rb.mass_center), readonly(rb.inertia), joints[joint_of_body[new]].parent, joint_of_body[new], tuple(meshes), rb.line))

    markers, seen = [], set()
    for rm in raw.markers:
        if rm.name in seen:
            raise OsimParseError(rm.source, f"marker '{rm.name}' is defined twice", rm.line)
        seen.add(rm.name)
        if rm.frame not in frames:
            raise OsimParseError(rm.source, f"marker '{rm.name}' is attached to an unknown frame '{rm.frame}'", rm.line)
        f = frames[rm.frame]
        in_body = f.X_B_F[:3, :3] @ rm.location + f.X_B_F[:3, 3]
        markers.append(Marker(rm.name, rm.frame, f.body, readonly(rm.location), readonly(in_body), rm.fixed, rm.line))

    couplers = []
    for rc in raw.couplers:
        for cname in [rc.dependent] + list(rc.independent):
            if cname not in coord_index:
                raise OsimParseError(raw.path, f"CoordinateCouplerConstraint '{rc.name}' names an undefined coordinate '{cname}'", rc.line)
        if len(rc.independent) != 1:
            raise UnsupportedComponentError(raw.path, f"CoordinateCouplerConstraint '{rc.name}' has {len(rc.independent)} independent coordinates; only one is supported", rc.line)
        couplers.append(Coupler(rc.name, coord_index[rc.dependent], coord_index[rc.independent[0]], rc.function, rc.scale_factor))

    points = []
    for rp in raw.point_constraints:
        ends = []
        for frame, location in ((rp.frame_1, rp.location_1), (rp.frame_2, rp.location_2)):
            if frame not in frames:
                raise OsimParseError(raw.path, f"PointConstraint '{rp.name}' names an unknown frame '{frame}'", rp.line)
            f = frames[frame]
            ends += [f.body, readonly(f.X_B_F[:3, :3] @ location + f.X_B_F[:3, 3])]
        points.append(PointConstraint(rp.name, *ends))

    return Model(
        name=raw.name,
        path=raw.path,
        version=raw.version,
        document=raw.document,
        bodies=tuple(bodies),
        joints=tuple(joints),
        coordinates=tuple(coordinates),
        markers=tuple(markers),
        couplers=_order_couplers(raw, couplers),
        frames=frames,
        length_units=raw.length_units,
        gravity=raw.gravity,
        point_constraints=tuple(points),
    )
