"""Scale a model exactly as OpenSim 4.6's ``Model::scale`` does, by editing a copy of its document.

`scale_model` deep-copies the model's XML tree, multiplies the values OpenSim scales (below; `s`
is the (sx, sy, sz) of the body that owns the quantity, found through offset frames), and builds
a new `Model` from the edited tree. Nothing else in the document changes, so muscles, controllers
and comments survive; the input model is never modified.

- every PhysicalOffsetFrame ``translation`` (joint frames on both sides, frames on frames);
- Marker / Station ``location`` and PathPoint / ConditionalPathPoint ``location``;
- MovingPathPoint x/y/z location functions: wrapped in ``MultiplierFunction(s_x | s_y | s_z)``;
- CustomJoint translation axes whose function is not exactly ``LinearFunction(1, 0)``: wrapped in
  ``MultiplierFunction(axis . s(parent body))`` with the axis as written (Constants too); an
  existing MultiplierFunction has its scale multiplied;
- wrap objects: ``translation`` x s; sphere radius x mean(s); ellipsoid dimensions x |S R e_i|;
  cylinder radius x mean(|S R e_x|, |S R e_y|), length x |S R e_z|; torus radii x the cylinder radius
  factor (S = diag(s), R = ``xyz_body_rotation``);
- ``attached_geometry`` ``scale_factors`` x s (FrameGeometry is not attached geometry: unchanged);
- body ``mass_center`` x s; mass x sx sy sz unless ``preserve_mass_distribution``; inertia x s^2
  (x the mass factor) for uniform s, OpenSim's cylinder heuristic otherwise; then, with ``mass``,
  every mass and inertia x (mass / total mass);
- ``optimal_fiber_length``, ``tendon_slack_length``, ``resting_length``, ``slack_length`` of every
  force with a GeometryPath x (path length after / before), both in the default pose (not for
  RigidTendonMuscle, which OpenSim 4.6 does not rescale);
- CoordinateCouplerConstraint ``scale_factor`` x s_x of the dependent translational coordinate's
  parent body (OpenSim refuses non-uniform factors there, and so do we);
- EllipsoidJoint ``radii_x_y_z`` and ScapulothoracicJoint ``thoracic_ellipsoid_radii_x_y_z`` x s of
  the parent body, ``scapula_winging_axis_origin`` x (s_x, s_y) of the child body,
  ConstantCurvatureJoint ``length`` x s_y of the child body.
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
from lxml import etree

from ..errors import ConfigError, OsimcalWarning, UnsupportedComponentError
from ..kinematics.transforms import euler_xyz
from ..model.functions import FUNCTION_TAGS, LinearFunction, parse_function
from ..model.parse import component_path, model_from_tree, resolve_path
from ..model.types import GROUND
from ..model.xmlutil import child, elements, floats_of, text_of
from ..validate import check_mass, nonfinite
from .paths import force_paths, model_element, path_lengths

__all__ = ["scale_model", "uniform_only_bodies", "check_factors", "check_mass", "positive", "scale_inertia", "PATH_LENGTH_PROPERTIES", "NOT_LENGTH_SCALED"]

PATH_LENGTH_PROPERTIES = ("optimal_fiber_length", "tendon_slack_length", "resting_length", "slack_length")
"""Force properties OpenSim multiplies by the path-length ratio (muscles, ligaments, path springs)."""
NOT_LENGTH_SCALED = frozenset({"RigidTendonMuscle"})
"""Force types OpenSim 4.6 leaves unscaled although they have such properties (checked)."""

_SIGNIFICANT = np.finfo(float).eps ** 0.875  # SimTK::SignificantReal, isNumericallyEqual's tolerance
_TRANSLATION_AXES = {"translation1": (1.0, 0.0, 0.0), "translation2": (0.0, 1.0, 0.0), "translation3": (0.0, 0.0, 1.0)}


def check_factors(model, factors) -> dict:
    """{body index: (3,) factors} from {body name: (sx, sy, sz) or one number}; ConfigError naming
    the body for unknown names and factors that are not finite and > 0."""
    if not isinstance(factors, dict):
        raise ConfigError(f"scale factors must be a dict {{body name: (sx, sy, sz)}}, not {type(factors).__name__}")
    out = {}
    for name, value in factors.items():
        if name not in model.body_names:
            raise ConfigError(f"scale factors name an unknown body '{name}' (model '{model.name}' has {', '.join(model.body_names)})")
        try:
            s = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
        except (TypeError, ValueError):
            raise ConfigError(f"scale factors of body '{name}' must be 3 numbers, got {value!r}") from None
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ConfigError(f"scale factors of body '{name}' must be finite and > 0, got {tuple(float(v) for v in s)}")
        out[model.body_index(name)] = s
    return out


def positive(value, what: str, unit: str) -> float:
    """`value` as a float; ConfigError naming `what` unless it is a finite number > 0."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be a number of {unit}, got {value!r}") from None
    if not np.isfinite(number) or number <= 0:
        raise ConfigError(f"{what} must be finite and > 0 {unit}, got {value!r}")
    return number


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def _set(parent, tag: str, values, path=None) -> None:
    if nonfinite(values) is not None:
        raise ConfigError(f"{path or 'model'}:{parent.sourceline}: scaling {parent.get('name') or parent.tag} <{tag}> gives "
                          f"{_fmt(values)}: not finite (a value of the model is too large to scale)")
    node = child(parent, tag)
    if node is None:
        node = etree.SubElement(parent, tag)
    node.text = _fmt(values)


