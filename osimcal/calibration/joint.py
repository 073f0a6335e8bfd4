"""Stage 1 with the poses of its frames refined together with the geometry.

The paper alternates (1) geometry at fixed poses and (2) poses at fixed geometry. On the
stage's frames, that alternation converges to the stationary point of the joint problem

    min over (kappa, d, q_1..q_F) of  the stage-1 cost (`osimcal.calibration.stage1`),

but slowly along directions where a segment's length trades with its poses and marker offsets.
This module solves the joint problem directly: Levenberg-Marquardt (`osimcal.calibration.lsq`)
with analytic Jacobians (parameters from `LinearGeometry`, poses from the marker Jacobian of the
current geometry), the per-frame pose blocks eliminated by a Schur complement, bounds kept by
projection. The undamped Schur complement at the optimum is the posterior precision of the
geometry with the poses marginalised (`joint_precision`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from . import lsq
from ..kinematics.forward import apply_couplers
from .geometry import linear_geometry, scaled_model
from .stage1 import Stage1Problem, _mask, marker_parameter_jacobian, marker_parameter_parts, posterior_covariance, prior_parts

__all__ = ["solve_joint", "joint_precision", "joint_leverage", "residual_leverages", "scaled_jacobians"]


@dataclass(frozen=True)
class _State:
    theta: np.ndarray
    u: np.ndarray  # (F, n_independent)
    prob: Stage1Problem  # geometry at these poses
    q: np.ndarray
    k: np.ndarray
    d: np.ndarray
    r: np.ndarray  # (F, M, 3) scaled marker residuals
    present: np.ndarray
    sw: np.ndarray
    cost: float


def _state(problem, model, theta, u, ind, base) -> _State:
    """The residuals, cost and the problem with its geometry at the poses u."""
    q = np.tile(base, (u.shape[0], 1))
    q[:, ind] = u
    q = apply_couplers(model, q)
    prob = dataclasses.replace(problem, geometry=linear_geometry(model, q))
    present, sw = _mask(prob)
    P = prob.n_factors
    k = prob.factors(theta[:P])
    d = prob.displacement_field(theta[P:])
    x = prob.geometry.positions(k, d)
    r = np.where(present[..., None], x - np.nan_to_num(prob.targets), 0.0) * sw[..., None]
    r_prior = prior_parts(theta, prob)[0]
    return _State(theta, u, prob, q, k, d, r, present, sw, float((r**2).sum() + r_prior @ r_prior))


def _normal_equations(model, s: _State, cols, moved_by):
    """Gauss-Newton blocks of the joint problem (half the cost's gradient and Hessian): H_tt
    (n_t, n_t), g_t (n_t,), and per frame H_qq (F, n_q, n_q), H_qt (F, n_q, n_t), g_q (F, n_q),
    prior rows included. Each displacement column touches one marker, so its blocks are formed
    from that marker's rows only."""
    J_k, C = marker_parameter_parts(s.theta, s.prob, s.present, s.sw)  # (F, M, 3, P), (F, D, 3)
    F, M, _, P = J_k.shape
    r = s.r
    _, J_q = scaled_model(model, s.k, s.d).marker_jacobian(s.q)
    J_q = J_q[..., cols] * (s.sw * s.present)[..., None, None]  # (F, M, 3, n_q)
    J_k2 = J_k.reshape(F, 3 * M, P)
    J_qT = np.swapaxes(J_q.reshape(F, 3 * M, -1), 1, 2)  # (F, n_q, 3M)
    C_flat = np.moveaxis(C, 1, 0).reshape(C.shape[1], 3 * F)  # (D, 3F)
    H_kk = J_k2.reshape(-1, P).T @ J_k2.reshape(-1, P)
    H_kd = np.einsum("fjip,fji->pj", J_k[:, moved_by], C)
    H_dd = (C_flat @ C_flat.T) * (moved_by[:, None] == moved_by[None, :])
    H_tt = np.block([[H_kk, H_kd], [H_kd.T, H_dd]])
    g_t = np.r_[J_k2.reshape(-1, P).T @ r.reshape(-1), np.einsum("fji,fji->j", C, r[:, moved_by])]
    H_qq = J_qT @ np.swapaxes(J_qT, 1, 2)
    H_qd = np.swapaxes((C[:, :, None, :] @ J_q[:, moved_by])[:, :, 0], 1, 2)  # (F, n_q, D)
    H_qt = np.concatenate([J_qT @ J_k2, H_qd], axis=2)
    g_q = (J_qT @ r.reshape(F, -1, 1))[..., 0]
    r_prior, J_prior = prior_parts(s.theta, s.prob)
    H_tt += J_prior.T @ J_prior
    g_t += J_prior.T @ r_prior
    return H_tt, g_t, H_qq, H_qt, g_q


def _schur(system, lam, hold=None):
    """The damped Schur complement S, right-hand side b of the geometry step, and the pose
    blocks' solves (F, n_q, n_t + 1) to recover the pose steps. hold (F, n_q): pose coordinates
    kept where they are (their step is 0; None: none)."""
    H_tt, g_t, H_qq, H_qt, g_q = system
    n_t, n_q = H_tt.shape[0], H_qq.shape[1]
    rhs = np.concatenate([H_qt, g_q[..., None]], axis=2)
    diag_qq = np.einsum("fii->fi", H_qq)
    A_qq = H_qq + (lam * diag_qq + 1e-9)[:, :, None] * np.eye(n_q)
    if hold is not None:
        A_qq = np.where(hold[:, :, None] | hold[:, None, :], 0.0, A_qq) + hold[:, :, None] * np.eye(n_q)
        rhs = np.where(hold[..., None], 0.0, rhs)
    inv_qt = np.linalg.inv(A_qq) @ rhs  # (F, n_q, n_t + 1); faster than solve with this many right-hand sides
    S = H_tt + lam * np.diag(np.diag(H_tt) + 1e-12) - H_qt.reshape(-1, n_t).T @ inv_qt[..., :n_t].reshape(-1, n_t)
    b = -g_t + H_qt.reshape(-1, n_t).T @ inv_qt[..., n_t].reshape(-1)
    return S, b, inv_qt


def solve_joint(problem: Stage1Problem, theta0, model, q0, *, free, lower, upper, settings: lsq.LSQSettings = lsq.JOINT,
                progress=None):
    """Joint MAP estimate over theta = [kappa, delta] and the frames' free coordinates.

    Parameters
    ----------
    problem : the stage-1 problem (its geometry is rebuilt at the refined poses).
    q0 : (F, n_coordinates) starting poses; free : (n_independent,) coordinates to refine;
    lower, upper : (n_independent,) bounds of the coordinates.
    settings : `osimcal.calibration.lsq` settings (JOINT, or POLISH for the final geometry).
    progress : callable(iteration, max_iterations) after each iteration.

    Returns
    -------
    theta, q (F, n_coordinates), info dict (cost, iterations, converged: `lsq.minimise`'s).
    """
    ind = model.independent
    cols = np.flatnonzero(free)
    base = np.array(q0[0])
    lo_t, hi_t = problem.bounds()
    lo_q, hi_q = lower[cols], upper[cols]
    n_t = lo_t.size
    moved_by = problem.displacements[:, 0].astype(int)  # the marker each displacement moves
    start = _state(problem, model, np.clip(np.array(theta0, dtype=float), lo_t, hi_t), np.array(q0[:, ind], dtype=float), ind, base)

    def step(s, system, lam):
        S, b, inv_qt = _schur(system, lam, _held(s.u[:, cols], system[4], lo_q, hi_q))
        step_t = lsq.bounded_step(S, b, s.theta, lo_t, hi_t)
        step_q = -(inv_qt[..., n_t] + inv_qt[..., :n_t] @ step_t)
        theta = np.clip(s.theta + step_t, lo_t, hi_t)
        u = s.u.copy()
        u[:, cols] = np.clip(s.u[:, cols] + step_q, lo_q, hi_q)
        moved = max(np.abs(theta - s.theta).max(initial=0.0), np.abs(u - s.u).max(initial=0.0))
        return _state(problem, model, theta, u, ind, base), moved

    state, iterations, converged = lsq.minimise(start, lambda s: _normal_equations(model, s, cols, moved_by), step, settings, progress)
    return state.theta, state.q, {"cost": state.cost, "iterations": iterations, "converged": converged}


def _held(u, g_q, lo, hi) -> np.ndarray:
    """(F, n_q) the pose coordinates on a bound whose gradient g_q (F, n_q) pushes them out:
    held there for the step (projected Levenberg-Marquardt, as the IK's), released as soon as it
    points inside. Clipping their free step instead spoils every other step of the frame."""
    return ((u <= lo + 1e-12) & (g_q > 0)) | ((u >= hi - 1e-12) & (g_q < 0))


def _state_at(problem: Stage1Problem, theta, model, q) -> _State:
    ind = model.independent
    return _state(problem, model, np.asarray(theta, dtype=float), np.array(q[:, ind], dtype=float), ind, np.array(q[0]))


def _precision_of(problem: Stage1Problem, model, s: _State, cols) -> np.ndarray:
    S, _, _ = _schur(_normal_equations(model, s, cols, problem.displacements[:, 0].astype(int)), 0.0)
    return S


def joint_precision(problem: Stage1Problem, theta, model, q, *, free) -> np.ndarray:
    """The posterior precision of theta at (theta, q) with the poses marginalised: the undamped
    Schur complement of the joint Gauss-Newton Hessian (n_t, n_t)."""
    return _precision_of(problem, model, _state_at(problem, theta, model, q), np.flatnonzero(free))


def scaled_jacobians(problem: Stage1Problem, theta, model, q, *, free, precision=None):
    """The joint problem's parts at (theta, q), in scaled residual units: the state, J_t (F, 3M, n_t)
    and J_q (F, 3M, n_q) the residuals' Jacobians in the geometry and the free coordinates,
    A_inv (F, n_q, n_q) each frame's inverse pose Hessian and C (n_t, n_t) the posterior covariance
    of theta, poses marginalised (the inverse of `precision` when given: `joint_precision`'s)."""
    cols = np.flatnonzero(free)
    s = _state_at(problem, theta, model, q)
    F, M = s.present.shape
    J_t = marker_parameter_jacobian(s.theta, s.prob, s.present, s.sw).reshape(F, 3 * M, -1)
    _, J_q = scaled_model(model, s.k, s.d).marker_jacobian(s.q)
    J_q = (J_q[..., cols] * (s.sw * s.present)[..., None, None]).reshape(F, 3 * M, -1)
    A_inv = np.linalg.inv(np.swapaxes(J_q, 1, 2) @ J_q + 1e-9 * np.eye(cols.size))
    S = _precision_of(problem, model, s, cols) if precision is None else precision
    return s, J_t, J_q, A_inv, posterior_covariance(S)


def pose_eliminated(J_t, J_q, A_inv, JtV, JqV) -> np.ndarray:
    """(n_t, J) K^T V for residual directions V (F, 3M, J), K = J_t - J_q A^-1 J_q^T J_t the
    pose-eliminated Jacobian (`scaled_jacobians`' parts), from JtV = sum_f J_t^T V (n_t, J) and
    JqV = J_q^T V per frame (F, n_q, J): how the geometry's normal equations see them once each
    frame's pose has taken its share."""
    return JtV - np.einsum("fxq,fxt,fqj->tj", J_q, J_t, A_inv @ JqV, optimize=True)


def joint_leverage(problem: Stage1Problem, theta, model, q, *, free) -> np.ndarray:
    """(F, M) the leverage of each marker's residuals (summed over its axes) in the joint problem
    at (theta, q) (`residual_leverages`). The leverages sum to the effective number of parameters
    the data determine (`osimcal.calibration.noise`)."""
    s, J_t, J_q, A_inv, C = scaled_jacobians(problem, theta, model, q, free=free)
    F, M = s.present.shape
    omega = np.ones(F) if problem.frame_weights is None else problem.frame_weights
    return residual_leverages(J_t, J_q, A_inv, C, omega).reshape(F, M, 3).sum(axis=2)


def residual_leverages(J_t, J_q, A_inv, C, omega) -> np.ndarray:
    """(F, 3M) the diagonal of the joint problem's Gauss-Newton hat matrix, from
    `scaled_jacobians`' parts: the frame's own pose's part (J_q A^-1 J_q^T) plus the geometry's once
    the pose is eliminated (K C K^T, K = J_t - J_q A^-1 J_q^T J_t). A frame that counts as omega
    (F,) of an independent observation (`frame_weights`) has a pose that counts as omega of one
    too: its pose part is scaled by omega."""
    K = J_t - J_q @ (A_inv @ (np.swapaxes(J_q, 1, 2) @ J_t))
    return omega[:, None] * ((J_q @ A_inv) * J_q).sum(axis=2) + ((K @ C) * K).sum(axis=2)
