"""Segment length factors and marker displacements acting on a model's kinematics.

A segment's length factor k_b scales the segment isotropically about its proximal joint: the
offsets of its child joints (parent-side offset frames and the translation functions of those
joints), the child-side offset of its own joint, its markers, offset frames and centre of mass.
This is OpenSim's scaling rule with equal factors on the three axes, so the calibrated model
written through `osimcal.scaling` has the same kinematics as the one used here.

A marker's displacement d_m (metres, in its body's frame, before the scaling) moves its location
to k_b (l_m + d_m) (a marker on a rotated offset frame is scaled in that frame's axes, as OpenSim
does: `marker_map`).

Factors may also differ per body axis (k_b = (kx, ky, kz) in the body's frame, OpenSim's
non-uniform scaling: offsets and marker locations scaled componentwise, translation functions
by axis . k_parent; an offset frame on a rotated offset frame has its own translation scaled in
its parent frame's axes, as OpenSim does, through `Frame.scaling`). Factors are given as (B,)
(isotropic) or (B, 3).

For fixed coordinates, marker positions are linear in the factors:

    x_m = A0_m + sum_(c, a) k_(c, a) A_(m, c, a) + R_G_b(m) (k_b(m) * d_m)

which `LinearGeometry` evaluates (with its Jacobian) for stage 1 of the calibration.
"""

from __future__ import annotations

import dataclasses
import weakref
from dataclasses import dataclass

import numpy as np

from ..kinematics.curvature import arc_end
from ..kinematics.forward import kinematic_state, winging_rotation
from ..model.functions import LinearFunction, MultiplierFunction
from ..model.types import GROUND, Frame, Marker, readonly

__all__ = ["scaled_model", "LinearGeometry", "linear_geometry", "segment_lengths", "segment_length_jacobian", "per_axis",
           "location_in_frame"]


def _is_dof(function) -> bool:
    return isinstance(function, LinearFunction) and function.is_identity


def per_axis(k, n_bodies: int) -> np.ndarray:
    """Factors as (B, 3): isotropic (B,) factors repeated on the three axes."""
    k = np.asarray(k, dtype=float)
    return np.repeat(k[:, None], 3, axis=1) if k.ndim == 1 else k.reshape(n_bodies, 3)


def coupled_translations(model) -> frozenset:
    """Translational coordinates a CoordinateCouplerConstraint drives: OpenSim's scaling multiplies
    their coupler's scale_factor by the x factor of their joint's parent body, so unlike free
    translations they scale with the parent (leg39's and gait2392's knee translations)."""
    return frozenset(c.dependent for c in model.couplers if model.coordinates[c.dependent].motion_type == "translational")


def _scales_with_parent(ax, coupled) -> bool:
    """Whether a translation axis's value is scaled by its parent body's factors."""
    return not _is_dof(ax.function) or ax.coordinate in coupled


def _scaled_couplers(model, factor) -> tuple:
    coupled = coupled_translations(model)
    out = []
    for c in model.couplers:
        if c.dependent in coupled:
            parent = model.joints[model.joint_names.index(model.coordinates[c.dependent].joint)].parent
            c = dataclasses.replace(c, scale_factor=c.scale_factor * float(factor(parent)[0]))
        out.append(c)
    return tuple(out)


def _scaled_translation_axes(joint, s_parent):
    axes = []
    for ax in joint.axes:
        scale = float(ax.axis @ s_parent)
        if ax.kind == "translation" and not _is_dof(ax.function) and scale != 1.0:
            if isinstance(ax.function, MultiplierFunction):
                function = MultiplierFunction(ax.function.function, ax.function.scale * scale)
            else:
                function = MultiplierFunction(ax.function, scale)
            ax = dataclasses.replace(ax, function=function)
        axes.append(ax)
    return tuple(axes)


def _scaled_shape(joint, s_parent, s_child) -> dict:
    """The joint-shape fields scaled as `osimcal.scaling.rules` scales them: ellipsoid radii by the
    parent's factors, the scapula's winging origin by the child's (x, y), the bent length of a
    ConstantCurvatureJoint by the child's y."""
    out = {}
    if joint.ellipsoid_radii is not None:
        out["ellipsoid_radii"] = readonly(joint.ellipsoid_radii * s_parent)
    if joint.winging_origin is not None:
        out["winging_origin"] = readonly(joint.winging_origin * np.array([s_child[0], s_child[1], 1.0]))
    if joint.curve_length is not None:
        out["curve_length"] = joint.curve_length * float(s_child[1])
    return out


