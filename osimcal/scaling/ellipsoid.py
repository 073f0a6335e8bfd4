"""SIMM's ellipsoid wrap, as OpenSim 4.6 computes it (``WrapEllipsoid::wrapLine``).

The wrap plane holds p1, p2 and a point c1 on the surface found from the segment's chord through
the ellipsoid: the closest surface point to where the chord crosses the coordinate plane most
normal to it ("Frans"), or the mean direction of the closest-point "fan" over 298 chord samples,
or a blend (method ``hybrid``); the chord midpoint's closest point (``midpoint``); or Frans only
(``axial``). Tangent points r1, r2 are solved in that plane by SIMM's damped least squares, and
the arc is the polyline of the plane's cut through the surface, 1 mm segments (at most 499).
Everything runs in coordinates normalised by 3 / sum(dimensions); results are in the wrap frame
(metres).
"""

from __future__ import annotations

import numpy as np

from .geometry import INSIDE, MANDATORY, NOWRAP, unit

__all__ = ["wrap_ellipsoid", "closest_point"]

_ROUNDOFF = 2e-13
_TINY = 1e-8
_MU_BLEND_MIN, _MU_BLEND_MAX = 0.7073, 0.9
_FAN_SAMPLES = 300
_SV_BOUNDARY_BLEND = 0.3


def _ellipse_closest(a, b, u, v):
    """Closest point (x, y) of the ellipse (x/a)^2 + (y/b)^2 = 1 to (u, v) (Eberly)."""
    a2, b2 = a * a, b * b
    near_x, near_y = abs(u) <= _ROUNDOFF, abs(v) <= _ROUNDOFF
    if near_x and near_y:
        return ((-a if u < 0.0 else a), v) if a < b else (u, (-b if v < 0.0 else b))
    if near_x:
        if a >= b or abs(v) >= b - a2 / b:
            return u, (b if v >= 0 else -b)
        y = b2 * v / (b2 - a2)
        return a * np.sqrt(abs(1 - (y / b) ** 2)), y
    if near_y:
        if b >= a or abs(u) >= a - b2 / a:
            return (a if u >= 0 else -a), v
        x = a2 * u / (a2 - b2)
        return x, b * np.sqrt(abs(1 - (x / a) ** 2))
    t = 0.0 if (u / a) ** 2 + (v / b) ** 2 < 1.0 else max(a, b) * np.hypot(u, v)
    a2u2, b2v2 = a2 * u * u, b2 * v * v
    for _ in range(64):
        P, Q = t + a2, t + b2
        f = P * P * Q * Q - a2u2 * Q * Q - b2v2 * P * P
        if abs(f) < 1e-9:
            break
        t -= f / (2.0 * (P * Q * (P + Q) - a2u2 * Q - b2v2 * P))
    return a2 * u / P, b2 * v / Q


def _general(a, pts):
    """Closest points (N, 3) on the ellipsoid with radii a (3,) to pts (N, 3) by Eberly's Newton
    iteration (64 steps, |f| < 1e-9), and a mask of the points that converged."""
    a2 = a * a
    w = a2 * pts * pts
    inside = ((pts / a) ** 2).sum(axis=1) < 1.0
    t = np.where(inside, 0.0, a.max() * np.linalg.norm(pts, axis=1))
    done = np.zeros(len(pts), dtype=bool)
    out = np.zeros_like(pts)
    for _ in range(64):
        P, Q, R = t + a2[0], t + a2[1], t + a2[2]
        P2, Q2, R2 = P * P, Q * Q, R * R
        f = P2 * Q2 * R2 - w[:, 0] * Q2 * R2 - w[:, 1] * P2 * R2 - w[:, 2] * P2 * Q2
        hit = ~done & (np.abs(f) < 1e-9)
        out[hit] = a2 * pts[hit] / np.stack([P, Q, R], axis=1)[hit]
        done |= hit
        if done.all():
            break
        PQ, PR, QR = P * Q, P * R, Q * R
        fp = 2.0 * (PQ * R * (QR + PR + PQ) - w[:, 0] * QR * (Q + R) - w[:, 1] * PR * (P + R) - w[:, 2] * PQ * (P + Q))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(done, t, t - f / fp)
    return out, done


