"""Stage 1 of the calibration: with the joint coordinates fixed, the segment factors and marker
displacements of highest posterior density over a set of frames (a MAP estimate).

The cost is dimensionless (a chi-square):

    sum_f omega_f sum_m w_m |x_m - e_fm|^2 / s^2            marker residuals over the noise variance
  + sum_j (d_j / sigma_j)^2                                  marker offsets over their prior variance
  + |G kappa - h|^2                                          linear priors on the factors (optional)

s is the marker noise SD (m) per axis, per trial and marker class (`osimcal.calibration.noise`); omega_f
says how much of an independent observation frame f is (1 for frames far apart; frames of one
static pose share one; see `osimcal.calibration.calibrate`); w_m the marker weights (IK task
weights, relative); sigma_j the prior SD of displacement j (`osimcal.calibration.priors`); the
factor rows carry the anthropometric prior on lengths and, for per-axis factors, the isotropy
prior (each axis factor near its segment's mean).

Marker positions are linear in the factors for fixed coordinates (`LinearGeometry`), and
bilinear with the displacements, so the problem has an exact analytic Jacobian and converges in
a few iterations of the bounded Levenberg-Marquardt (`osimcal.calibration.lsq`). At the minimum,
the inverse of J^T J is the posterior covariance of the parameters (Laplace approximation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import lsq
from .geometry import LinearGeometry

__all__ = ["Stage1Problem", "FactorPrior", "solve_stage1", "undetermined", "marker_parameter_jacobian", "marker_parameter_parts",
           "prior_parts", "isotropy_prior", "stack_priors", "posterior_covariance", "stage1_hessian", "stage1_leverage",
           "NOISE_FLOOR"]

NOISE_FLOOR = 1e-4
"""m: the marker noise SD is never taken below this (a noiseless synthetic fit would make the
data term infinitely sharp)."""


@dataclass(frozen=True)
class FactorPrior:
    """Linear prior rows on the factor parameters: residuals G kappa - h, dimensionless
    (G (R, P), h (R,))."""

    G: np.ndarray
    h: np.ndarray


@dataclass(frozen=True)
class Stage1Problem:
    """geometry : LinearGeometry of the frames; targets (F, M, 3) with NaN where missing;
    weights (M,) marker weights (0 for untracked); k_base (B,) factors the parameters multiply;
    T (3B, P) tie matrix (row 3b + a: body b's factor on axis a); displacements (D, 2); bounds
    of kappa, and of each displacement (m); offset_sd (D,) prior SD of each displacement (m, in
    the generic body frame); noise_sd marker noise SD per unit weight (m): one, or (F, M); frame_weights (F,) omega_f, or None
    (all 1); factor_prior: FactorPrior or None."""

    geometry: LinearGeometry
    targets: np.ndarray
    weights: np.ndarray
    k_base: np.ndarray
    T: np.ndarray
    displacements: np.ndarray
    kappa_bounds: tuple
    max_displacement: float
    offset_sd: np.ndarray
    noise_sd: float | np.ndarray
    frame_weights: np.ndarray | None = None
    factor_prior: FactorPrior | None = None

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

    def bounds(self):
        """(lo, hi) of theta = [kappa, delta]."""
        P, D = self.n_factors, len(self.displacements)
        lo = np.r_[np.full(P, self.kappa_bounds[0]), np.full(D, -self.max_displacement)]
        hi = np.r_[np.full(P, self.kappa_bounds[1]), np.full(D, self.max_displacement)]
        return lo, hi


def _mask(problem: Stage1Problem):
    """present (F, M) and the residual scale sqrt(omega_f w_m) / s (F, M), 0 where absent."""
    present = ~np.isnan(problem.targets[..., 0]) & (problem.weights > 0)[None, :]
    omega = np.ones(present.shape[0]) if problem.frame_weights is None else problem.frame_weights
    sw = np.sqrt(np.where(present, omega[:, None] * problem.weights[None, :], 0.0)) / np.maximum(problem.noise_sd, NOISE_FLOOR)
    return present, sw


def _marker_residuals(theta, problem: Stage1Problem, present) -> np.ndarray:
    """(F, M, 3) model minus measured positions (m), 0 where absent."""
    P = problem.n_factors
    x = problem.geometry.positions(problem.factors(theta[:P]), problem.displacement_field(theta[P:]))
    return np.where(present[..., None], x - np.nan_to_num(problem.targets), 0.0)


def prior_parts(theta, problem: Stage1Problem):
    """The prior's residuals (R,) and their Jacobian (R, P + D): the displacements over their
    SDs, then the factor prior's rows."""
    P, D = problem.n_factors, len(problem.displacements)
    rows = [theta[P:] / problem.offset_sd]
    J = [np.hstack([np.zeros((D, P)), np.diag(1.0 / problem.offset_sd)])]
    if problem.factor_prior is not None:
        G = problem.factor_prior.G
        rows.append(G @ theta[:P] - problem.factor_prior.h)
        J.append(np.hstack([G, np.zeros((G.shape[0], D))]))
    return np.concatenate(rows), np.vstack(J)


def _residuals(theta, problem: Stage1Problem, present, sw):
    r = (_marker_residuals(theta, problem, present) * sw[..., None]).ravel()
    return np.concatenate([r, prior_parts(theta, problem)[0]])


def isotropy_prior(n_factors: int, sd: float) -> FactorPrior:
    """Per-axis factors (P = 3 per segment, axes consecutive): each axis's difference from its
    segment's mean has prior SD `sd` (G's block (I - 1/3) / sd; G^T G is a projection / sd^2)."""
    G = np.kron(np.eye(n_factors // 3), np.eye(3) - np.full((3, 3), 1.0 / 3.0)) / sd
    return FactorPrior(G, np.zeros(n_factors))


def stack_priors(*priors) -> FactorPrior | None:
    """One FactorPrior of the rows of several (None entries skipped)."""
    priors = [p for p in priors if p is not None]
    if not priors:
        return None
    return FactorPrior(np.vstack([p.G for p in priors]), np.concatenate([p.h for p in priors]))


def marker_parameter_parts(theta, problem: Stage1Problem, present, sw):
    """The scaled marker-residual Jacobian in its two parts: d / d kappa, (F, M, 3, P), and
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
    """Scaled d residual / d theta of the marker residuals, (F, M, 3, P + D)."""
    J_k, C = marker_parameter_parts(theta, problem, present, sw)
    F, M = J_k.shape[:2]
    D = C.shape[1]
    J_d = np.zeros((F, M, 3, D))
    J_d[:, problem.displacements[:, 0].astype(int), :, np.arange(D)] = np.moveaxis(C, 1, 0)  # (D, F, 3)
    return np.concatenate([J_k, J_d], axis=3)


def _jacobian(theta, problem: Stage1Problem, present, sw):
    J = marker_parameter_jacobian(theta, problem, present, sw)
    return np.vstack([J.reshape(-1, J.shape[-1]), prior_parts(theta, problem)[1]])


@dataclass(frozen=True)
class _State:
    theta: np.ndarray
    r: np.ndarray
    cost: float


def solve_stage1(problem: Stage1Problem, theta0):
    """The MAP geometry from theta0 = [kappa, delta] (bounded); returns (theta, info dict)."""
    present, sw = _mask(problem)
    lo, hi = problem.bounds()

    def state_at(theta):
        r = _residuals(theta, problem, present, sw)
        return _State(theta, r, float(r @ r))

    def linearise(state):
        J = _jacobian(state.theta, problem, present, sw)
        return J.T @ J, J.T @ state.r

    def step(state, system, lam):
        H, g = system
        s = lsq.bounded_step(H + lam * np.diag(np.diag(H) + 1e-12), -g, state.theta, lo, hi)
        return state_at(state.theta + s), float(np.abs(s).max()) if s.size else 0.0

    state, iterations, converged = lsq.minimise(state_at(np.clip(np.asarray(theta0, dtype=float), lo, hi)), linearise, step, lsq.STAGE1)
    return state.theta, {"cost": state.cost, "iterations": iterations, "converged": converged}


def posterior_covariance(H, eigen_floor: float = 1e-12) -> np.ndarray:
    """The inverse of a Gauss-Newton Hessian of the dimensionless cost: the posterior covariance
    of the parameters at the MAP estimate. Eigenvalues below `eigen_floor` x the largest (no
    information at all) are raised to it, so those directions get a huge, finite variance."""
    values, vectors = np.linalg.eigh(0.5 * (H + H.T))
    values = np.maximum(values, eigen_floor * max(values.max(), 1e-300))
    return (vectors / values) @ vectors.T


def stage1_hessian(problem: Stage1Problem, theta) -> np.ndarray:
    """J^T J of the stage's dimensionless cost at theta (prior rows included)."""
    present, sw = _mask(problem)
    J = _jacobian(theta, problem, present, sw)
    return J.T @ J


def stage1_leverage(problem: Stage1Problem, theta, pose_dof: int) -> np.ndarray:
    """(F, M) the leverage of each marker's residuals (summed over its axes) in stage 1 at theta,
    plus each frame's pose (`pose_dof` free coordinates, counted omega times) shared among the
    frame's markers by their observations: a cheap stand-in for the joint problem's
    (`osimcal.calibration.joint.joint_leverage`)."""
    present, sw = _mask(problem)
    F, M = present.shape
    J_all = _jacobian(theta, problem, present, sw)  # marker rows, then the prior's
    J = J_all[: 3 * F * M].reshape(F, 3 * M, -1)
    C = posterior_covariance(J_all.T @ J_all)
    h = ((J @ C) * J).sum(axis=2).reshape(F, M, 3).sum(axis=2)
    omega = np.ones(F) if problem.frame_weights is None else problem.frame_weights
    share = present / np.maximum(present.sum(axis=1, keepdims=True), 1)
    return h + (omega * pose_dof)[:, None] * share


def undetermined(problem: Stage1Problem, theta, names, factor_sd: float = 0.05, axes: int = 1) -> list[str]:
    """Parameters the frames and the priors barely determine: factors whose posterior SD exceeds
    `factor_sd`, displacements whose posterior SD is more than 1/sqrt(2) of their prior SD (the
    data tell less about them than the prior does). Names are the parameters' labels.

    axes : 3 for per-axis factors held together by an isotropy prior (a segment's axes
    consecutive): a segment is judged by the SD of its mean factor, and all its axes are named
    when that is above `factor_sd`. An axis no marker spreads along (a thigh's width) follows its
    segment's other axes through that prior; it does not make the segment undetermined."""
    C = posterior_covariance(stage1_hessian(problem, theta))
    P = problem.n_factors
    mean = np.kron(np.eye(P // axes), np.full((1, axes), 1.0 / axes))  # (P / axes, P)
    segment_sd = np.sqrt(np.einsum("ip,pq,iq->i", mean, C[:P, :P], mean))
    weak = np.r_[np.repeat(segment_sd > factor_sd, axes), np.sqrt(np.diag(C))[P:] > problem.offset_sd / np.sqrt(2.0)]
    return [names[i] for i in np.flatnonzero(weak)]