def _multiply(parent, tag: str, factor, path, default=None) -> None:
    """parent/<tag> *= factor (componentwise); absent values take `default` (skipped when None)."""
    node = child(parent, tag)
    if node is None or not (node.text or "").strip():
        if default is None:
            return
        values = np.asarray(default, dtype=float)
    else:
        values = floats_of(parent, tag, None, None, path)
    _set(parent, tag, values * factor, path)


def _wrap_function(holder, fn_el, factor: float, path=None) -> None:
    """Replace function element `fn_el` (a child of `holder`) by MultiplierFunction(factor, fn_el),
    or multiply its scale if it already is one."""
    if fn_el.tag == "MultiplierFunction":
        current = float((text_of(fn_el, "scale", "1") or "1").split()[0])
        _set(fn_el, "scale", current * factor, path)
        return
    mf = etree.Element("MultiplierFunction", **({"name": fn_el.get("name")} if fn_el.get("name") else {}))
    mf.tail, fn_el.tail = fn_el.tail, None
    holder.replace(fn_el, mf)
    etree.SubElement(mf, "function").append(fn_el)
    etree.SubElement(mf, "scale").text = repr(float(factor))


def _function_element(owner):
    """(holder, function element) of a TransformAxis or a MovingPathPoint *_location, or None."""
    for c in elements(owner):
        if c.tag in FUNCTION_TAGS:
            return owner, c
    for c in elements(owner):
        if c.tag == "function" and elements(c):
            return c, elements(c)[0]
    return None


def scale_inertia(mass: float, inertia, s, scale_mass: bool):
    """OpenSim's ``Body::scaleInertialProperties``: (new mass, new inertia (6,) Ixx Iyy Izz Ixy Ixz Iyz).

    Uniform s: inertia x s^2 (x sx sy sz when the mass is scaled). Otherwise the body is taken as
    a cylinder along its smallest moment: radius^2 = 2 I_a / m, length^2 = 12 (I_o - m r^2 / 4) / m
    (o: the first other axis), length x s_a, r^2 x the product of the two other factors, both
    transverse moments recomputed (equal), products x s_i s_j (x the mass factor).
    """
    s = np.asarray(s, dtype=float)
    I6 = np.asarray(inertia, dtype=float)
    msf = abs(s[0] * s[1] * s[2])
    new_mass = mass * msf if scale_mass else mass
    I = np.array([[I6[0], I6[3], I6[4]], [I6[3], I6[1], I6[5]], [I6[4], I6[5], I6[2]]])
    equal = lambda a, b: abs(a - b) <= max(abs(a), abs(b), 1.0) * _SIGNIFICANT  # noqa: E731
    if new_mass <= np.finfo(float).eps:
        I = I * 0.0
    elif equal(s[0], s[1]) and equal(s[1], s[2]):
        if scale_mass:
            I = I * msf
        I = I * (s[0] * s[0])
    else:
        d = np.diag(I)
        axis = (0 if d[0] <= d[2] else 2) if d[0] <= d[1] else (1 if d[1] <= d[2] else 2)
        term = 2.0 * I[axis, axis] / mass
        radius = np.sqrt(term) if term >= 0.0 else 0.0
        other = 1 if axis == 0 else 0
        term = 12.0 * (I[other, other] - 0.25 * mass * radius * radius) / mass
        length = (np.sqrt(term) if term >= 0.0 else 0.0) * s[axis]
        i, j = [k for k in range(3) if k != axis]
        rad_sqr = radius * s[i] * radius * s[j]
        transverse = new_mass * ((length * length / 12.0) + 0.25 * rad_sqr)
        products = I * np.outer(s, s) * (msf if scale_mass else 1.0)
        I = products
        I[axis, axis] = 0.5 * new_mass * rad_sqr
        I[i, i] = I[j, j] = transverse
    return new_mass, np.array([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])


