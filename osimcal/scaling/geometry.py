"""Small 3-D line/plane helpers used by the wrap computations (SIMM's conventions)."""

from __future__ import annotations

import numpy as np

__all__ = ["NOWRAP", "INSIDE", "WRAPPED", "MANDATORY", "unit", "dist2", "closest_on_line", "intersect_lines",
           "intersect_segment_plane"]

NOWRAP, INSIDE, WRAPPED, MANDATORY = 0, 1, 2, 3
"""OpenSim's WrapAction codes: no wrap, a point inside the object, wrapped, segment intersects."""

_ROUNDOFF = 2e-13
_LINE_EPSILON = 1e-5


def unit(v):
    """(v / |v|, |v|); the zero vector for |v| ~ 0."""
    v = np.asarray(v, dtype=float)
    n = float(np.sqrt(v @ v))
    return (v / n if n > np.finfo(float).eps else np.zeros(3)), n


def dist2(a, b) -> float:
    """Squared distance between two points."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    return float(d @ d)


def closest_on_line(point, line_point, direction):
    """(closest point on the line through line_point along `direction`, t in units of |direction|)."""
    v2, mag2 = unit(direction)
    t = float((np.asarray(point, dtype=float) - line_point) @ v2)
    return line_point + t * v2, t / mag2


def intersect_lines(p1, p2, p3, p4):
    """Closest points of lines p1p2 and p3p4: (on p1p2, s in units of |p2 - p1|, on p3p4, t);
    NaNs for parallel lines."""
    vec1, mag1 = unit(p2 - p1)
    vec2, mag2 = unit(p4 - p3)
    cross = np.cross(vec1, vec2)
    denom = float(cross @ cross)
    if abs(denom) <= _ROUNDOFF:
        nan = np.full(3, np.nan)
        return nan, np.nan, nan, np.nan
    d13 = p3 - p1
    t = float(d13 @ np.cross(vec1, cross)) / denom  # det of the rows (p3 - p1, vec1, cross)
    s = float(d13 @ np.cross(vec2, cross)) / denom
    return p1 + s * vec1, s / mag1, p3 + t * vec2, t / mag2


def intersect_segment_plane(pt1, pt2, normal, d):
    """(True, point) where segment pt1 -> pt2 meets the plane normal . x + d = 0, else (False, None)."""
    vec = pt2 - pt1
    dot = float(vec @ normal)
    if abs(dot) < _LINE_EPSILON:
        return False, None
    t = (-d - normal @ pt1) / dot
    if t < -_LINE_EPSILON or t > 1.0 + _LINE_EPSILON:
        return False, None
    return True, pt1 + t * vec
