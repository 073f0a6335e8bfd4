"""Read OpenSim .osim documents (4.x here; 3.x in `parse3x`) and marker-set files.

`load_model(path, markers=None)` is the entry point. The parsed lxml tree is kept in
`Model.document`; a marker set given separately is merged into that tree (same-named markers
replaced, new ones appended, as OpenSim's Scale tool does), so writing the model keeps it.
"""

from __future__ import annotations

import copy
import dataclasses
import warnings
from pathlib import Path

import numpy as np
from lxml import etree

from ..errors import OsimcalWarning, OsimParseError, UnsupportedComponentError
from ..validate import check_model_size
from . import parse3x
from .document import read_document
from .assemble import RawBody, RawCoupler, RawFrame, RawJoint, RawMarker, RawModel, RawPointConstraint, assemble, offset
from .joints import JOINT_TYPES, standard_joint
from .functions import Constant, find_function
from .types import DEFAULT_RANGE, Model
from .xmlutil import bool_of, child, describe, elements, float_of, floats_of, text_of

__all__ = ["load_model", "model_from_tree", "read_document", "document_element", "document_version", "model_element", "attach_marker_set", "strip_private_attributes", "component_path", "resolve_path"]

_SET_DEFAULT_NAMES = {
    "BodySet": "bodyset",
    "JointSet": "jointset",
    "MarkerSet": "markerset",
    "ConstraintSet": "constraintset",
    "ForceSet": "forceset",
    "ComponentSet": "componentset",
    "ContactGeometrySet": "contactgeometryset",
    "ControllerSet": "controllerset",
    "ProbeSet": "probeset",
}


def document_element(path, tag: str, what: str, *, old_tags=()):
    """The <tag> element of an OpenSim XML file (its root, or a child of <OpenSimDocument>);
    `old_tags` are earlier names of the same type that OpenSim still reads.

    Raises OsimParseError naming the file and `what` the file was expected to be."""
    root = read_document(path).getroot()
    for name in (tag, *old_tags):
        found = root if root.tag == name else child(root, name)
        if found is not None:
            return found
    raise OsimParseError(path, f"no <{tag}> element: {what}", root.sourceline)


def document_version(element) -> int:
    """The OpenSimDocument Version of the file an element is in (10500 for a bare root, as
    OpenSim takes it)."""
    root = element.getroottree().getroot()
    return _version(root, root.base) if root.tag == "OpenSimDocument" else 10500


def model_element(tree):
    """The <Model> element of a parsed .osim document (None if it has none)."""
    root = tree.getroot()
    return root if root.tag == "Model" else child(root, "Model")


def _version(root, path) -> int:
    if root.tag == "OpenSimDocument":
        try:
            return int(root.get("Version", "40000"))
        except ValueError:
            raise OsimParseError(path, f"bad OpenSimDocument Version '{root.get('Version')}'", root.sourceline) from None
    return 40000


def _model_element(root, path):
    model = root if root.tag == "Model" else child(root, "Model")
    if model is None:
        raise OsimParseError(path, f"no <Model> element in <{root.tag}>: not an OpenSim model file", root.sourceline)
    return model


def component_path(element, model_element) -> str:
    """Absolute component path of an element ('/bodyset/pelvis', '/jointset/hip_r/pelvis_offset')."""
    names = []
    node = element
    while node is not None and node is not model_element:
        name = node.get("name")
        if not name and node.tag in _SET_DEFAULT_NAMES:
            name = _SET_DEFAULT_NAMES[node.tag]
        if name:
            names.append(name)
        node = node.getparent()
    return "/" + "/".join(reversed(names))


def resolve_path(owner: str, path: str) -> str:
    """Resolve a socket path against its owner component's path, POSIX-like ('..' = owner's owner)."""
    path = path.strip()
    parts = [] if path.startswith("/") else [p for p in owner.split("/") if p]
    for segment in path.split("/"):
        if segment in ("", "."):
            continue
        if segment == "..":
            if parts:
                parts.pop()
        else:
            parts.append(segment)
    return "/" + "/".join(parts)


def _meshes(owner, path) -> list:
    out = []
    for mesh in elements(child(owner, "attached_geometry")):
        if mesh.tag == "Mesh":
            out.append((mesh.get("name", ""), text_of(mesh, "mesh_file", ""), floats_of(mesh, "scale_factors", 3, [1, 1, 1], path)))
    return out