def _in_4x_format(model):
    """`model`, or its 4.x conversion when it is an OpenSim 2.x/3.x document (said in one
    OsimcalWarning): OpenSim 4.6's ScaleTool also converts such a model on loading and writes the
    scaled one in the 4.x format."""
    from ..model.convert import model_4x

    converted = model_4x(model)
    if converted is not model:
        warnings.warn(f"{model.path or 'model'}: an OpenSim document of version {model.version}: scaled in its 4.x "
                      "conversion (as OpenSim 4.6 does), so the scaled model is written in the 4.x format",
                      OsimcalWarning, stacklevel=3)
    if child(model_element(converted.document), "JointSet") is None:
        raise UnsupportedComponentError(converted.path or "model", "scaling needs a model with a <JointSet>")
    return converted



def uniform_only_bodies(model) -> dict:
    """{body index: why} of the bodies OpenSim scales only uniformly: the parent of a joint whose
    translational coordinate a CoordinateCouplerConstraint drives (its scale_factor takes the
    parent's one factor; `_Rules.couplers`)."""
    out = {}
    for c in model.couplers:
        coordinate = model.coordinates[c.dependent]
        if coordinate.motion_type != "translational":
            continue
        joint = model.joints[model.joint_names.index(coordinate.joint)]
        if joint.parent != GROUND:
            out.setdefault(joint.parent, f"the parent of joint '{joint.name}', whose coordinate '{coordinate.name}' is driven "
                                         f"by CoordinateCouplerConstraint '{c.name}'")
    return out

