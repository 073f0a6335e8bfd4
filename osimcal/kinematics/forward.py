"""Forward kinematics and analytic Jacobians, vectorised over frames.

Shapes: coordinates q (N, n_coordinates) in radians / metres; body poses X_G_B (N, B, 4, 4);
marker positions (N, M, 3) in metres; marker Jacobians (N, M, 3, n_independent) with respect to
the independent coordinates (`Model.independent`: those no coupler constraint drives).

Every joint is a spatial transform of three body-fixed rotations and three translations
expressed in the parent offset frame F (see `osimcal.model.types.Joint`):
``X_F_M = [R1 R2 R3, t]`` and ``X_G_B = X_G_P @ X_P_F @ X_F_M @ inv(X_B_M)``.

The Jacobian uses, per joint axis, its motion generator in ground: an angular part w and a
linear part v such that any point x fixed on a descendant body moves as ``w x x + v`` per unit
of axis value. Summed along the tree (times d axis value / d independent coordinate), they give
each body's spatial Jacobian, and a marker's Jacobian is ``W_b x x_m + V_b``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .curvature import arc_end, arc_end_derivative
from .transforms import axis_rotation, invert, skew

__all__ = [
    "apply_couplers",
    "coupling_jacobian",
    "body_transforms",
    "marker_arrays",
    "marker_positions",
    "marker_jacobian",
    "KinematicState",
    "kinematic_state",
    "winging_rotation",
]


def _as_frames(model, q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[None, :]
    if q.ndim != 2 or q.shape[1] != len(model.coordinates):
        raise ValueError(f"expected coordinates of shape (N, {len(model.coordinates)}), got {q.shape}")
    return q


def apply_couplers(model, q) -> np.ndarray:
    """Copy of q (N, n_coordinates) with coupled (dependent) coordinates set by their constraints."""
    q = np.array(_as_frames(model, q), dtype=float)
    for c in model.couplers:
        q[:, c.dependent] = c.scale_factor * c.function(q[:, c.independent])
    return q


def coupling_jacobian(model, q) -> np.ndarray:
    """d q / d q_independent, shape (N, n_coordinates, n_independent), at coupled q (N, n)."""
    n_frames, n = q.shape
    independent = model.independent
    D = np.zeros((n_frames, n, independent.size))
    D[:, independent, np.arange(independent.size)] = 1.0
    for c in model.couplers:
        D[:, c.dependent, :] = (c.scale_factor * c.function.deriv(q[:, c.independent]))[:, None] * D[:, c.independent, :]
    return D


@dataclass(frozen=True, eq=False)
class KinematicState:
    """Poses and (optionally) spatial Jacobians of all bodies for N frames.

    R, p : (N, B + 1, 3, 3) and (N, B + 1, 3): rotation and origin of each body in ground; the
        last entry is the ground (identity), so that index -1 (GROUND) addresses it.
    W, V : (N, B + 1, n_independent, 3) angular and linear Jacobian parts per body (ground last,
        zero), or None when not requested: a point x fixed on body b moves as W_b x x + V_b.
    q : the coupled coordinates (N, n_coordinates).
    """

    R: np.ndarray
    p: np.ndarray
    q: np.ndarray
    W: np.ndarray | None = None
    V: np.ndarray | None = None

    @property
    def poses(self) -> np.ndarray:
        """X_G_B (N, B + 1, 4, 4)."""
        X = np.zeros(self.R.shape[:2] + (4, 4))
        X[..., :3, :3] = self.R
        X[..., :3, 3] = self.p
        X[..., 3, 3] = 1.0
        return X


@dataclass(frozen=True, eq=False)
class _Rotation:
    """A coordinate-driven rotation: R = P + Q cos(v) + S sin(v) for the unit axis."""

    coordinate: int
    function: object  # None for the identity LinearFunction(1, 0)
    axis: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    S: np.ndarray


@dataclass(frozen=True, eq=False)
class _JointPlan:
    """How `kinematic_state` evaluates one joint (`build_plan`): its parent body, ops and offsets."""

    parent: int
    ops: tuple  # _Rotation or fixed (3, 3) rotation matrices, in order
    t_fixed: np.ndarray | None  # None: zero
    translations: tuple  # (coordinate, function or None, axis)
    radii: np.ndarray | None
    winging: _Rotation | None  # a last rotation about an axis through `winging_origin`
    winging_origin: np.ndarray | None
    curve_length: float | None  # the origin ends a bent segment along the y axis
    R_P_F: np.ndarray | None  # None: identity / zero, skipped
    p_P_F: np.ndarray | None
    R_M_B: np.ndarray | None
    p_M_B: np.ndarray | None


def _unless_identity(R):
    """None for an exact identity rotation (its products are skipped), else a copy."""
    return None if np.array_equal(R, np.eye(3)) else np.array(R)


def _unless_zero(p):
    return None if not np.any(p) else np.array(p)


def build_plan(model) -> tuple:
    """Per-joint evaluation plans (constant axes folded, identity functions skipped), and for
    each coordinate the independent columns it depends on."""
    from ..model.functions import LinearFunction

    plans = []
    for joint in model.joints:
        ops, t_fixed, translations = [], np.zeros(3), []
        for ax in joint.axes:
            identity = isinstance(ax.function, LinearFunction) and ax.function.is_identity
            constant = float(np.asarray(ax.function(np.zeros(1)))[0]) if ax.coordinate < 0 else None
            if ax.kind == "rotation":
                if constant is not None:
                    if constant != 0.0:
                        ops.append(axis_rotation(ax.axis, constant))
                    continue
                P = np.outer(ax.axis, ax.axis)
                ops.append(_Rotation(ax.coordinate, None if identity else ax.function, ax.axis, P, np.eye(3) - P, skew(ax.axis)))
            elif constant is not None:
                t_fixed = t_fixed + constant * ax.axis
            else:
                translations.append((ax.coordinate, None if identity else ax.function, ax.axis))
        merged = []
        for op in ops:  # fold consecutive fixed rotations
            if merged and not isinstance(op, _Rotation) and not isinstance(merged[-1], _Rotation):
                merged[-1] = merged[-1] @ op
            else:
                merged.append(op)
        winging = merged.pop() if joint.winging_origin is not None else None
        X_M_B = invert(joint.X_B_M)
        plans.append(_JointPlan(joint.parent, tuple(merged), _unless_zero(t_fixed), tuple(translations), joint.ellipsoid_radii,
                                winging, joint.winging_origin, joint.curve_length,
                                _unless_identity(joint.X_P_F[:3, :3]), _unless_zero(joint.X_P_F[:3, 3]),
                                _unless_identity(X_M_B[:3, :3]), _unless_zero(X_M_B[:3, 3])))
    position = {c: k for k, c in enumerate(model.independent)}
    columns = {c: (position[c],) for c in position}
    for cp in model.couplers:
        columns[cp.dependent] = columns.get(cp.independent, ())
    return tuple(plans), columns


def _mv(R, v):
    """R (..., 3, 3) times v (..., 3)."""
    return R @ v if v.ndim == 1 else (R @ v[..., None])[..., 0]


def _plus(a, b):
    """a + b, where a may be None (zero)."""
    return b if a is None else a + b


def cross(a, b):
    """Cross product along the last axis (a faster np.cross for (..., 3) arrays)."""
    if a.shape != b.shape:
        a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _axis_value(function, x, jacobian: bool):
    """(value, slope) of an axis function at coordinate values x (N,): slope None for the
    identity (function None) or without `jacobian`; a spline is located once for both."""
    if function is None:
        return x, None
    if jacobian:
        return function.value_and_slope(x)
    return function(x), None


def _rotation(op: _Rotation, value) -> np.ndarray:
    """(N, 3, 3) rotation of a coordinate-driven axis turned by `value` (N,) rad."""
    return op.P + op.Q * np.cos(value)[:, None, None] + op.S * np.sin(value)[:, None, None]


def winging_rotation(model, joint: int, q) -> np.ndarray:
    """(N, 3, 3) the winging rotation of the ScapulothoracicJoint `joint` (index) at coordinates q
    (N, n_coordinates, couplers applied): the frame after it in the frame before it."""
    op = model.kinematic_plan[0][joint].winging
    return _rotation(op, _axis_value(op.function, np.asarray(q)[:, op.coordinate], False)[0])


def _joint_rotation(plan, q, jacobian):
    """R_F_M (N, 3, 3) or (3, 3), and for each coordinate rotation its op, axis in F and slope."""
    R_F_M = None
    axes = []
    for op in plan.ops:
        if isinstance(op, _Rotation):
            value, slope = _axis_value(op.function, q[:, op.coordinate], jacobian)
            if jacobian:
                axes.append((op, op.axis if R_F_M is None else _mv(R_F_M, op.axis), slope))
            Rv = _rotation(op, value)
        else:
            Rv = op
        R_F_M = Rv if R_F_M is None else R_F_M @ Rv
    return (np.eye(3) if R_F_M is None else R_F_M), axes


def kinematic_state(model, q, *, jacobian: bool = False, couple: bool = True, accumulate: bool = True) -> KinematicState:
    """Body poses for coordinates q (N, n_coordinates); with `jacobian`, body Jacobians too.

    accumulate=False: each body's W, V hold only its own joint's axes (its Jacobian is their
    sum over the body and its ancestors)."""
    q = apply_couplers(model, q) if couple else _as_frames(model, q)
    plans, columns = model.kinematic_plan
    n_frames, n_bodies = q.shape[0], len(model.bodies)
    R_all = np.empty((n_frames, n_bodies + 1, 3, 3))
    p_all = np.empty((n_frames, n_bodies + 1, 3))
    R_all[:, -1] = np.eye(3)
    p_all[:, -1] = 0.0
    W = V = D = None
    if jacobian:
        n_ind = model.independent.size
        W = np.zeros((n_frames, n_bodies + 1, n_ind, 3))
        V = np.zeros((n_frames, n_bodies + 1, n_ind, 3))
        if model.couplers:  # d q / d q_independent of the coupled coordinates (the others' is 1 on their own column)
            full = coupling_jacobian(model, q)
            D = {c.dependent: full[:, c.dependent] for c in model.couplers}
    for b, plan in enumerate(plans):
        R_F_M, rotation_axes = _joint_rotation(plan, q, jacobian)
        t = plan.t_fixed  # (3,), (N, 3) or None for zero
        translation_slopes = []
        for c, function, axis in plan.translations:
            value, slope = _axis_value(function, q[:, c], jacobian)
            translation_slopes.append(slope)
            t = _plus(t, value[:, None] * axis)
        z_M = np.broadcast_to(R_F_M, (n_frames, 3, 3))[:, :, 2] if plan.radii is not None else None
        if plan.radii is not None:
            t = _plus(t, plan.radii * z_M)
        y_M = np.broadcast_to(R_F_M, (n_frames, 3, 3))[:, :, 1] if plan.curve_length is not None else None
        if plan.curve_length is not None:
            t = _plus(t, arc_end(y_M, plan.curve_length))
        R_G_P, p_G_P = R_all[:, plan.parent], p_all[:, plan.parent]
        R_G_F = R_G_P if plan.R_P_F is None else R_G_P @ plan.R_P_F
        p_G_F = p_G_P if plan.p_P_F is None else _mv(R_G_P, plan.p_P_F) + p_G_P
        R_G_M = R_G_F @ R_F_M
        p_G_M = p_G_F if t is None else _mv(R_G_F, t) + p_G_F
        p_G_E = p_G_M  # the point the joint's rotations turn about (before any winging)
        if plan.winging is not None:
            winging_value, winging_slope = _axis_value(plan.winging.function, q[:, plan.winging.coordinate], jacobian)
            R_G_E, R_w = R_G_M, _rotation(plan.winging, winging_value)
            R_G_M = R_G_E @ R_w
            p_G_M = p_G_E + _mv(R_G_E, plan.winging_origin - _mv(R_w, plan.winging_origin))
        R_all[:, b] = R_G_M if plan.R_M_B is None else R_G_M @ plan.R_M_B
        p_all[:, b] = p_G_M if plan.p_M_B is None else _mv(R_G_M, plan.p_M_B) + p_G_M
        if not jacobian:
            continue
        if accumulate:
            W[:, b] = W[:, plan.parent]
            V[:, b] = V[:, plan.parent]
        for op, axis_F, slope in rotation_axes:
            w = _mv(R_G_F, axis_F)
            linear = -cross(w, p_G_E)
            if plan.radii is not None:
                linear = linear + _mv(R_G_F, plan.radii * cross(axis_F, z_M))
            if plan.curve_length is not None:
                linear = linear + _mv(R_G_F, arc_end_derivative(y_M, cross(axis_F, y_M), plan.curve_length))
            _accumulate(W[:, b], V[:, b], w, linear, op.coordinate, slope, columns, D)
        for (c, _, axis), slope in zip(plan.translations, translation_slopes):
            _accumulate(W[:, b], V[:, b], None, _mv(R_G_F, axis), c, slope, columns, D)
        if plan.winging is not None:
            w = _mv(R_G_E, plan.winging.axis)
            pivot = p_G_E + _mv(R_G_E, plan.winging_origin)
            _accumulate(W[:, b], V[:, b], w, -cross(w, pivot), plan.winging.coordinate, winging_slope, columns, D)
    return KinematicState(R_all, p_all, q, W, V)


def _accumulate(W_b, V_b, w, linear, coordinate, slope, columns, D):
    """Add one axis' generator times d value / d q_independent to a body's Jacobian (N, n_ind, 3).

    slope : d axis value / d coordinate (N,), None for 1. D : None, or {coupled coordinate:
    d q / d q_independent (N, n_ind)}."""
    coupled = None if D is None else D.get(coordinate)
    for k in columns.get(coordinate, ()):
        factor = slope
        if coupled is not None:
            factor = coupled[:, k] if factor is None else factor * coupled[:, k]
        if factor is None:
            if w is not None:
                W_b[:, k] += w
            V_b[:, k] += linear
        else:
            if w is not None:
                W_b[:, k] += factor[:, None] * w
            V_b[:, k] += factor[:, None] * linear


def body_transforms(model, q) -> np.ndarray:
    """Poses of all bodies in ground, X_G_B (N, B, 4, 4)."""
    return kinematic_state(model, q).poses[:, :-1]


def marker_arrays(model, markers=None) -> tuple:
    """(bodies (M,), locations in their bodies (M, 3) in m) of the model's markers, or of those
    at the indices `markers`."""
    chosen = model.markers if markers is None else [model.markers[k] for k in markers]
    bodies = np.array([m.body for m in chosen], dtype=int)
    local = np.array([m.location_in_body for m in chosen], dtype=float).reshape(-1, 3)
    return bodies, local


def markers_from_state(state: KinematicState, bodies, local) -> np.ndarray:
    """Ground positions (N, M, 3) of points `local` (M, 3) fixed on `bodies` (M,)."""
    return np.einsum("nmij,mj->nmi", state.R[:, bodies], local) + state.p[:, bodies]


def marker_positions(model, q) -> np.ndarray:
    """Model marker positions in ground (N, M, 3), in `model.markers` order."""
    bodies, local = marker_arrays(model)
    return markers_from_state(kinematic_state(model, q), bodies, local)


def point_jacobian(state: KinematicState, bodies, positions) -> np.ndarray:
    """d position / d q_independent (N, M, 3, n_ind) of ground points `positions` (N, M, 3) on `bodies`."""
    W = state.W[:, bodies]  # (N, M, n_ind, 3)
    J = cross(W, positions[:, :, None, :]) + state.V[:, bodies]
    return np.swapaxes(J, -1, -2)


def marker_jacobian(model, q, *, chunk: int = 256):
    """Marker positions (N, M, 3) and their Jacobian (N, M, 3, n_independent).

    Frames are processed `chunk` at a time so the intermediate arrays stay small."""
    q = _as_frames(model, q)
    bodies, local = marker_arrays(model)
    n_ind = model.independent.size
    x = np.empty((q.shape[0], len(bodies), 3))
    J = np.empty((q.shape[0], len(bodies), 3, n_ind))
    for start in range(0, q.shape[0], chunk):
        part = slice(start, start + chunk)
        state = kinematic_state(model, q[part], jacobian=True)
        x[part] = markers_from_state(state, bodies, local)
        J[part] = point_jacobian(state, bodies, x[part])
    return x, J