def closest_point(a, p, dims, special: int = -1, previous=None):
    """SIMM's closest point on the ellipsoid (radii a) to p; near a coordinate plane (or along
    `special`) the 2-D ellipse cross-section is used. `dims` (the unnormalised radii) break ties;
    a general-case point that does not converge keeps `previous`, as OpenSim leaves it unset."""
    p = np.asarray(p, dtype=float)
    if special < 0:
        best = np.inf
        for i in range(3):
            if abs(p[i]) <= _ROUNDOFF:
                total = sum(dims[j] for j in range(3) if j != i)
                if best > total:
                    special, best = i, total
    if special >= 0:
        j, k = [(1, 2), (2, 0), (0, 1)][special]
        out = np.empty(3)
        out[special] = p[special]
        out[j], out[k] = _ellipse_closest(a[j], a[k], p[j], p[k])
        return out
    out, ok = _general(a, p[None])
    return out[0] if ok[0] else (np.zeros(3) if previous is None else np.array(previous, float))


def _fan(a, dims, r1, r1r2, seed):
    """Mean unit direction from the chord samples i / 300 (i = 1..298) to their closest points."""
    tt = np.arange(1, _FAN_SAMPLES - 1) / _FAN_SAMPLES
    sv = r1 + tt[:, None] * r1r2
    c1, ok = _general(a, sv)
    special = (np.abs(sv) <= _ROUNDOFF).any(axis=1)
    previous = seed
    for i in range(len(sv)):  # rare: 2-D special cases and points that do not converge
        if special[i] or not ok[i]:
            c1[i] = closest_point(a, sv[i], dims, previous=previous)
        previous = c1[i]
    v = c1 - sv
    n = np.linalg.norm(v, axis=1, keepdims=True)
    v = np.where(n > np.finfo(float).eps, v / np.where(n > 0, n, 1.0), 0.0)
    return unit(v.sum(axis=0))[0]


def _residual(r1, d1, p1, m, a, vs, vs4):
    nr1 = 2.0 * (r1 - m) / (a * a)
    return np.array([vs @ r1 + vs4, -1.0 + (((r1 - m) / a) ** 2).sum(), nr1 @ r1 + d1, nr1 @ p1 + d1])


def _tangent_point(p1e, r1, p1, m, a, vs, vs4):
    """Move r1 in the plane (vs, vs4) until p1 -> r1 is tangent to the ellipsoid (SIMM's damped
    Gauss-Newton: at most 50 outer steps, until the squared residual <= 1e-8)."""
    if abs(p1e) < 1e-4:
        return p1.copy()
    r1 = r1.copy()
    a2 = a * a
    d1 = -(2.0 * (r1 - m) / a2) @ r1
    ee = _residual(r1, d1, p1, m, a, vs, vs4)
    ssq = ssqo = float(ee @ ee)
    alpha = 0.01
    for _ in range(50):
        if not ssq > _TINY:
            break
        J = np.empty((4, 4))
        J[:3, 0], J[:3, 1] = vs, 2.0 * (r1 - m) / a2
        J[:3, 2], J[:3, 3] = 2.0 * (2.0 * r1 - m) / a2, 2.0 * p1 / a2
        J[3] = (0.0, 0.0, 1.0, 1.0)
        pcos = unit(p1 - r1)[0] @ unit(p1 - m)[0]
        dd = 1.0 - pcos ** 100 if pcos > 0.1 else 1.0
        v = -(J @ ee)
        JJ = J @ J.T
        diag = np.diag(JJ).copy()
        vt = np.zeros(4)
        for _ in range(1000):
            if not ssq >= ssqo:
                break
            JJ[np.diag_indices(4)] = diag * (1.0 + alpha)
            vt = dd * (np.linalg.inv(JJ) @ v) / 16.0
            r1 += vt[:3]
            d1 += vt[3]
            ee = _residual(r1, d1, p1, m, a, vs, vs4)
            ssqo, ssq = ssq, float(ee @ ee)
            alpha *= 4.0
        alpha /= 8.0
        fakt = 0.5
        for _ in range(1000):
            if not ssq <= ssqo:
                break
            fakt *= 2.0
            r1 += vt[:3] * fakt
            d1 += vt[3] * fakt
            ee = _residual(r1, d1, p1, m, a, vs, vs4)
            ssqo, ssq = ssq, float(ee @ ee)
        r1 -= vt[:3] * fakt
        d1 -= vt[3] * fakt
        ee = _residual(r1, d1, p1, m, a, vs, vs4)
        ssq = ssqo = float(ee @ ee)
    return r1


