"""Read OpenSim 3.x model documents (Version 20302, 20303, 30000) into the raw description.

In 3.x, joints are nested in their child bodies (``<Body><Joint><CustomJoint>``), the parent
is named by ``<parent_body>``, the offsets are ``location_in_parent``/``orientation_in_parent``
(parent side) and ``location``/``orientation`` (child side), coordinates carry an explicit
``motion_type``, markers name their ``<body>``, and the ground is a body named "ground".
"""

from __future__ import annotations

import numpy as np

from ..errors import OsimParseError, UnsupportedComponentError
from .assemble import RawBody, RawFrame, RawJoint, RawMarker, RawModel, offset
from .joints import JOINT_TYPES, standard_joint
from .types import DEFAULT_RANGE
from .xmlutil import bool_of, child, describe, elements, float_of, floats_of, text_of

__all__ = ["read"]

_MOTION = {"rotational": "rotational", "translational": "translational", "coupled": "coupled"}


def _body_path(name: str) -> str:
    return "/ground" if name == "ground" else f"/bodyset/{name}"


def _inertia(b, path) -> np.ndarray:
    if child(b, "inertia") is not None:
        return floats_of(b, "inertia", 6, None, path)
    tags = ("inertia_xx", "inertia_yy", "inertia_zz", "inertia_xy", "inertia_xz", "inertia_yz")
    return np.array([float_of(b, t, 0.0, path) for t in tags])


def _meshes(b, path) -> list:
    """Display meshes of a 3.x body (VisibleObject GeometrySet or geometry_files)."""
    out = []
    visible = child(b, "VisibleObject")
    if visible is None:
        return out
    scale = floats_of(visible, "scale_factors", 3, [1, 1, 1], path)
    for g in elements(child(child(visible, "GeometrySet"), "objects")):
        if g.tag == "DisplayGeometry":
            gscale = floats_of(g, "scale_factors", 3, [1, 1, 1], path)
            out.append((g.get("name", ""), text_of(g, "geometry_file", ""), gscale * scale))
    for name in (text_of(visible, "geometry_files", "") or "").split():
        out.append((name, name, scale))
    return out


def joint_frame(j, location: str, orientation: str, path) -> list:
    """[translation (3,), orientation (3,)] of a 3.x joint's frame in a body, as OpenSim 4.6
    converts it: it writes the values into the new offset frame with 6 significant digits (C++'s
    default stream precision), so a model read from a 3.x file is posed with the rounded values."""
    values = [floats_of(j, tag, 3, [0, 0, 0], path) for tag in (location, orientation)]
    return [np.array([float(f"{v:.6g}") for v in vector]) for vector in values]


def _coordinates(j, path) -> list:
    coords = []
    for c in elements(child(child(j, "CoordinateSet"), "objects")):
        if c.tag != "Coordinate":
            continue
        motion = (text_of(c, "motion_type", "") or "").lower() or None
        if motion is not None and motion not in _MOTION:
            raise OsimParseError(path, f"coordinate '{c.get('name')}' has an unknown motion_type '{motion}'", c.sourceline)
        coords.append(
            dict(
                name=c.get("name"),
                default=float_of(c, "default_value", 0.0, path),
                range=floats_of(c, "range", 2, DEFAULT_RANGE, path),
                clamped=bool_of(c, "clamped", False, path),
                locked=bool_of(c, "locked", False, path),
                motion_type=None,  # OpenSim 4.6 types it from its joint, whatever the file says
                line=c.sourceline,
            )
        )
    return coords


def read(tree, path, version) -> RawModel:
    """Raw description of a 3.x model tree (see `osimcal.model.assemble`)."""
    from .parse import _model_element, custom_joint_axes, custom_joint_coordinates, raw_model  # 4.x/3.x pieces

    root = tree.getroot()
    model_el = _model_element(root, path)
    frames = {"/ground": RawFrame("/ground", None, np.eye(4))}
    bodies, joints = [], []
    for b in elements(child(child(model_el, "BodySet"), "objects")):
        if b.tag != "Body":
            raise UnsupportedComponentError(path, f"unsupported body type {describe(b)}", b.sourceline)
        name = b.get("name")
        if name == "ground":
            frames["/ground"].meshes.extend(_meshes(b, path))
            continue
        bpath = _body_path(name)
        bodies.append(RawBody(name, bpath, float_of(b, "mass", 0.0, path), floats_of(b, "mass_center", 3, [0, 0, 0], path), _inertia(b, path), b.sourceline))
        frames[bpath] = RawFrame(bpath, None, np.eye(4), b.sourceline, _meshes(b, path))
        holder = child(b, "Joint")
        joint_els = elements(holder)
        if not joint_els:
            raise OsimParseError(path, f"body '{name}' has no joint", b.sourceline)
        j = joint_els[0]
        if j.tag not in JOINT_TYPES:
            raise UnsupportedComponentError(path, f"unsupported joint type {describe(j)}", j.sourceline)
        if bool_of(j, "reverse", False, path):
            raise UnsupportedComponentError(path, f"{describe(j)} is reversed; reversed joints are not supported", j.sourceline)
        parent = text_of(j, "parent_body")
        if parent is None:
            raise OsimParseError(path, f"{describe(j)} names no parent_body", j.sourceline)
        jname = j.get("name") or f"{name}_joint"
        parent_frame = f"/jointset/{jname}/{parent}_offset"
        child_frame = f"/jointset/{jname}/{name}_offset"
        frames[parent_frame] = RawFrame(
            parent_frame,
            _body_path(parent),
            offset(*joint_frame(j, "location_in_parent", "orientation_in_parent", path)),
            j.sourceline,
        )
        frames[child_frame] = RawFrame(
            child_frame, bpath, offset(*joint_frame(j, "location", "orientation", path)), j.sourceline
        )
        coords = _coordinates(j, path)
        shape = {}
        if j.tag == "CustomJoint":
            axes = custom_joint_axes(child(j, "SpatialTransform"), [c["name"] for c in coords], path, j.sourceline)
            coords = custom_joint_coordinates(coords, axes, jname, path, j.sourceline)
        else:
            axes, shape = standard_joint(j, coords, path)
        joints.append(RawJoint(jname, j.tag, parent_frame, child_frame, coords, axes, j.sourceline, **shape))
    if not bodies:
        raise OsimParseError(path, "model has no bodies besides the ground")
    markers = []
    for m in elements(child(child(model_el, "MarkerSet"), "objects")):
        source = m.get("_osimcal_source") or str(path)
        line = int(m.get("_osimcal_line")) if m.get("_osimcal_line") else m.sourceline
        body = text_of(m, "body")
        if body is None:
            raise OsimParseError(source, f"marker '{m.get('name')}' names no body", line)
        markers.append(RawMarker(m.get("name"), _body_path(body), floats_of(m, "location", 3, [0, 0, 0], source), bool_of(m, "fixed", False, source), source, line))
    return raw_model(tree, model_el, path, version, frames, bodies, joints, markers, enforced_tag="isDisabled")