def _coordinate(c, path) -> dict:
    return dict(
        name=c.get("name"),
        default=float_of(c, "default_value", 0.0, path),
        range=floats_of(c, "range", 2, DEFAULT_RANGE, path),
        clamped=bool_of(c, "clamped", False, path),
        locked=bool_of(c, "locked", False, path),
        motion_type=None,
        line=c.sourceline,
    )


def custom_joint_coordinates(coordinates: list, axes: list, joint_name: str, path, line) -> list:
    """A CustomJoint's coordinates as OpenSim 4.6 orders them: as they first appear on its axes
    (rotation1..3, translation1..3), then any no axis uses; a coordinate an axis names but the
    joint does not define is made with OpenSim's defaults (value 0, range -10..10), with a warning."""
    by_name = {c["name"]: c for c in coordinates}
    order = list(dict.fromkeys(name for _, _, name, _, _ in axes if name is not None))
    for name in order:
        if name not in by_name:
            warnings.warn(f"{path}:{line}: CustomJoint '{joint_name}' moves coordinate '{name}', which it does not "
                          "define: made with OpenSim's defaults (value 0, range -10..10)", OsimcalWarning, stacklevel=3)
            by_name[name] = dict(name=name, default=0.0, range=np.array(DEFAULT_RANGE), clamped=False, locked=False,
                                 motion_type=None, line=line)
    return [by_name[n] for n in order] + [c for c in coordinates if c["name"] not in order]


def custom_joint_axes(spatial, coordinate_names, path, line):
    """Axis specs of a SpatialTransform element (both formats): rotation1..3, translation1..3.
    An axis without a function has OpenSim's default, Constant(0), even when it names a coordinate."""
    if spatial is None:
        raise OsimParseError(path, "CustomJoint has no <SpatialTransform>", line)
    by_name = {}
    for ta in elements(spatial):
        if ta.tag == "TransformAxis":
            by_name[ta.get("name") or f"#{len(by_name)}"] = ta
    defaults = {"rotation1": (1, 0, 0), "rotation2": (0, 1, 0), "rotation3": (0, 0, 1),
                "translation1": (1, 0, 0), "translation2": (0, 1, 0), "translation3": (0, 0, 1)}
    positional = list(by_name.values())
    axes = []
    for k, (name, default_axis) in enumerate(defaults.items()):
        ta = by_name.get(name, positional[k] if len(positional) == 6 and name not in by_name else None)
        kind = "rotation" if name.startswith("rotation") else "translation"
        if ta is None:
            axes.append((kind, np.array(default_axis, float), None, None, line))
            continue
        names = (text_of(ta, "coordinates", "") or "").split()
        if len(names) > 1:
            raise UnsupportedComponentError(path, f"TransformAxis '{name}' depends on {len(names)} coordinates; only one is supported", ta.sourceline)
        axis = floats_of(ta, "axis", 3, default_axis, path)
        function = find_function(ta, path) or Constant(0.0)  # OpenSim's default: the axis does not move
        axes.append((kind, axis, names[0] if names else None, function, ta.sourceline))
    return axes


def _joint(j, model_el, path) -> tuple[RawJoint, list]:
    jpath = component_path(j, model_el)
    frames = []
    for f in elements(child(j, "frames")):
        if f.tag == "PhysicalOffsetFrame":
            frames.append(f)
    coords = [_coordinate(c, path) for c in elements(child(j, "coordinates")) if c.tag == "Coordinate"]
    if bool_of(j, "reverse", False, path):
        raise UnsupportedComponentError(path, f"{describe(j)} is reversed; reversed joints are not supported", j.sourceline)
    if j.tag not in JOINT_TYPES:
        raise UnsupportedComponentError(path, f"unsupported joint type {describe(j)}", j.sourceline)
    shape = {}
    if j.tag == "CustomJoint":
        axes = custom_joint_axes(child(j, "SpatialTransform"), [c["name"] for c in coords], path, j.sourceline)
        coords = custom_joint_coordinates(coords, axes, j.get("name"), path, j.sourceline)
    else:
        axes, shape = standard_joint(j, coords, path)
    parent = text_of(j, "socket_parent_frame")
    child_frame = text_of(j, "socket_child_frame")
    if parent is None or child_frame is None:
        raise OsimParseError(path, f"{describe(j)} lacks socket_parent_frame or socket_child_frame", j.sourceline)
    raw = RawJoint(j.get("name"), j.tag, resolve_path(jpath, parent), resolve_path(jpath, child_frame), coords, axes, j.sourceline, **shape)
    return raw, frames