def translation_map(model, path: str, X_B_F) -> np.ndarray:
    """(3, 3) T: the translation of the frame at `path` (pose X_B_F in its body) once its body is
    scaled by s is T @ s (`Frame.scaling`: each offset frame of a chain scaled in its parent's
    axes, as OpenSim does); diag(translation) for a frame the model does not describe so."""
    frame = model.frames.get(path)
    t = np.asarray(X_B_F)[:3, 3]
    if frame is None or frame.scaling is None or not np.allclose(frame.scaling.sum(axis=1), t, rtol=0, atol=1e-12):
        return np.diag(t)
    return frame.scaling


def marker_map(model, marker) -> np.ndarray:
    """(3, 3) M: the marker's location in its body once the body is scaled by s is M @ s, as
    OpenSim scales it: its location componentwise in its frame, the frame by `translation_map`
    (diag(location) for a marker on its body)."""
    frame = model.frames.get(marker.frame)
    if frame is None:
        return np.diag(marker.location_in_body)
    M = translation_map(model, marker.frame, frame.X_B_F) + frame.X_B_F[:3, :3] * marker.location
    return M if np.allclose(M.sum(axis=1), marker.location_in_body, rtol=0, atol=1e-12) else np.diag(marker.location_in_body)


@dataclass(frozen=True)
class ScalingMaps:
    """A model's scaling rule as matrices (each translation or location once its body is scaled by
    s (3,) is map @ s): parent (J, 3, 3) and child (J, 3, 3) of each joint's frames in its parent
    and child body, frames {path: (3, 3)} of the offset frames, markers (M, 3, 3)."""

    parent: np.ndarray
    child: np.ndarray
    frames: dict
    markers: np.ndarray


_MAPS = weakref.WeakKeyDictionary()  # a memo: a model is immutable, and its maps follow from it alone


def scaling_maps(model) -> ScalingMaps:
    """The `ScalingMaps` of `model` (`translation_map`, `marker_map`), computed once per model: the
    calibration's stages rebuild the geometry of one model at new poses hundreds of times."""
    maps = _MAPS.get(model)
    if maps is None:
        joints = model.joints
        maps = ScalingMaps(np.array([translation_map(model, j.parent_frame, j.X_P_F) for j in joints]).reshape(-1, 3, 3),
                           np.array([translation_map(model, j.child_frame, j.X_B_M) for j in joints]).reshape(-1, 3, 3),
                           {path: translation_map(model, path, f.X_B_F) for path, f in model.frames.items()},
                           np.array([marker_map(model, m) for m in model.markers]).reshape(-1, 3, 3))
        _MAPS[model] = maps
    return maps


def location_in_frame(X_B_F, in_body) -> np.ndarray:
    """(3,) a point given in a body's frame (m), in its offset frame F (pose X_B_F in the body)."""
    return X_B_F[:3, :3].T @ (np.asarray(in_body) - X_B_F[:3, 3])


def scaled_model(model, k, d=None):
    """The model with segment factors k ((B,) or (B, 3)) and marker displacements d (M, 3).

    The returned model shares the source's XML document (it is for kinematics only; write
    calibrated models through `osimcal.calibration.output`).
    """
    k = per_axis(k, len(model.bodies))
    factor = lambda b: np.ones(3) if b == GROUND else k[b]  # noqa: E731
    maps = scaling_maps(model)
    joints = []
    for j, joint in enumerate(model.joints):
        X_P_F = np.array(joint.X_P_F)
        X_P_F[:3, 3] = maps.parent[j] @ factor(joint.parent)
        X_B_M = np.array(joint.X_B_M)
        X_B_M[:3, 3] = maps.child[j] @ factor(joint.child)
        joints.append(dataclasses.replace(joint, X_P_F=readonly(X_P_F), X_B_M=readonly(X_B_M),
                                          axes=_scaled_translation_axes(joint, factor(joint.parent)),
                                          **_scaled_shape(joint, factor(joint.parent), factor(joint.child))))
    frames = {}
    for path, f in model.frames.items():
        X, T = np.array(f.X_B_F), maps.frames[path]
        X[:3, 3] = T @ factor(f.body)
        frames[path] = Frame(f.path, f.body, readonly(X), readonly(T * factor(f.body)))
    markers = []
    for i, m in enumerate(model.markers):
        in_body = maps.markers[i] @ factor(m.body) + factor(m.body) * (0.0 if d is None else d[i])
        location = location_in_frame(frames[m.frame].X_B_F, in_body)
        markers.append(Marker(m.name, m.frame, m.body, readonly(location), readonly(in_body), m.fixed, m.line))
    bodies = tuple(dataclasses.replace(b, mass_center=readonly(factor(i) * b.mass_center)) for i, b in enumerate(model.bodies))
    return dataclasses.replace(model, joints=tuple(joints), markers=tuple(markers), frames=frames, bodies=bodies,
                               couplers=_scaled_couplers(model, factor))


