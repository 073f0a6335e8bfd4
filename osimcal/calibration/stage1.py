"""Stage 1 of the calibration: with the joint coordinates fixed, the segment factors and marker
displacements that minimise the weighted squared marker distances over a set of frames.

Marker positions are linear in the factors for fixed coordinates (`LinearGeometry`), and
bilinear with the displacements, so the least-squares problem has an exact analytic Jacobian
and converges in a few iterations of a bounded (projected) Levenberg-Marquardt.

Regularisation: each displacement parameter adds ``sqrt(mu * sum of weights) * d`` to the
residuals, with mu = `regularisation` (default 1e-5): a displacement of 10 mm costs what a
0.03 mm error on every marker-frame of the stage costs. Among geometries the motion cannot tell
apart (a segment's factor against moving all its markers outward; markers sliding along a
hinge axis with the joint centre) it picks the one with the smallest marker offsets, so that
lengths and offsets do not trade against each other, and those directions are reported as
undetermined. It is small enough to leave determined offsets unbiased: on synthetic subjects
(offsets up to 30 mm) a 100x stronger value biased segment lengths by up to 10 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import LinearGeometry

__all__ = ["Stage1Problem", "solve_stage1", "undetermined", "marker_parameter_jacobian", "marker_parameter_parts", "regularisation_weight",
           "isotropy_rows", "bounded_step"]


@dataclass(frozen=True)
class Stage1Problem:
    """geometry : LinearGeometry of the frames; targets (F, M, 3) with NaN where missing;
    weights (M,) marker weights (0 for untracked); k_base (B,) factors the parameters multiply;
    T (3B, P) tie matrix (row 3b + a: body b's factor on axis a); displacements (D, 2); bounds
    of kappa and d; regularisation mu; isotropy: for per-axis factors, the (P, P) rows that add
    sqrt(nu * sum of weights) times each segment's factors' differences from their mean to the
    residuals, per unit sqrt(sum of weights) (`isotropy_rows`), or None."""

    geometry: LinearGeometry
    targets: np.ndarray
    weights: np.ndarray
    k_base: np.ndarray
    T: np.ndarray
    displacements: np.ndarray
    kappa_bounds: tuple
    max_displacement: float
    regularisation: float
    isotropy: np.ndarray | None = None

    @property
    def n_factors(self) -> int:
        return self.T.shape[1]

    def factors(self, kappa) -> np.ndarray:
        """Body factors k (B, 3) = k_base * (T kappa, or 1 where no parameter drives)."""
        driven = self.T.sum(axis=1) > 0
        return (np.repeat(self.k_base, 3) * np.where(driven, self.T @ kappa, 1.0)).reshape(-1, 3)

    def factor_slopes(self) -> np.ndarray:
        """d k / d kappa, (B, 3, P)."""
        return (np.repeat(self.k_base, 3)[:, None] * self.T).reshape(-1, 3, self.T.shape[1])

    def displacement_field(self, delta) -> np.ndarray:
        d = np.zeros((self.targets.shape[1], 3))
        if len(self.displacements):
            d[self.displacements[:, 0], self.displacements[:, 1]] = delta
        return d


def _mask(problem: Stage1Problem):
    present = ~np.isnan(problem.targets[..., 0]) & (problem.weights > 0)[None, :]
    sw = np.sqrt(np.where(present, problem.weights[None, :], 0.0))
    return present, sw


def _residuals(theta, problem: Stage1Problem, present, sw):
    P = problem.n_factors
    k = problem.factors(theta[:P])
    d = problem.displacement_field(theta[P:])
    x = problem.geometry.positions(k, d)
    diff = np.where(present[..., None], x - np.nan_to_num(problem.targets), 0.0)
    r = (diff * sw[..., None]).ravel()
    parts = [r, regularisation_weight(problem, sw) * theta[P:]]
    if problem.isotropy is not None:
        parts.append(np.sqrt((sw**2).sum()) * (problem.isotropy @ theta[:P]))
    return np.concatenate(parts)


def isotropy_rows(n_factors: int, nu: float) -> np.ndarray:
    """sqrt(nu) G (P, P) for per-axis factors (P = 3 per segment, axes consecutive), where G's
    block I - 1/3 maps a segment's factors to their differences from its mean (G^T G = G). With
    nu = 1e-6, factors 10 % apart on one segment cost what a 0.08 mm error on every marker-frame
    costs: enough to keep the axes the markers barely see near their segment's other axes (without
    it they ran to the bounds), too little to move the ones they see."""
    return np.sqrt(nu) * np.kron(np.eye(n_factors // 3), np.eye(3) - np.full((3, 3), 1.0 / 3.0))


def marker_parameter_parts(theta, problem: Stage1Problem, present, sw):
    """The weighted marker-residual Jacobian in its two parts: d / d kappa, (F, M, 3, P), and
    the displacement columns, (F, D, 3): displacement j moves only its own marker
    (``problem.displacements[j, 0]``), so its column is that 3-vector per frame."""
    g = problem.geometry
    P = problem.n_factors
    F, M = problem.targets.shape[:2]
    B = g.A.shape[3]
    d = problem.displacement_field(theta[P:])
    k = problem.factors(theta[:P])  # (B, 3)
    dk = problem.factor_slopes().reshape(3 * B, P)  # d k / d kappa
    on_body = g.marker_bodies >= 0
    own = np.where(on_body, g.marker_bodies, 0)
    # the displacement's share: R_b (k_b * d) with k_b on axis a scaled by the marker body's slope
    Rd = g.R * np.where(on_body[:, None], d, 0.0)[None, :, None, :]  # (F, M, 3, 3)
    J_k = (g.A.reshape(F * M * 3, 3 * B) @ dk).reshape(F, M, 3, P)
    J_k += np.einsum("fmia,map->fmip", Rd, dk.reshape(B, 3, P)[own])
    scale = (sw * present)[..., None]  # (F, M, 1)
    J_k *= scale[..., None]
    m, a = problem.displacements[:, 0].astype(int), problem.displacements[:, 1].astype(int)
    k_m = np.where(on_body[m], k[own[m], a], 1.0)
    C = np.moveaxis(g.R[:, m, :, a], 0, 1) * k_m[None, :, None] * scale[:, m]  # (F, D, 3)
    return J_k, C


def marker_parameter_jacobian(theta, problem: Stage1Problem, present, sw) -> np.ndarray:
    """Weighted d residual / d theta of the marker residuals, (F, M, 3, P + D)."""
    J_k, C = marker_parameter_parts(theta, problem, present, sw)
    F, M = J_k.shape[:2]
    D = C.shape[1]
    J_d = np.zeros((F, M, 3, D))
    J_d[:, problem.displacements[:, 0].astype(int), :, np.arange(D)] = np.moveaxis(C, 1, 0)  # (D, F, 3)
    return np.concatenate([J_k, J_d], axis=3)


def regularisation_weight(problem: Stage1Problem, sw) -> float:
    """sqrt(mu * sum of the weights of the present marker-frames)."""
    return float(np.sqrt(problem.regularisation * (sw**2).sum()))


def _jacobian(theta, problem: Stage1Problem, present, sw):
    J = marker_parameter_jacobian(theta, problem, present, sw)
    P, D = problem.n_factors, len(problem.displacements)
    reg = np.zeros((D, P + D))
    reg[np.arange(D), P + np.arange(D)] = regularisation_weight(problem, sw)
    rows = [J.reshape(-1, P + D), reg]
    if problem.isotropy is not None:
        rows.append(np.hstack([np.sqrt((sw**2).sum()) * problem.isotropy, np.zeros((P, D))]))
    return np.vstack(rows)


def bounded_step(S, b, theta, lo, hi, rounds: int | None = None):
    """The step minimising 1/2 s'Ss - b's with lo <= theta + s <= hi (S positive definite): an
    active set. Parameters the free solution carries across a bound are held on it; held ones
    whose gradient points back inside are released; repeated until neither happens (at most
    `rounds`, 2 n + 2 by default). Unlike clipping a step computed as if no bound existed, the
    result is the constrained minimum, so Levenberg-Marquardt keeps its fast steps."""
    at_lo = (theta <= lo + 1e-15) & (b < 0)
    at_hi = (theta >= hi - 1e-15) & (b > 0)
    step = np.zeros_like(theta)
    for _ in range(rounds or 2 * theta.size + 2):
        step[at_lo] = lo[at_lo] - theta[at_lo]
        step[at_hi] = hi[at_hi] - theta[at_hi]
        held = at_lo | at_hi
        free = ~held
        if free.any():
            step[free] = np.linalg.solve(S[np.ix_(free, free)], b[free] - S[np.ix_(free, held)] @ step[held])
        target = theta + step
        below, above = free & (target < lo), free & (target > hi)
        if below.any() or above.any():
            at_lo |= below
            at_hi |= above
            continue
        gradient = S @ step - b
        release = (at_lo & (gradient < 0)) | (at_hi & (gradient > 0))
        if not release.any():
            break
        at_lo &= ~release
        at_hi &= ~release
    return np.clip(theta + step, lo, hi) - theta


def _bounded_lm(problem, theta, lo, hi, present, sw, max_iterations=50):
    """Projected Levenberg-Marquardt on the (small) parameter vector: the problem is nearly
    linear, so a handful of iterations reach the minimum."""
    r = _residuals(theta, problem, present, sw)
    cost = r @ r
    lam = 1e-6
    for iteration in range(max_iterations):
        J = _jacobian(theta, problem, present, sw)
        g = J.T @ r
        H = J.T @ J
        while True:
            step = bounded_step(H + lam * np.diag(np.diag(H) + 1e-12), -g, theta, lo, hi)
            trial = theta + step
            r_new = _residuals(trial, problem, present, sw)
            c_new = r_new @ r_new
            if c_new <= cost or lam > 1e10:
                break
            lam *= 10.0
        if c_new > cost:
            break
        moved = np.abs(trial - theta).max()
        decrease = (cost - c_new) / max(cost, 1e-300)
        theta, r, cost = trial, r_new, c_new
        lam = max(lam / 10.0, 1e-12)
        if moved < 1e-10 or decrease < 1e-12:
            break
    return theta, {"cost": float(cost), "iterations": iteration + 1}


def solve_stage1(problem: Stage1Problem, theta0):
    """Bounded least squares from theta0 = [kappa, delta]; returns (theta, info dict)."""
    present, sw = _mask(problem)
    P, D = problem.n_factors, len(problem.displacements)
    lo = np.r_[np.full(P, problem.kappa_bounds[0]), np.full(D, -problem.max_displacement)]
    hi = np.r_[np.full(P, problem.kappa_bounds[1]), np.full(D, problem.max_displacement)]
    return _bounded_lm(problem, np.clip(np.asarray(theta0, dtype=float), lo, hi), lo, hi, present, sw)


def undetermined(problem: Stage1Problem, theta, names, threshold: float = 1e-6) -> list[str]:
    """Parameters that lie in near-singular directions of the stage-1 Jacobian (without the
    regularisation): the motion does not determine them. Columns are scaled by their bound
    ranges so factors and displacements compare."""
    present, sw = _mask(problem)
    P = problem.n_factors
    J = marker_parameter_jacobian(theta, problem, present, sw).reshape(-1, P + len(problem.displacements))
    scale = np.r_[np.full(P, problem.kappa_bounds[1] - problem.kappa_bounds[0]),
                  np.full(len(problem.displacements), 2 * problem.max_displacement)]
    Js = J * scale
    if Js.size == 0:
        return []
    # Singular directions of Js from the eigenvectors of Js^T Js (small and fast to decompose).
    eigenvalues, vectors = np.linalg.eigh(Js.T @ Js)
    s = np.sqrt(np.clip(eigenvalues, 0.0, None))
    weak = s < threshold * s.max()
    flagged = set()
    for row in vectors[:, weak].T:
        flagged.update(np.flatnonzero(np.abs(row) > 0.3 * np.abs(row).max()).tolist())
    # a parameter no residual depends on at all is undetermined too
    flagged.update(np.flatnonzero(np.abs(Js).max(axis=0) < 1e-12 * max(1.0, np.abs(Js).max())).tolist())
    return [names[i] for i in sorted(flagged)]
