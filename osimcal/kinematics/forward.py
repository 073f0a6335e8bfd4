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

from .transforms import axis_rotation, invert

__all__ = [
    "apply_couplers",
    "coupling_jacobian",
    "body_transforms",
    "marker_positions",
    "marker_jacobian",
    "KinematicState",
    "kinematic_state",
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


@dataclass(frozen=True)
class KinematicState:
    """Poses and (optionally) spatial Jacobians of all bodies for N frames.

    poses : (N, B + 1, 4, 4) X_G_B; the last entry is the ground (identity), so that index -1
        (GROUND) addresses it.
    W, V : (N, B + 1, n_independent, 3) angular and linear Jacobian parts per body (ground last,
        zero), or None when not requested: a point x fixed on body b moves as W_b x x + V_b.
    q : the coupled coordinates (N, n_coordinates).
    """

    poses: np.ndarray
    q: np.ndarray
    W: np.ndarray | None = None
    V: np.ndarray | None = None


def _joint_motion(joint, q, need_jacobian):
    """X_F_M (N, 4, 4) and, if asked, the generators of the six axes in F and axis values' slopes."""
    n_frames = q.shape[0]
    R = np.broadcast_to(np.eye(3), (n_frames, 3, 3))
    rotation_axes_F = []  # axis i expressed in F (after the preceding rotations)
    translation = np.zeros((n_frames, 3))
    slopes = []  # d value / d q[coordinate], (N,), per axis
    for ax in joint.axes:
        x = q[:, ax.coordinate] if ax.coordinate >= 0 else np.zeros(n_frames)
        value = np.broadcast_to(ax.function(x), (n_frames,))
        if need_jacobian:
            slopes.append(np.broadcast_to(ax.function.deriv(x), (n_frames,)) if ax.coordinate >= 0 else None)
        if ax.kind == "rotation":
            if need_jacobian:
                rotation_axes_F.append(R @ ax.axis)
            if ax.coordinate >= 0 or np.any(value != 0.0):
                R = R @ axis_rotation(ax.axis, value)
        else:
            translation = translation + value[:, None] * ax.axis
    if joint.ellipsoid_radii is not None:
        translation = translation + joint.ellipsoid_radii * R[:, :, 2]
    X = np.zeros((n_frames, 4, 4))
    X[:, :3, :3] = R
    X[:, :3, 3] = translation
    X[:, 3, 3] = 1.0
    return X, rotation_axes_F, slopes


def kinematic_state(model, q, *, jacobian: bool = False, couple: bool = True) -> KinematicState:
    """Body poses for coordinates q (N, n_coordinates); with `jacobian`, body Jacobians too."""
    q = apply_couplers(model, q) if couple else _as_frames(model, q)
    n_frames = q.shape[0]
    n_bodies = len(model.bodies)
    poses = np.empty((n_frames, n_bodies + 1, 4, 4))
    poses[:, -1] = np.eye(4)
    W = V = D = None
    if jacobian:
        n_ind = model.independent.size
        W = np.zeros((n_frames, n_bodies + 1, n_ind, 3))
        V = np.zeros((n_frames, n_bodies + 1, n_ind, 3))
        D = coupling_jacobian(model, q)
    for b, joint in enumerate(model.joints):
        X_F_M, rot_axes_F, slopes = _joint_motion(joint, q, jacobian)
        X_G_F = poses[:, joint.parent] @ joint.X_P_F
        X_G_M = X_G_F @ X_F_M
        poses[:, b] = X_G_M @ invert(joint.X_B_M)
        if not jacobian:
            continue
        W[:, b] = W[:, joint.parent]
        V[:, b] = V[:, joint.parent]
        R_G_F = X_G_F[:, :3, :3]
        origin = X_G_M[:, :3, 3]
        k_rot = 0
        for ax, slope in zip(joint.axes, slopes):
            if ax.kind == "rotation":
                axis_F = rot_axes_F[k_rot]
                k_rot += 1
            if slope is None:
                continue
            dvalue = slope[:, None] * D[:, ax.coordinate, :]  # (N, n_ind)
            if ax.kind == "rotation":
                w = np.einsum("nij,nj->ni", R_G_F, axis_F)
                linear = -np.cross(w, origin)
                if joint.ellipsoid_radii is not None:
                    moved = joint.ellipsoid_radii * np.cross(axis_F, X_F_M[:, :3, 2])
                    linear = linear + np.einsum("nij,nj->ni", R_G_F, moved)
                W[:, b] += dvalue[:, :, None] * w[:, None, :]
                V[:, b] += dvalue[:, :, None] * linear[:, None, :]
            else:
                t = R_G_F @ ax.axis
                V[:, b] += dvalue[:, :, None] * t[:, None, :]
    return KinematicState(poses, q, W, V)


def body_transforms(model, q) -> np.ndarray:
    """Poses of all bodies in ground, X_G_B (N, B, 4, 4)."""
    return kinematic_state(model, q).poses[:, :-1]


def _marker_arrays(model):
    bodies = np.array([m.body for m in model.markers], dtype=int)
    local = np.array([m.location_in_body for m in model.markers], dtype=float).reshape(-1, 3)
    return bodies, local


def markers_from_state(state: KinematicState, bodies, local) -> np.ndarray:
    """Ground positions (N, M, 3) of points `local` (M, 3) fixed on `bodies` (M,)."""
    X = state.poses[:, bodies]
    return np.einsum("nmij,mj->nmi", X[..., :3, :3], local) + X[..., :3, 3]


def marker_positions(model, q) -> np.ndarray:
    """Model marker positions in ground (N, M, 3), in `model.markers` order."""
    bodies, local = _marker_arrays(model)
    return markers_from_state(kinematic_state(model, q), bodies, local)


def point_jacobian(state: KinematicState, bodies, positions) -> np.ndarray:
    """d position / d q_independent (N, M, 3, n_ind) of ground points `positions` (N, M, 3) on `bodies`."""
    W = state.W[:, bodies]  # (N, M, n_ind, 3)
    J = np.cross(W, positions[:, :, None, :]) + state.V[:, bodies]
    return np.swapaxes(J, -1, -2)


def marker_jacobian(model, q):
    """Marker positions (N, M, 3) and their Jacobian (N, M, 3, n_independent)."""
    bodies, local = _marker_arrays(model)
    state = kinematic_state(model, q, jacobian=True)
    x = markers_from_state(state, bodies, local)
    return x, point_jacobian(state, bodies, x)