@dataclass(frozen=True)
class LinearGeometry:
    """Marker positions of fixed poses as a linear function of the segment factors.

    A0 : (F, M, 3) the part no factor scales; A : (F, M, 3, B, 3) the part each body's factor
    on each of its axes scales (including the marker's own reference location); R : (F, M, 3, 3)
    the rotation of each marker's body in ground (a displacement d moves the marker by R (k_b * d)).
    """

    A0: np.ndarray
    A: np.ndarray
    R: np.ndarray
    marker_bodies: np.ndarray

    def positions(self, k, d) -> np.ndarray:
        """(F, M, 3) for factors k ((B,) or (B, 3)) and displacements d (M, 3)."""
        k = per_axis(k, self.A.shape[3])
        kb = np.where(self.marker_bodies[:, None] >= 0, k[self.marker_bodies], 1.0)
        return self.A0 + np.einsum("fmiba,ba->fmi", self.A, k) + np.einsum("fmij,mj->fmi", self.R, kb * d)


def linear_geometry(model, q) -> LinearGeometry:
    """The decomposition of the marker positions of model at coordinates q (F, n_coordinates)."""
    state = kinematic_state(model, q)
    q = state.q
    F, B, M = q.shape[0], len(model.bodies), len(model.markers)
    R, p = state.R, state.p  # ground last
    # Per body: the pieces of its origin's position, by which body axis factor scales them.
    origin_A = np.zeros((F, B + 1, 3, B, 3))
    origin_0 = np.zeros((F, B + 1, 3))
    coupled = coupled_translations(model)
    maps = scaling_maps(model)
    for b, joint in enumerate(model.joints):
        P = joint.parent
        R_G_F = R[:, P] @ joint.X_P_F[:3, :3]
        scaled = R[:, P] @ maps.parent[b]  # (F, 3, 3): column a is the piece axis a scales
        unscaled = np.zeros((F, 3))
        for ax in joint.axes:
            if ax.kind != "translation":
                continue
            value = q[:, ax.coordinate] if ax.coordinate >= 0 else np.zeros(F)
            v = np.broadcast_to(ax.function(value), (F,))
            piece = np.einsum("fij,j->fi", R_G_F, ax.axis) * v[:, None]
            if not _scales_with_parent(ax, coupled):
                unscaled += piece
            elif _is_dof(ax.function):
                scaled = scaled + piece[:, :, None] * np.eye(3)[0]  # a coupled translation: by k_parent,x
            else:
                scaled = scaled + piece[:, :, None] * ax.axis  # scaled by axis . k_parent
        child_piece = -(R[:, b] @ maps.child[b])  # (F, 3, 3)
        if joint.ellipsoid_radii is not None:
            ellipsoid, winging = _shape_pieces(model, b, joint, q, R_G_F, R[:, b])
            scaled = scaled + ellipsoid
            child_piece = child_piece + winging
        if joint.curve_length is not None:
            child_piece[:, :, 1] += _arc(joint, R_G_F, R[:, b])
        origin_A[:, b] = origin_A[:, P]
        origin_0[:, b] = origin_0[:, P] + unscaled
        if P != GROUND:
            origin_A[:, b, :, P, :] += scaled
        else:
            origin_0[:, b] += scaled.sum(axis=2)
        origin_A[:, b, :, b, :] += child_piece
    bodies = np.array([m.body for m in model.markers], dtype=int)
    local = np.array([m.location_in_body for m in model.markers]).reshape(M, 3)
    A = origin_A[:, bodies].copy()
    A0 = origin_0[:, bodies].copy()
    own = np.einsum("fmij,mja->fmia", R[:, bodies], maps.markers)  # (F, M, 3, 3): column a is the piece axis a scales
    for m in range(M):
        if bodies[m] != GROUND:
            A[:, m, :, bodies[m], :] += own[:, m]
        else:
            A0[:, m] += own[:, m].sum(axis=2)
    check = A0 + A.sum(axis=(3, 4))
    expected = np.einsum("fmij,mj->fmi", R[:, bodies], local) + p[:, bodies]
    if not np.allclose(check, expected, atol=1e-9):
        raise AssertionError("internal: linear geometry does not reproduce the forward kinematics")
    return LinearGeometry(A0, A, R[:, bodies], bodies)