def _offset_frame(f, model_el, path) -> RawFrame:
    fpath = component_path(f, model_el)
    parent = text_of(f, "socket_parent")
    if parent is None:
        raise OsimParseError(path, f"{describe(f)} has no socket_parent", f.sourceline)
    X = offset(floats_of(f, "translation", 3, [0, 0, 0], path), floats_of(f, "orientation", 3, [0, 0, 0], path))
    return RawFrame(fpath, resolve_path(fpath, parent), X, f.sourceline, _meshes(f, path))


def _read_4x(tree, path, version) -> RawModel:
    root = tree.getroot()
    model_el = _model_element(root, path)
    frames: dict[str, RawFrame] = {}
    ground = child(model_el, "Ground")
    frames["/ground"] = RawFrame("/ground", None, np.eye(4), None if ground is None else ground.sourceline, _meshes(ground, path) if ground is not None else [])
    bodies = []
    for b in elements(child(child(model_el, "BodySet"), "objects")):
        if b.tag != "Body":
            raise UnsupportedComponentError(path, f"unsupported body type {describe(b)}", b.sourceline)
        bpath = component_path(b, model_el)
        inertia = floats_of(b, "inertia", 6, [0, 0, 0, 0, 0, 0], path) if child(b, "inertia") is not None else np.zeros(6)
        bodies.append(RawBody(b.get("name"), bpath, float_of(b, "mass", 0.0, path), floats_of(b, "mass_center", 3, [0, 0, 0], path), inertia, b.sourceline))
        frames[bpath] = RawFrame(bpath, None, np.eye(4), b.sourceline, _meshes(b, path))
    joints = []
    for j in elements(child(child(model_el, "JointSet"), "objects")):
        raw_joint, _ = _joint(j, model_el, path)
        joints.append(raw_joint)
    for f in model_el.iter("PhysicalOffsetFrame"):
        rf = _offset_frame(f, model_el, path)
        frames[rf.path] = rf
    markers = []
    for m in elements(child(child(model_el, "MarkerSet"), "objects")):
        markers.append(_marker_4x(m, component_path(m, model_el), m.get("_osimcal_source") or str(path)))
    return raw_model(tree, model_el, path, version, frames, bodies, joints, markers, enforced_tag="isEnforced")


def raw_model(tree, model_el, path, version, frames, bodies, joints, markers, enforced_tag: str) -> RawModel:
    """The raw description with the model-level properties and the constraints read from the
    <Model> element; `enforced_tag` is how the document's version says a constraint is on
    (`_enforced`)."""
    return RawModel(
        name=model_el.get("name", ""),
        path=Path(path),
        version=version,
        document=tree,
        frames=frames,
        bodies=bodies,
        joints=joints,
        markers=markers,
        couplers=_couplers(model_el, path, enforced_tag),
        length_units=text_of(model_el, "length_units", "meters"),
        gravity=floats_of(model_el, "gravity", 3, [0, -9.80665, 0], path),
        point_constraints=_point_constraints(model_el, path, enforced_tag),
    )


def _enforced(c, path, enforced_tag: str) -> bool:
    """A constraint's <isEnforced> (enforced_tag "isEnforced": 4.x), or not its <isDisabled>
    ("isDisabled": 3.x). OpenSim 4.6 reads only its version's element: a 4.x document's
    <isDisabled> leaves the constraint enforced."""
    if enforced_tag == "isEnforced":
        return bool_of(c, "isEnforced", True, path)
    return not bool_of(c, "isDisabled", False, path)


def _point_constraints(model_el, path, enforced_tag: str) -> list:
    """The enforced PointConstraints: 4.x names the frames by socket path, 3.x the bodies by name."""
    out = []
    for c in elements(child(child(model_el, "ConstraintSet"), "objects")):
        if c.tag != "PointConstraint" or not _enforced(c, path, enforced_tag):
            continue
        frames = []
        for k in ("1", "2"):
            socket, body = text_of(c, f"socket_body_{k}"), text_of(c, f"body_{k}")
            if socket is None and body is None:
                raise OsimParseError(path, f"{describe(c)} names no body_{k}", c.sourceline)
            frames.append(resolve_path(component_path(c, model_el), socket) if socket is not None
                          else ("/ground" if body == "ground" else f"/bodyset/{body}"))
        out.append(RawPointConstraint(c.get("name"), frames[0], floats_of(c, "location_body_1", 3, [0, 0, 0], path),
                                      frames[1], floats_of(c, "location_body_2", 3, [0, 0, 0], path), c.sourceline))
    return out