def _surface_path(r1, r2, m, a, vs, vs4, far_side, factor):
    """Points (K, 3) of the plane's cut through the surface from r1 to r2 (1 mm segments,
    normalised coordinates) and the polyline length (normalised)."""
    length = np.linalg.norm(r1 - r2) / factor
    if length < 0.001:
        return np.array([r1, r2]), length * factor
    n = min(int(length / 0.001), 499)
    imax = int(np.argmax(np.abs(vs)))  # first largest, as SIMM's strict comparison picks
    u = np.zeros(3)
    u[imax] = 1.0
    a0 = m + ((-(vs @ m) - vs4) / (vs @ u)) * u
    ar1, ar2 = unit(r1 - a0)[0], unit(r2 - a0)[0]
    with np.errstate(invalid="ignore"):
        phi0 = np.arccos(ar1 @ ar2)
    dphi = -(2.0 * np.pi - phi0) / n if far_side else phi0 / n
    vsz = unit(np.cross(ar1, ar2))[0]
    vsy = np.cross(vsz, ar1)
    phi = np.arange(1, n) * dphi
    r = np.cos(phi)[:, None] * ar1 + np.sin(phi)[:, None] * vsy
    f1, f2 = r / a, (a0 - m) / a
    aa, bb, cc = (f1 * f1).sum(axis=1), 2.0 * (f1 @ f2), f2 @ f2 - 1.0
    mu3 = (-bb + np.sqrt(bb * bb - 4.0 * aa * cc)) / (2.0 * aa)
    pts = np.vstack([r1, a0 + mu3[:, None] * r, r2])
    return pts, float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def _wrap_plane_point(p1p2, r1, r2, m, a, dims, method):
    """(c1, fan weight, mu of the chosen axis, t along the chord of that axis' Frans point)."""
    r1r2 = r2 - r1
    mu = np.abs(unit(p1p2)[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (m - r1) / r1r2
    t_sv = r1 + t[:, None] * r1r2
    t_c1 = [closest_point(a, t_sv[i], dims, special=i) for i in range(3)]
    best = int(np.argmax(mu))
    c1, fan_weight = np.zeros(3), -np.inf
    if method == "midpoint":
        return closest_point(a, r1 + 0.5 * (r2 - r1), dims), fan_weight, mu[best], t[best], best
    hybrid = method != "axial"
    if hybrid and mu[best] > _MU_BLEND_MIN:
        s = 1.0
        if t[best] < 0.0 or t[best] > 1.0:
            s = 0.0
        elif t[best] < _SV_BOUNDARY_BLEND:
            s = t[best] / _SV_BOUNDARY_BLEND
        elif t[best] > 1.0 - _SV_BOUNDARY_BLEND:
            s = (1.0 - t[best]) / _SV_BOUNDARY_BLEND
        if s < 1.0:
            mu[best] = _MU_BLEND_MIN + s * (mu[best] - _MU_BLEND_MIN)
    if not hybrid or mu[best] > _MU_BLEND_MIN:
        c1 = t_c1[best]
    if hybrid and mu[best] < _MU_BLEND_MAX:
        mid = r1 + 0.5 * r1r2
        target = mid + _fan(a, dims, r1, r1r2, t_c1[0])
        if mu[best] <= _MU_BLEND_MIN:
            c1, fan_weight = closest_point(a, target, dims), 1.0
        else:
            tt = (mu[best] - _MU_BLEND_MIN) / (_MU_BLEND_MAX - _MU_BLEND_MIN)
            fan_c1 = closest_point(a, target, dims)
            c1, fan_weight = closest_point(a, tt * c1 + (1.0 - tt) * fan_c1, dims), 1.0 - tt
    return c1, fan_weight, mu[best], t[best], best


def wrap_ellipsoid(point1, point2, dims, axis: int, sign: int, method: str = "hybrid"):
    """Wrap segment point1 -> point2 (wrap frame, m) over the ellipsoid of radii `dims`:
    (code, r1, r2, arc length) with OpenSim's codes (geometry.NOWRAP, INSIDE, MANDATORY)."""
    dims = np.asarray(dims, dtype=float)
    factor = 3.0 / dims.sum()
    p1, p2, m, a = point1 * factor, point2 * factor, np.zeros(3), dims * factor
    p1e, p2e = -1.0 + (((p1 - m) / a) ** 2).sum(), -1.0 + (((p2 - m) / a) ** 2).sum()
    if p1e < -0.0001 or p2e < -0.0001:
        return INSIDE, None, None, 0.0
    p1p2 = p1 - p2
    if abs(unit(p1 - m)[0] @ unit(p2 - m)[0] - 1.0) < 0.0001:
        return NOWRAP, None, None, 0.0
    f1, f2 = p1p2 / a, (p2 - m) / a
    aa, bb, cc = f1 @ f1, 2.0 * (f1 @ f2), f2 @ f2 - 1.0
    disc = bb * bb - 4.0 * aa * cc
    if disc < 0.0:
        return NOWRAP, None, None, 0.0
    l1, l2 = (-bb + np.sqrt(disc)) / (2.0 * aa), (-bb - np.sqrt(disc)) / (2.0 * aa)
    if not (0.0 < l1 < 1.0) or not (0.0 < l2 < 1.0):
        return NOWRAP, None, None, 0.0
    r1, r2 = p2 + l1 * p1p2, p2 + l2 * p1p2
    c1, fan_weight, _, t_best, _ = _wrap_plane_point(p1p2, r1, r2, m, a, dims, method)
    if method != "axial" or 0.0 < t_best < 1.0:
        r1, r2 = c1.copy(), c1.copy()
    if sign != 0 and (1 if c1[axis] - m[axis] >= 0.0 else -1) != sign:
        c1 = c1.copy()
        c1[axis] = -c1[axis]
        r1, r2 = c1.copy(), c1.copy()
        # pull the flipped c1 towards the bisecting plane by the fan weight (no fan: OpenSim's
        # test for an unset weight compares -inf with -inf, which is never true, so none)
        if fan_weight > 0.0:
            c1[axis] += fan_weight * (0.0 - c1[axis])
            c1 = closest_point(a, c1, dims)
    vs = unit(np.cross(p1p2, p1 - c1))[0]
    vs4 = -(vs @ c1)
    r1 = _tangent_point(p1e, r1, p1, m, a, vs, vs4)
    r2 = _tangent_point(p2e, r2, p2, m, a, vs, vs4)
    pts, length = _surface_path(r1, r2, m, a, vs, vs4, False, factor)
    if sign != 0 and len(pts) > 2:
        w1, w2 = pts[1], pts[-2]
        if unit(p1 - r1)[0] @ unit(w1 - r1)[0] > 0.0 or unit(p2 - r2)[0] @ unit(w2 - r2)[0] > 0.0:
            pts, length = _surface_path(r1, r2, m, a, vs, vs4, True, factor)
    return MANDATORY, r1 / factor, r2 / factor, length / factor
