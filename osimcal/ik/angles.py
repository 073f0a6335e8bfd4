"""Which angles describe the same pose: turns of 2 pi, and the two Euler branches of a joint
of three orthogonal rotations, (a, b, c) and (a + pi, pi - b, c + pi).

The solver's answers are mapped onto one representation per pose (inside the coordinate
ranges, nearest the defaults) and kept continuous along time.
"""

from __future__ import annotations

import numpy as np

from .solver import IKProblem

__all__ = ["periodic_coordinates", "euler_joints", "twin", "canonical_angles", "continuous_angles", "wrapped"]


def periodic_coordinates(model, problem: IKProblem) -> np.ndarray:
    """Mask over the independent coordinates whose value matters only modulo 2 pi (free,
    unclamped, rotational, driving only plain rotation axes, driving no coupler)."""
    from ..model.functions import LinearFunction

    drivers = {c.independent for c in model.couplers}
    mask = np.zeros(model.independent.size, dtype=bool)
    for k, i in enumerate(model.independent):
        c = model.coordinates[i]
        if not problem.free[k] or c.clamped or c.motion_type != "rotational" or i in drivers:
            continue
        uses = [ax for j in model.joints for ax in j.axes if ax.coordinate == i]
        mask[k] = all(ax.kind == "rotation" and isinstance(ax.function, LinearFunction) and ax.function.is_identity for ax in uses)
    return mask


def euler_joints(problem: IKProblem) -> list[list[int]]:
    """For every joint of three orthogonal, plainly driven rotations of free coordinates, the
    three independent columns in axis order."""
    from ..model.functions import LinearFunction

    model = problem.model
    ind = list(model.independent)
    out = []
    for joint in model.joints:
        rot = [ax for ax in joint.axes if ax.kind == "rotation" and ax.coordinate >= 0]
        cols = [ind.index(ax.coordinate) for ax in rot if ax.coordinate in ind]
        if len(rot) != 3 or len(cols) != 3 or len(set(cols)) != 3 or not problem.free[cols].all():
            continue
        if not all(isinstance(ax.function, LinearFunction) and ax.function.is_identity for ax in rot):
            continue
        axes = np.array([ax.axis for ax in rot])
        if np.allclose(axes @ axes.T, np.eye(3), atol=1e-12):
            out.append(cols)
    return out


def twin(u, cols) -> np.ndarray:
    """u (n, n_independent) with the joint's angles `cols` on the other Euler branch, wrapped to
    [-pi, pi): the same rotation."""
    out = np.array(u, dtype=float)
    a, b, c = (u[:, k] for k in cols)
    out[:, cols[0]], out[:, cols[1]], out[:, cols[2]] = a + np.pi, np.pi - b, c + np.pi
    out[:, cols] = wrapped(out[:, cols])
    return out


def _branch_score(angles, default, lo, hi) -> np.ndarray:
    """Lower is more plausible: angles outside their ranges first, then distance to default."""
    outside = ((angles < lo) | (angles > hi)).sum(axis=1)
    return 1e3 * outside + ((angles - default) ** 2).sum(axis=1)


def _same_pose(problem: IKProblem, u_a, u_b) -> np.ndarray:
    """(n,) True where both give the same tracked marker positions (to 1e-9 m)."""
    return np.abs(problem.markers_at(u_a) - problem.markers_at(u_b)).max(axis=(1, 2)) < 1e-9


def canonical_angles(problem: IKProblem, u) -> np.ndarray:
    """The same poses with angles that only matter modulo 2 pi wrapped to [-pi, pi), and each
    periodic three-rotation joint on the Euler branch inside its coordinate ranges and nearest
    its default angles. A switch is made only where the marker positions are unchanged."""
    model = problem.model
    periodic = periodic_coordinates(model, problem)
    out = np.array(u, dtype=float)
    out[:, periodic] = wrapped(out[:, periodic])
    default = problem.base[model.independent]
    lo = np.array([model.coordinates[i].range[0] for i in model.independent])
    hi = np.array([model.coordinates[i].range[1] for i in model.independent])
    for cols in euler_joints(problem):
        if not periodic[cols].all():
            continue
        alt = twin(out, cols)
        nearer = np.flatnonzero(_branch_score(alt[:, cols], default[cols], lo[cols], hi[cols])
                                < _branch_score(out[:, cols], default[cols], lo[cols], hi[cols]))
        if nearer.size:
            switch = nearer[_same_pose(problem, alt[nearer], out[nearer])]
            out[switch] = alt[switch]
    return out


def continuous_angles(problem: IKProblem, u) -> np.ndarray:
    """Canonical angles for the first frame, then each frame on the Euler branch and the turn
    nearest the frame before it, so that no curve jumps where the pose does not."""
    model = problem.model
    periodic = periodic_coordinates(model, problem)
    out = canonical_angles(problem, u)
    for cols in euler_joints(problem):
        if not periodic[cols].all() or len(out) < 2:
            continue
        alt = twin(out, cols)
        # the twin map preserves angle differences, so whether frame f should sit on the other
        # branch than frame f - 1 does not depend on f - 1's branch: the branches are a parity
        same = np.abs(wrapped(out[1:, cols] - out[:-1, cols])).max(axis=1)
        cross = np.abs(wrapped(alt[1:, cols] - out[:-1, cols])).max(axis=1)
        parity = np.r_[0, np.cumsum(cross < same)] % 2
        switch = np.flatnonzero(parity == 1)
        if switch.size:
            switch = switch[_same_pose(problem, alt[switch], out[switch])]
            out[switch] = alt[switch]
    out[:, periodic] = np.unwrap(out[:, periodic], axis=0)
    out[:, periodic] -= 2 * np.pi * np.round(out[:1, periodic] / (2 * np.pi))
    return out


def wrapped(angles):
    """Angles (rad) wrapped to [-pi, pi)."""
    return (angles + np.pi) % (2 * np.pi) - np.pi