def _marker_4x(m, mpath, source) -> RawMarker:
    line = int(m.get("_osimcal_line")) if m.get("_osimcal_line") else m.sourceline
    frame = text_of(m, "socket_parent_frame")
    if frame is None:
        raise OsimParseError(source, f"marker '{m.get('name')}' has no socket_parent_frame", line)
    location = floats_of(m, "location", 3, [0, 0, 0], source)
    return RawMarker(m.get("name"), resolve_path(mpath, frame), location, bool_of(m, "fixed", False, source), source, line)


def _couplers(model_el, path, enforced_tag) -> list:
    out = []
    for c in elements(child(child(model_el, "ConstraintSet"), "objects")):
        if c.tag == "PointConstraint":
            continue  # read by _point_constraints
        if c.tag != "CoordinateCouplerConstraint":
            import warnings

            from ..errors import OsimcalWarning

            warnings.warn(f"{path}:{c.sourceline}: constraint {describe(c)} is not modelled by osimcal and is ignored", OsimcalWarning, stacklevel=3)
            continue
        if not _enforced(c, path, enforced_tag):
            continue
        function = find_function(child(c, "coupled_coordinates_function"), path)
        if function is None:
            raise OsimParseError(path, f"{describe(c)} has no coupled_coordinates_function", c.sourceline)
        dependent = text_of(c, "dependent_coordinate_name")
        if dependent is None:
            raise OsimParseError(path, f"{describe(c)} has no dependent_coordinate_name", c.sourceline)
        independent = (text_of(c, "independent_coordinate_names", "") or "").split()
        out.append(RawCoupler(c.get("name"), dependent, independent, function, float_of(c, "scale_factor", 1.0, path), c.sourceline))
    return out


def attach_marker_set(tree, marker_set_path, version: int) -> None:
    """Merge an OpenSim MarkerSet file into the model tree (replace same names, append new).

    Markers of a 3.x marker set (``<body>``) become 4.x markers (``<socket_parent_frame>``)
    when the model is 4.x.
    """
    marker_set_path = Path(marker_set_path)
    mset = document_element(marker_set_path, "MarkerSet", "not an OpenSim marker-set file")
    model_el = model_element(tree)
    target = child(model_el, "MarkerSet")
    if target is None:
        target = etree.SubElement(model_el, "MarkerSet", name="markerset")
    objects = child(target, "objects")
    if objects is None:
        objects = etree.SubElement(target, "objects")
    existing = {m.get("name"): m for m in elements(objects)}
    for m in elements(child(mset, "objects")):
        if m.tag != "Marker":
            continue
        name = m.get("name")
        if not name:
            raise OsimParseError(marker_set_path, "marker without a name", m.sourceline)
        new = _convert_marker(m, marker_set_path) if version >= 30500 else copy.deepcopy(m)
        new.set("_osimcal_source", str(marker_set_path))
        new.set("_osimcal_line", str(m.sourceline))
        if name in existing:
            objects.replace(existing[name], new)
        else:
            objects.append(new)
        existing[name] = new


def _convert_marker(m, source):
    """A marker element in 4.x form (from either a 3.x or a 4.x marker-set entry)."""
    if child(m, "socket_parent_frame") is not None:
        return copy.deepcopy(m)
    body = text_of(m, "body")
    if body is None:
        raise OsimParseError(source, f"marker '{m.get('name')}' names no body", m.sourceline)
    new = etree.Element("Marker", name=m.get("name"))
    frame = "/ground" if body == "ground" else f"/bodyset/{body}"
    etree.SubElement(new, "socket_parent_frame").text = frame
    etree.SubElement(new, "location").text = " ".join(repr(float(v)) for v in floats_of(m, "location", 3, [0, 0, 0], source))
    etree.SubElement(new, "fixed").text = "true" if bool_of(m, "fixed", False, source) else "false"
    new.tail = "\n"
    return new


def strip_private_attributes(tree) -> None:
    """Remove osimcal's bookkeeping attributes (source file/line of merged markers) before writing."""
    for el in tree.getroot().iter("Marker"):
        for key in ("_osimcal_source", "_osimcal_line"):
            if key in el.attrib:
                del el.attrib[key]