class _Scaler:
    """Applies the value rules to one tree; `s_of(frame path)` is the factor of its base body."""

    def __init__(self, model, tree, scales: dict):
        self.model, self.path, self.scales = model, model.path, scales
        self.model_el = model_element(tree)

    def s_of(self, frame_path: str):
        frame = self.model.frames.get(frame_path)
        return None if frame is None or frame.body == GROUND else self.scales.get(frame.body)

    def socket_scale(self, el, tag: str = "socket_parent_frame"):
        socket = text_of(el, tag)
        return None if socket is None else self.s_of(resolve_path(component_path(el, self.model_el), socket))

    def frames(self) -> None:
        """Offset-frame translations, attached geometry and wrap objects of every frame."""
        bodies = elements(child(child(self.model_el, "BodySet"), "objects"))
        owners = [child(self.model_el, "Ground"), *bodies, *self.model_el.iter("PhysicalOffsetFrame")]
        for el in owners:
            if el is None:
                continue
            s = self.s_of(component_path(el, self.model_el)) if el.tag != "Ground" else None
            if s is None:
                continue
            if el.tag == "PhysicalOffsetFrame":
                _multiply(el, "translation", s, self.path)
            for geometry in elements(child(el, "attached_geometry")):
                _multiply(geometry, "scale_factors", s, self.path, default=(1.0, 1.0, 1.0))
            for wrap in elements(child(child(el, "WrapObjectSet"), "objects")):
                self.wrap_object(wrap, s)

    def wrap_object(self, wrap, s) -> None:
        _multiply(wrap, "translation", s, self.path, default=(0.0, 0.0, 0.0))
        R = euler_xyz(floats_of(wrap, "xyz_body_rotation", 3, [0, 0, 0], self.path))
        axis_scale = np.linalg.norm(R * s[:, None], axis=0)  # |S R e_i|, i = x, y, z
        if wrap.tag == "WrapSphere":
            _multiply(wrap, "radius", s.sum() / 3.0, self.path, default=0.05)
        elif wrap.tag == "WrapEllipsoid":
            _multiply(wrap, "dimensions", axis_scale, self.path, default=(1.0, 1.0, 1.0))
        elif wrap.tag == "WrapCylinder":
            _multiply(wrap, "radius", (axis_scale[0] + axis_scale[1]) * 0.5, self.path, default=1.0)
            _multiply(wrap, "length", axis_scale[2], self.path, default=1.0)
        elif wrap.tag == "WrapTorus":
            factor = (axis_scale[0] + axis_scale[1]) * 0.5
            _multiply(wrap, "inner_radius", factor, self.path, default=0.01)
            _multiply(wrap, "outer_radius", factor, self.path, default=0.05)

    def points(self) -> None:
        """Markers, stations and path points: location x s; moving points: wrapped functions."""
        for el in self.model_el.iter("Marker", "Station", "PathPoint", "ConditionalPathPoint", "MovingPathPoint"):
            s = self.socket_scale(el)
            if s is None:
                continue
            if el.tag != "MovingPathPoint":
                _multiply(el, "location", s, self.path)
                continue
            for k, axis in enumerate("xyz"):
                holder = child(el, f"{axis}_location")
                found = _function_element(holder) if holder is not None else None
                if found is not None:
                    _wrap_function(*found, s[k], self.path)

    def joint_shapes(self) -> None:
        """The shapes of the joints that have one, as OpenSim 4.6 scales them (measured): ellipsoid
        radii x s(parent body), the winging origin x s(child body) in x and y, the constant-
        curvature length x s_y(child body)."""
        for joint in elements(child(child(self.model_el, "JointSet"), "objects")):
            parent, child_s = self.socket_scale(joint), self.socket_scale(joint, "socket_child_frame")
            if joint.tag == "EllipsoidJoint" and parent is not None:
                _multiply(joint, "radii_x_y_z", parent, self.path, default=(1.0, 1.0, 1.0))
            elif joint.tag == "ScapulothoracicJoint":
                if parent is not None:
                    _multiply(joint, "thoracic_ellipsoid_radii_x_y_z", parent, self.path)
                if child_s is not None:
                    _multiply(joint, "scapula_winging_axis_origin", child_s[:2], self.path, default=(0.0, 0.0))
            elif joint.tag == "ConstantCurvatureJoint" and child_s is not None:
                _multiply(joint, "length", child_s[1], self.path, default=1.0)

    def joints(self) -> None:
        """CustomJoint translation functions x (axis as written) . s(parent body)."""
        self.joint_shapes()
        for joint in elements(child(child(self.model_el, "JointSet"), "objects")):
            if joint.tag != "CustomJoint":
                continue
            s = self.socket_scale(joint)
            spatial = child(joint, "SpatialTransform")
            if s is None or spatial is None:
                continue
            for ta in elements(spatial):
                if ta.tag != "TransformAxis" or ta.get("name") not in _TRANSLATION_AXES:
                    continue
                found = _function_element(ta)
                if found is None:
                    continue
                function = parse_function(found[1], self.path)
                if isinstance(function, LinearFunction) and function.is_identity:
                    continue  # a degree of freedom: OpenSim leaves it alone
                axis = floats_of(ta, "axis", 3, _TRANSLATION_AXES[ta.get("name")], self.path)
                _wrap_function(*found, float(axis @ s), self.path)

    def couplers(self) -> None:
        """CoordinateCouplerConstraint ``scale_factor`` x s_x of the parent body of the dependent
        coordinate's joint, when that coordinate is translational (OpenSim refuses non-uniform s)."""
        for c in elements(child(child(self.model_el, "ConstraintSet"), "objects")):
            if c.tag != "CoordinateCouplerConstraint":
                continue
            name = text_of(c, "dependent_coordinate_name")
            if name not in self.model.coordinate_names:
                continue
            coordinate = self.model.coordinates[self.model.coordinate_index(name)]
            if coordinate.motion_type != "translational":
                continue
            joint = self.model.joints[self.model.joint_names.index(coordinate.joint)]
            s = None if joint.parent == GROUND else self.scales.get(joint.parent)
            if s is None:
                continue
            if not (s[0] == s[1] == s[2]):
                raise ConfigError(f"body '{self.model.bodies[joint.parent].name}' needs one uniform scale factor: it is the parent of "
                                  f"joint '{joint.name}', whose coordinate '{name}' is driven by CoordinateCouplerConstraint "
                                  f"'{c.get('name')}' (OpenSim does not define non-uniform scaling there); got "
                                  f"{' / '.join(f'{v:.6g}' for v in s)}")
            _multiply(c, "scale_factor", s[0], self.path, default=1.0)

    def bodies(self, preserve_mass_distribution: bool, mass: float | None) -> None:
        """Centres of mass, masses and inertias; then every body x (mass / total) when given."""
        bodies = [b for b in elements(child(child(self.model_el, "BodySet"), "objects")) if b.tag == "Body"]
        for b in bodies:
            s = self.scales.get(self.model.body_index(b.get("name")))
            if s is None:
                continue
            _multiply(b, "mass_center", s, self.path)
            m = float(floats_of(b, "mass", 1, [0.0], self.path)[0])
            new_mass, inertia = scale_inertia(m, floats_of(b, "inertia", 6, [0] * 6, self.path), s, not preserve_mass_distribution)
            _set(b, "mass", new_mass, self.path)
            if child(b, "inertia") is not None or np.any(inertia):
                _set(b, "inertia", inertia, self.path)
        if mass is None:
            return
        total = sum(float(floats_of(b, "mass", 1, [0.0], self.path)[0]) for b in bodies)
        if total <= 0:
            raise ConfigError(f"model '{self.model.name}' has no mass, so it cannot be scaled to {mass} kg")
        factor = mass / total
        for b in bodies:
            _multiply(b, "mass", factor, self.path)
            _multiply(b, "inertia", factor, self.path)