def _shape_pieces(model, b, joint, q, R_G_F, R_G_B):
    """(ellipsoid, winging) (F, 3, 3) of an EllipsoidJoint or ScapulothoracicJoint `b`: column a is
    the piece of the child's origin that the parent's (ellipsoid radii) or the child's (winging
    origin) factor on axis a scales. The origin sits at radii * z_E on the ellipsoid (z_E the joint
    frame's z axis before any winging, in F), and the winging turns it about w0: + R_G_E (I - R_w) w0."""
    R_G_M = R_G_B @ joint.X_B_M[:3, :3]
    R_w = winging_rotation(model, b, q) if joint.winging_origin is not None else np.eye(3)
    R_G_E = R_G_M @ np.swapaxes(R_w, -1, -2)
    z_E = np.einsum("fji,fj->fi", R_G_F, R_G_E[:, :, 2])  # (F, 3) in F
    ellipsoid = R_G_F * (joint.ellipsoid_radii * z_E)[:, None, :]
    winging = np.zeros_like(ellipsoid)
    if joint.winging_origin is not None:
        winging = (R_G_E - R_G_E @ R_w) * joint.winging_origin
    return ellipsoid, winging


def _arc(joint, R_G_F, R_G_B) -> np.ndarray:
    """(F, 3) in ground: the end of a ConstantCurvatureJoint's bent segment, which the child's
    factor on y scales (the segment bends along the joint frame's y axis, in F)."""
    y_M = np.einsum("fji,fj->fi", R_G_F, (R_G_B @ joint.X_B_M[:3, :3])[:, :, 1])
    return np.einsum("fij,fj->fi", R_G_F, arc_end(y_M, joint.curve_length))


def _length_vectors(model):
    """[(name 'parent->child', parent index, V (3, 3))], in the default pose: the vector in the
    parent's frame from its proximal joint centre to the child's joint centre, once the parent is
    scaled by s (3,), is V @ s (the joint frames by `translation_map`, the rest componentwise)."""
    out = []
    q0 = model.default_q
    coupled = coupled_translations(model)
    maps = scaling_maps(model)
    shaped = any(j.ellipsoid_radii is not None or j.curve_length is not None for j in model.joints)
    state = kinematic_state(model, q0[None]) if shaped else None
    for b, joint in enumerate(model.joints):
        P = joint.parent
        if P == GROUND:
            continue
        distal = joint.X_P_F[:3, 3] + joint.X_P_F[:3, :3] @ _translation_at(joint, q0, coupled)
        if joint.ellipsoid_radii is not None:  # the child's origin on the ellipsoid (and winged), in the parent's frame
            R_G_P = state.R[:, P]
            pieces = _shape_pieces(model, b, joint, state.q, R_G_P @ joint.X_P_F[:3, :3], state.R[:, b])
            distal = distal + R_G_P[0].T @ (pieces[0] + pieces[1])[0].sum(axis=1)
        if joint.curve_length is not None:  # the end of its bent segment, in the parent's frame
            R_G_P = state.R[:, P]
            distal = distal + R_G_P[0].T @ _arc(joint, R_G_P @ joint.X_P_F[:3, :3], state.R[:, b])[0]
        frames = maps.parent[b] - maps.child[model.bodies[P].joint]
        V = frames + np.diag(distal - joint.X_P_F[:3, 3])
        out.append((f"{model.bodies[P].name}->{model.bodies[joint.child].name}", P, V))
    return out


def segment_lengths(model, k=None) -> dict:
    """Distances (m) between each body's proximal joint centre and its child joints' centres
    in the default pose of the translation functions, scaled by the body's factors
    (per-axis factors: componentwise in the body's frame, and each offset frame in its parent's).

    Keys are 'parent->child' body names.
    """
    k = np.ones((len(model.bodies), 3)) if k is None else per_axis(k, len(model.bodies))
    return {name: float(np.linalg.norm(V @ k[P])) for name, P, V in _length_vectors(model)}


def segment_length_jacobian(model, k) -> tuple[list, np.ndarray]:
    """(names, d length / d k (L, B, 3)): each length's derivative by each body's factor on each
    axis (for isotropic factors, sum over the axes)."""
    k = per_axis(k, len(model.bodies))
    vectors = _length_vectors(model)
    J = np.zeros((len(vectors), len(model.bodies), 3))
    for i, (_, P, V) in enumerate(vectors):
        v = V @ k[P]
        length = np.linalg.norm(v)
        if length > 0:
            J[i, P] = V.T @ v / length
    return [name for name, _, _ in vectors], J


def _translation_at(joint, q, coupled) -> np.ndarray:
    t = np.zeros(3)
    for ax in joint.axes:
        if ax.kind == "translation" and _scales_with_parent(ax, coupled):
            value = q[ax.coordinate] if ax.coordinate >= 0 else 0.0
            t = t + float(np.asarray(ax.function(np.array([value])))[0]) * ax.axis
    return t