#: what a file of another suffix is, and which commands read it (for "not an .osim model" errors)
OTHER_FILES = {".trc": "a marker trial (ik, calibrate and convert read it)",
               ".c3d": "a marker trial (ik, calibrate and convert read it)",
               ".mot": "a motion (fk, and convert --motion, read it)", ".sto": "a motion or results table (fk, and convert --motion, read it)",
               ".vtp": "a mesh (a model's <mesh_file> names it)", ".csv": "a table (report --compare reads lengths from one)"}


def not_a_model(path) -> str:
    """Why `path`, whose suffix is not .osim, is not read as an OpenSim model."""
    suffix = Path(path).suffix.lower()
    what = OTHER_FILES.get(suffix, "not a file type osimcal reads as a model")
    return f"not an OpenSim model (.osim): its suffix is '{suffix or '(none)'}', {what}"


def _looks_like_xml(path) -> bool:
    """Whether the file's first non-blank byte (after a UTF-8 byte-order mark) is '<'."""
    with open(path, "rb") as handle:
        head = handle.read(256).removeprefix(b"\xef\xbb\xbf").lstrip()
    return head.startswith(b"<")


def load_model(path, markers=None) -> Model:
    """Read an OpenSim model (.osim, format 4.x or 3.x), optionally with a separate marker set.

    Parameters
    ----------
    path : .osim file.
    markers : OpenSim MarkerSet .xml file whose markers replace same-named model markers and
        are added otherwise (the model's own markers are kept).

    Returns
    -------
    Model, with `document` holding the (merged) XML tree.

    Raises
    ------
    OsimParseError, UnsupportedComponentError : naming the file, line and component.
    """
    path = Path(path)
    if path.suffix.lower() in OTHER_FILES and path.is_file() and not _looks_like_xml(path):
        raise OsimParseError(path, not_a_model(path))
    try:
        tree = read_document(path)
    except OsimParseError as exc:
        if path.suffix.lower() == ".osim":
            raise
        raise OsimParseError(path, f"{not_a_model(path)}; as XML: {exc.message}", exc.line) from None
    inline_files(tree, path)
    if markers is None:
        return model_from_tree(tree, path)
    attach_marker_set(tree, markers, 20000 if _is_legacy(tree, path) else _version(tree.getroot(), path))
    return dataclasses.replace(model_from_tree(tree, path), marker_set_file=Path(markers))


MAX_FILE_DEPTH = 8
"""Deepest chain of ``file=`` references followed (a file naming itself would never end)."""


def inline_files(tree, path, depth: int = 0) -> None:
    """Replace, in place, the contents of every element with a ``file`` attribute (``<ConstraintSet
    name="constraintset" file="cset.xml"/>``) by those of the object that file holds, as OpenSim's
    Object reader does (path relative to the referring file; the file may be a bare object or an
    OpenSimDocument around it). The inlined elements take the referring element's line, so that
    errors point at the line of `path` that names the file."""
    for element in [e for e in tree.getroot().iter() if isinstance(e.tag, str) and e.get("file")]:
        name = element.get("file")
        where = f"<{element.tag} file=\"{name}\">"
        target = Path(path).parent / name
        if depth >= MAX_FILE_DEPTH:
            raise OsimParseError(path, f"{where}: more than {MAX_FILE_DEPTH} nested file references", element.sourceline)
        if not target.is_file():
            raise OsimParseError(path, f"{where}: no such file {target}", element.sourceline)
        sub = read_document(target)
        inline_files(sub, target, depth + 1)
        root = sub.getroot()
        held = root if root.tag != "OpenSimDocument" else next((e for e in root if isinstance(e.tag, str)), None)
        if held is None or held.tag != element.tag:
            raise OsimParseError(path, f"{where}: {target} holds <{held.tag if held is not None else 'nothing'}>, "
                                       f"not <{element.tag}>", element.sourceline)
        for old in list(element):
            element.remove(old)
        for part in held:
            element.append(copy.deepcopy(part))
        for e in element.iter():
            e.sourceline = element.sourceline
        del element.attrib["file"]


def _is_legacy(tree, path) -> bool:
    version = _version(tree.getroot(), path)
    model_el = _model_element(tree.getroot(), path)
    return version < 30500 or (child(model_el, "JointSet") is None and child(model_el, "Ground") is None)


def model_from_tree(tree, path) -> Model:
    """The `Model` of an already parsed (possibly edited) document; `path` names it in errors
    and is where relative mesh paths are resolved from."""
    version = _version(tree.getroot(), path)
    raw = parse3x.read(tree, path, version) if _is_legacy(tree, path) else _read_4x(tree, path, version)
    model = assemble(raw)
    check_model_size(model)
    return model
