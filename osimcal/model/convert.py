"""Write an OpenSim 3.x model (Version < 30500, as `parse3x` reads it) in the 4.x format.

What changes, as OpenSim 4.6's own conversion does it:
- the ground body becomes ``<Ground>``; joints move out of their child bodies into a JointSet,
  their ``location(_in_parent)``/``orientation(_in_parent)`` become PhysicalOffsetFrames
  ``<parent>_offset`` and ``<child>_offset`` (6 significant digits, as OpenSim writes them), coordinates move into the joint (no motion_type);
- CustomJoint functions are written ``<LinearFunction name="function">`` (unwrapped);
- ``VisibleObject/DisplayGeometry`` become ``attached_geometry/Mesh`` named ``<body>_geom_<i>``
  with the product of the two scale factors; a mesh with a transform hangs on an offset frame
  ``<body>_geom_frame_<i>`` in the body's components;
- markers, path points and contact geometry name frames by socket (``/bodyset/<body>``),
  conditional and moving path points their coordinates (``/jointset/<joint>/<coordinate>``);
- the model's name loses its whitespace ("Dynamic Mocap Model" -> "DynamicMocapModel"), which a
  4.x component name may not hold;
- ``isDisabled`` becomes ``isEnforced`` (constraints) or ``appliesForce`` (forces); a muscle's
  ``min_control`` of 0 is dropped (4.x muscles default to their minimum activation).

Kept: bodies, wrap objects, joints, coordinates, markers, CoordinateCouplerConstraints,
PointConstraints and ConstantDistanceConstraints (``body_1``/``body_2`` become socket paths), forces
with a GeometryPath (muscles, path actuators, ligaments, path springs) and the force types in
`SIMPLE_FORCES`, contact geometry. Dropped, with one `OsimcalWarning` naming them: other
constraints, other forces, controllers, probes, components (they name bodies or actuators in
ways that need a per-type conversion).
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
from lxml import etree

from ..errors import ConfigError, OsimcalWarning
from .parse import _convert_marker, _is_legacy, _model_element
from .parse3x import joint_frame
from .xmlutil import bool_of, child, elements, floats_of, text_of

__all__ = ["convert_to_4x", "model_4x", "SIMPLE_FORCES", "BODY_SOCKETS"]

SIMPLE_FORCES = frozenset({"CoordinateActuator", "CoordinateLimitForce", "SpringGeneralizedForce", "PointActuator",
                           "TorqueActuator", "ExpressionBasedCoordinateForce", "HuntCrossleyForce",
                           "ElasticFoundationForce", "PointToPointSpring"})
"""Force types whose 3.x XML is 4.x XML once ``isDisabled`` becomes ``appliesForce`` (and the
body names in `BODY_SOCKETS` become sockets), as OpenSim 4.6 writes them."""

BODY_SOCKETS = {"PointToPointSpring": {"body1": "socket_body1", "body2": "socket_body2"}}

_PROPERTIES = ("credits", "publications", "length_units", "force_units", "gravity")
_COORDINATE_PROPERTIES = ("default_value", "default_speed_value", "range", "clamped", "locked",
                          "prescribed_function", "prescribed", "is_free_to_satisfy_constraints")
_JOINT_HANDLED = {"parent_body", "location_in_parent", "orientation_in_parent", "location", "orientation",
                  "CoordinateSet", "SpatialTransform", "VisibleObject"}


def _sub(parent, tag, text=None, **attrs):
    el = etree.SubElement(parent, tag, **attrs)
    if text is not None:
        el.text = text
    return el


def _numbers(values) -> str:
    return " ".join(repr(float(v)) for v in values)


_CONSTRAINTS = frozenset({"CoordinateCouplerConstraint", "PointConstraint", "ConstantDistanceConstraint"})


def _frame(name: str) -> str:
    return "/ground" if name == "ground" else f"/bodyset/{name}"


def _strip_visible(el) -> None:
    for v in list(el.iter("VisibleObject", "display_preference")):
        if v.getparent() is not None:
            v.getparent().remove(v)


class _Converter:
    def __init__(self, model):
        self.model, self.path = model, model.path
        self.old = _model_element(model.document.getroot(), model.path)
        self.joint_of = {c.name: c.joint for c in model.coordinates}
        self.dropped: list[str] = []

    def drop(self, el, why):
        self.dropped.append(f"{el.tag} '{el.get('name', '')}' ({why})")

    # --- bodies, geometry, joints ------------------------------------------------------------
    def geometry(self, body, new):
        """attached_geometry (and offset frames for transformed meshes) of a 3.x body."""
        visible = child(body, "VisibleObject")
        if visible is None:
            return
        name, scale = body.get("name"), floats_of(visible, "scale_factors", 3, [1, 1, 1], self.path)
        items = [(g, text_of(g, "geometry_file", "")) for g in elements(child(child(visible, "GeometrySet"), "objects")) if g.tag == "DisplayGeometry"]
        items += [(None, f) for f in (text_of(visible, "geometry_files", "") or "").split()]
        attached, components = None, None
        for i, (g, mesh_file) in enumerate(items, 1):
            own = floats_of(g, "scale_factors", 3, [1, 1, 1], self.path) if g is not None else np.ones(3)
            transform = floats_of(g, "transform", 6, [0] * 6, self.path) if g is not None else np.zeros(6)
            if np.any(transform != 0):
                if components is None:
                    components = _sub(new, "components")
                frame = _sub(components, "PhysicalOffsetFrame", name=f"{name}_geom_frame_{i}")
                owner = _sub(frame, "attached_geometry")
                _sub(frame, "socket_parent", "..")
                _sub(frame, "translation", _numbers(transform[3:]))
                _sub(frame, "orientation", _numbers(transform[:3]))
            else:
                if attached is None:
                    attached = _sub(new, "attached_geometry")
                owner = attached
            mesh = _sub(owner, "Mesh", name=f"{name}_geom_{i}")
            _sub(mesh, "socket_frame", "..")
            _sub(mesh, "scale_factors", _numbers(own * scale))
            appearance = _sub(mesh, "Appearance")
            if g is not None and text_of(g, "display_preference", "4") == "0":
                _sub(appearance, "visible", "false")
            for tag in ("opacity", "color"):
                if g is not None and text_of(g, tag) is not None:
                    _sub(appearance, tag, text_of(g, tag))
            _sub(mesh, "mesh_file", mesh_file)

    def wrap_objects(self, body, new):
        wraps = child(body, "WrapObjectSet")
        if wraps is None:
            return
        wraps = copy.deepcopy(wraps)
        wraps.set("name", "wrapobjectset")
        _strip_visible(wraps)
        new.append(wraps)

    def body(self, b):
        new = etree.Element("Body", name=b.get("name"))
        self.geometry(b, new)
        self.wrap_objects(b, new)
        for tag in ("mass", "mass_center"):
            if child(b, tag) is not None:
                _sub(new, tag, child(b, tag).text)
        if child(b, "inertia") is not None:
            inertia = floats_of(b, "inertia", 6, None, self.path)
        else:
            inertia = [floats_of(b, f"inertia_{k}", 1, [0], self.path)[0] for k in ("xx", "yy", "zz", "xy", "xz", "yz")]
        _sub(new, "inertia", _numbers(inertia))
        return new

    def joint(self, body, j):
        name, parent = body.get("name"), text_of(j, "parent_body")
        new = etree.Element(j.tag, name=j.get("name") or f"{name}_joint")
        _sub(new, "socket_parent_frame", f"{parent}_offset")
        _sub(new, "socket_child_frame", f"{name}_offset")
        coords = _sub(new, "coordinates")
        for c in elements(child(child(j, "CoordinateSet"), "objects")):
            nc = _sub(coords, "Coordinate", name=c.get("name"))
            for prop in elements(c):
                if prop.tag in _COORDINATE_PROPERTIES:
                    nc.append(copy.deepcopy(prop))
        frames = _sub(new, "frames")
        for frame_name, socket, t, o in ((f"{parent}_offset", _frame(parent), "location_in_parent", "orientation_in_parent"),
                                         (f"{name}_offset", _frame(name), "location", "orientation")):
            f = _sub(frames, "PhysicalOffsetFrame", name=frame_name)
            _sub(f, "socket_parent", socket)
            translation, orientation = joint_frame(j, t, o, self.path)
            _sub(f, "translation", _numbers(translation))
            _sub(f, "orientation", _numbers(orientation))
        for prop in elements(j):
            if prop.tag not in _JOINT_HANDLED:
                new.append(copy.deepcopy(prop))
        spatial = child(j, "SpatialTransform")
        if spatial is not None:
            new.append(self.spatial_transform(spatial))
        return new

    @staticmethod
    def spatial_transform(spatial):
        new = etree.Element("SpatialTransform")
        for ta in elements(spatial):
            nta = _sub(new, "TransformAxis", name=ta.get("name", ""))
            for prop in elements(ta):
                if prop.tag == "function":  # 3.x wrapper -> <Type name="function">
                    inner = elements(prop)
                    if inner:
                        function = copy.deepcopy(inner[0])
                        function.set("name", "function")
                        nta.append(function)
                else:
                    nta.append(copy.deepcopy(prop))
        return new

    # --- constraints, forces, contact geometry -----------------------------------------------
    def coordinate_path(self, name):
        if name not in self.joint_of:
            raise ConfigError(f"{self.path}: path point names an unknown coordinate '{name}'")
        return f"/jointset/{self.joint_of[name]}/{name}"

    def path_point(self, point):
        """A 3.x path point converted in place; False when its type is not known."""
        if point.tag not in ("PathPoint", "ConditionalPathPoint", "MovingPathPoint"):
            return False
        body = child(point, "body")
        if body is not None:
            body.tag, body.text = "socket_parent_frame", _frame((body.text or "").strip())
        sockets = {"coordinate": "socket_coordinate", "x_coordinate": "socket_x_coordinate",
                   "y_coordinate": "socket_y_coordinate", "z_coordinate": "socket_z_coordinate"}
        for prop in elements(point):
            if prop.tag in sockets:
                prop.tag, prop.text = sockets[prop.tag], self.coordinate_path((prop.text or "").strip())
        if point.tag == "MovingPathPoint" and child(point, "location") is not None:
            point.remove(child(point, "location"))  # 4.x moving points have no fixed location
        return True

    def force(self, f):
        paths = [p for p in f.iter("GeometryPath")]
        if not paths and f.tag not in SIMPLE_FORCES:
            self.drop(f, "force type not converted")
            return None
        new = copy.deepcopy(f)
        _strip_visible(new)
        disabled = child(new, "isDisabled")
        if disabled is not None:
            disabled.tag = "appliesForce"
            disabled.text = "false" if bool_of(f, "isDisabled", False, self.path) else "true"
        for old, socket in BODY_SOCKETS.get(f.tag, {}).items():
            if child(new, old) is not None:
                el = child(new, old)
                el.tag, el.text = socket, _frame((el.text or "").strip())
        low = child(new, "min_control")
        if "Muscle" in f.tag and low is not None and (low.text or "").strip() in ("0", "0.0"):
            new.remove(low)  # OpenSim 4 reads a 3.x muscle's min_control 0 as "unset" (= minimum activation)
        for path in new.iter("GeometryPath"):
            for point in elements(child(child(path, "PathPointSet"), "objects")):
                if not self.path_point(point):
                    self.drop(f, f"unknown path point type {point.tag}")
                    return None
        return new

    def constraint(self, c):
        if c.tag not in _CONSTRAINTS:
            self.drop(c, "constraint type not converted")
            return None
        new = etree.Element(c.tag, name=c.get("name", ""))
        _sub(new, "isEnforced", "false" if bool_of(c, "isDisabled", False, self.path) else "true")
        for prop in elements(c):
            if prop.tag in ("body_1", "body_2"):  # body names become socket paths, as OpenSim 4.6 converts them
                _sub(new, f"socket_{prop.tag}", _frame((prop.text or "").strip()))
            elif prop.tag != "isDisabled":
                new.append(copy.deepcopy(prop))
        return new

    def contact(self, g):
        new = copy.deepcopy(g)
        _strip_visible(new)
        for tag in ("color",):
            if child(new, tag) is not None:
                new.remove(child(new, tag))
        body = child(new, "body_name")
        if body is not None:
            body.tag, body.text = "socket_frame", _frame((body.text or "").strip())
        return new

    def set_of(self, new_model, tag, name, convert):
        old = child(self.old, tag)
        new = _sub(new_model, tag, name=name)
        objects = _sub(new, "objects")
        kept = set()
        for el in elements(child(old, "objects")):
            converted = convert(el)
            if converted is not None:
                objects.append(converted)
                kept.add(el.get("name"))
        groups = child(old, "groups")
        if groups is not None:  # groups keep only members that were kept
            groups = copy.deepcopy(groups)
            for members in groups.iter("objects"):
                members.text = " ".join(n for n in (members.text or "").split() if n in kept)
            new.append(groups)
        return new

    # --- the document --------------------------------------------------------------------------
    def run(self):
        root = etree.Element("OpenSimDocument", Version="40000")
        new_model = _sub(root, "Model", name="".join(self.old.get("name", "").split()))  # OpenSim drops its whitespace
        ground = _sub(new_model, "Ground", name="ground")
        for tag in _PROPERTIES:
            if child(self.old, tag) is not None:
                new_model.append(copy.deepcopy(child(self.old, tag)))
        bodyset = _sub(_sub(new_model, "BodySet", name="bodyset"), "objects")
        jointset = _sub(_sub(new_model, "JointSet", name="jointset"), "objects")
        for b in elements(child(child(self.old, "BodySet"), "objects")):
            if b.get("name") == "ground":
                self.geometry(b, ground)
                self.wrap_objects(b, ground)
                continue
            bodyset.append(self.body(b))
            jointset.append(self.joint(b, elements(child(b, "Joint"))[0]))
        for tag, name in (("ControllerSet", "controllerset"), ("ProbeSet", "probeset"), ("ComponentSet", "componentset")):
            for el in elements(child(child(self.old, tag), "objects")):
                self.drop(el, f"{tag} not converted")
        _sub(new_model, "ControllerSet", name="controllerset")
        self.set_of(new_model, "ConstraintSet", "constraintset", self.constraint)
        self.set_of(new_model, "ForceSet", "forceset", self.force)
        self.set_of(new_model, "MarkerSet", "markerset", lambda m: _convert_marker(m, self.path))
        self.set_of(new_model, "ContactGeometrySet", "contactgeometryset", self.contact)
        if self.dropped:
            warnings.warn(f"{self.path}: converting to 4.x dropped {len(self.dropped)} component(s): {'; '.join(self.dropped)}",
                          OsimcalWarning, stacklevel=3)
        etree.indent(root, space="\t")
        return etree.ElementTree(root)


def convert_to_4x(model):
    """The 4.x (Version 40000) document of a 3.x `Model`, as a new lxml ElementTree.

    Raises ConfigError when the model is already in the 4.x format. Components that cannot be
    converted are dropped with one OsimcalWarning (see the module docstring).
    """
    if not _is_legacy(model.document, model.path):
        raise ConfigError(f"{model.path}: model is already in the 4.x format (Version {model.version}); nothing to convert")
    return _Converter(model).run()


def model_4x(model, *, quiet: bool = False):
    """`model` itself when it is in the 4.x format, else its 4.x conversion re-parsed (same
    path); `quiet` silences the warning about dropped components."""
    if not _is_legacy(model.document, model.path):
        return model
    from .parse import model_from_tree

    with warnings.catch_warnings():
        if quiet:
            warnings.simplefilter("ignore", OsimcalWarning)
        return model_from_tree(convert_to_4x(model), model.path)