def scale_model(model, factors: dict, *, mass=None, preserve_mass_distribution: bool = False):
    """A new `Model`: `model` scaled by per-body factors as OpenSim 4.6's ScaleTool does.

    Parameters
    ----------
    model : a `Model` (not modified); a 2.x/3.x one is scaled in its 4.x conversion.
    factors : {body name: (sx, sy, sz) or one number}; bodies absent are not scaled.
    mass : subject mass in kg: every body's mass and inertia are then multiplied by
        mass / (total mass after scaling). None keeps the scaled masses.
    preserve_mass_distribution : do not scale body masses by sx sy sz.

    Raises ConfigError (unknown body, factor <= 0 or NaN, mass <= 0) before anything is done.
    Warns (OsimcalWarning) naming the forces whose path length over a wrap object osimcal cannot
    reproduce exactly (their fibre/tendon lengths are then scaled by the wrap-free ratio).
    """
    scales = check_factors(model, factors)
    mass = check_mass(mass)
    model = _in_4x_format(model)
    before = path_lengths(model)
    tree = copy.deepcopy(model.document)
    scaler = _Scaler(model, tree, scales)
    scaler.frames()
    scaler.points()
    scaler.joints()
    scaler.couplers()
    scaler.bodies(preserve_mass_distribution, mass)
    scaled = model_from_tree(tree, model.path)
    paths = force_paths(scaled)
    after = path_lengths(scaled, paths)
    for fp in paths:
        old = before.get(fp.name, 0.0)
        if old > 0.0 and fp.tag not in NOT_LENGTH_SCALED:
            ratio = after[fp.name] / old
            for prop in PATH_LENGTH_PROPERTIES:
                _multiply(fp.element, prop, ratio, model.path)
    inexact = sorted(set(before[None]) | set(after[None]))
    if inexact:
        warnings.warn(f"path lengths over wrap objects are not reproduced exactly for {', '.join(inexact)}: "
                      "their fibre and tendon lengths are scaled by the wrap-free length ratio", OsimcalWarning, stacklevel=2)
    return scaled
