"""Rigid transforms as 4x4 homogeneous matrices, batched over leading axes.

Naming: ``X_A_B`` is the pose of frame B in frame A (maps B coordinates to A coordinates), so
adjacent frames cancel: ``X_A_C = X_A_B @ X_B_C`` and ``p_A = X_A_B @ p_B``. ``R_A_B`` is its
rotation part, ``p_A_B`` (the origin of B in A) its translation.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "transform",
    "invert",
    "euler_xyz",
    "axis_rotation",
    "skew",
    "apply",
]


def transform(R, p) -> np.ndarray:
    """Homogeneous transform(s) from rotation (..., 3, 3) and translation (..., 3)."""
    R = np.asarray(R, dtype=float)
    p = np.asarray(p, dtype=float)
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    X = np.zeros(shape + (4, 4))
    X[..., :3, :3] = R
    X[..., :3, 3] = p
    X[..., 3, 3] = 1.0
    return X


def invert(X) -> np.ndarray:
    """Inverse of rigid transform(s) (..., 4, 4)."""
    R = X[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    return transform(Rt, -np.einsum("...ij,...j->...i", Rt, X[..., :3, 3]))


def euler_xyz(angles) -> np.ndarray:
    """Rotation matrices of body-fixed (intrinsic) X-Y-Z angles (..., 3) in radians.

    This is OpenSim's `orientation` convention: R = Rx(a) @ Ry(b) @ Rz(c).

    >>> np.allclose(euler_xyz([0, 0, np.pi / 2]) @ [1, 0, 0], [0, 1, 0])
    True
    """
    angles = np.asarray(angles, dtype=float)
    x = np.array([1.0, 0.0, 0.0])
    y = np.array([0.0, 1.0, 0.0])
    z = np.array([0.0, 0.0, 1.0])
    return axis_rotation(x, angles[..., 0]) @ axis_rotation(y, angles[..., 1]) @ axis_rotation(z, angles[..., 2])


def skew(v) -> np.ndarray:
    """Cross-product matrices [v]x, (..., 3, 3), so that skew(a) @ b == cross(a, b)."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def axis_rotation(axis, angle) -> np.ndarray:
    """Rotation by `angle` (...,) radians about the unit `axis` (3,) or (..., 3) (Rodrigues)."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)
    c = np.cos(angle)[..., None, None]
    s = np.sin(angle)[..., None, None]
    outer = axis[..., :, None] * axis[..., None, :]
    return c * np.eye(3) + s * skew(axis) + (1.0 - c) * outer


def apply(X, p) -> np.ndarray:
    """Apply transform(s) X (..., 4, 4) to point(s) p (..., 3)."""
    return np.einsum("...ij,...j->...i", X[..., :3, :3], p) + X[..., :3, 3]
