"""Stage 1 with the poses of its frames refined together with the geometry.

The paper alternates (1) geometry at fixed poses and (2) poses at fixed geometry. On the
stage's frames, that alternation converges to the stationary point of the joint problem

    min over (kappa, d, q_1..q_F) of  sum_f sum_m w_m |x_m(q_f; k, d) - e_fm|^2 + regulariser,

but slowly along directions where a segment's length trades with its poses and marker offsets.
This module solves the joint problem directly: Levenberg-Marquardt with analytic Jacobians
(parameters from `LinearGeometry`, poses from the marker Jacobian of the current geometry),
the per-frame pose blocks eliminated by a Schur complement, bounds kept by projection. The
outer loop (stage 2 IK of every frame, the 5 % stop rule) is unchanged.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..kinematics.forward import apply_couplers
from .geometry import linear_geometry, scaled_model
from .stage1 import Stage1Problem, _mask, marker_parameter_jacobian, regularisation_weight

__all__ = ["solve_joint"]


def _state(problem, model, theta, u, ind, base):
    """Residual vector parts, cost, and the problem with geometry at the poses u."""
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
    mu = regularisation_weight(prob, sw)
    cost = float((r**2).sum() + (mu * theta[P:]) @ (mu * theta[P:]))
    return prob, q, k, d, r, present, sw, mu, cost


def solve_joint(problem: Stage1Problem, theta0, model, q0, *, free, lower, upper, max_iterations: int = 15,
                min_decrease: float = 1e-5):
    """Joint least squares over theta = [kappa, delta] and the frames' free coordinates.

    Parameters
    ----------
    problem : the stage-1 problem (its geometry is rebuilt at the refined poses).
    q0 : (F, n_coordinates) starting poses; free : (n_independent,) coordinates to refine;
    lower, upper : (n_independent,) bounds of the coordinates.
    min_decrease : stop when an iteration lowers the cost by less than this fraction.

    Returns
    -------
    theta, q (F, n_coordinates), info dict (cost, iterations).
    """
    ind = model.independent
    cols = np.flatnonzero(free)
    base = np.array(q0[0])
    u = np.array(q0[:, ind], dtype=float)
    theta = np.array(theta0, dtype=float)
    P, D = problem.n_factors, len(problem.displacements)
    lo_t = np.r_[np.full(P, problem.kappa_bounds[0]), np.full(D, -problem.max_displacement)]
    hi_t = np.r_[np.full(P, problem.kappa_bounds[1]), np.full(D, problem.max_displacement)]
    theta = np.clip(theta, lo_t, hi_t)
    lo_q, hi_q = lower[cols], upper[cols]
    prob, q, k, d, r, present, sw, mu, cost = _state(problem, model, theta, u, ind, base)
    lam = 1e-4
    F, n_t, n_q = u.shape[0], theta.size, cols.size
    iteration = 0
    for iteration in range(1, max_iterations + 1):
        J_t = marker_parameter_jacobian(theta, prob, present, sw).reshape(F, -1, n_t)  # (F, 3M, n_t)
        _, J_q = scaled_model(model, k, d).marker_jacobian(q)
        J_q = (J_q[..., cols] * (sw * present)[..., None, None]).reshape(F, -1, n_q)  # (F, 3M, n_q)
        rf = r.reshape(F, -1)
        J_t2 = J_t.reshape(-1, n_t)
        H_tt = J_t2.T @ J_t2
        H_tt[P:, P:] += mu**2 * np.eye(D)
        g_t = J_t2.T @ rf.reshape(-1)
        g_t[P:] += mu**2 * theta[P:]
        J_qT = np.swapaxes(J_q, 1, 2)
        H_qq = J_qT @ J_q  # (F, n_q, n_q)
        H_qt = J_qT @ J_t  # (F, n_q, n_t)
        g_q = (J_qT @ rf[..., None])[..., 0]
        rhs = np.concatenate([H_qt, g_q[..., None]], axis=2)
        diag_qq = np.einsum("fii->fi", H_qq)
        while True:
            A_qq = H_qq + (lam * diag_qq + 1e-9)[:, :, None] * np.eye(n_q)
            inv_qt = np.linalg.solve(A_qq, rhs)  # (F, n_q, n_t + 1)
            S = H_tt + lam * np.diag(np.diag(H_tt) + 1e-12) - H_qt.reshape(-1, n_t).T @ inv_qt[..., :n_t].reshape(-1, n_t)
            b = -g_t + H_qt.reshape(-1, n_t).T @ inv_qt[..., n_t].reshape(-1)
            hold = ((theta <= lo_t + 1e-15) & (b < 0)) | ((theta >= hi_t - 1e-15) & (b > 0))
            S_h = np.where(hold[:, None] | hold[None, :], 0.0, S) + np.diag(hold.astype(float))
            step_t = np.linalg.solve(S_h, np.where(hold, 0.0, b))
            step_q = -(inv_qt[..., n_t] + inv_qt[..., :n_t] @ step_t)
            theta_new = np.clip(theta + step_t, lo_t, hi_t)
            u_new = u.copy()
            u_new[:, cols] = np.clip(u[:, cols] + step_q, lo_q, hi_q)
            state = _state(problem, model, theta_new, u_new, ind, base)
            if state[-1] <= cost or lam > 1e8:
                break
            lam *= 10.0
        if state[-1] > cost:
            break
        moved = max(np.abs(theta_new - theta).max(), np.abs(u_new - u).max())
        decrease = (cost - state[-1]) / max(cost, 1e-300)
        theta, u = theta_new, u_new
        prob, q, k, d, r, present, sw, mu, cost = state
        lam = max(lam / 10.0, 1e-4)  # a floor keeps steps short along nearly free directions
        if moved < 1e-6 or decrease < min_decrease:
            break
    return theta, q, {"cost": cost, "iterations": iteration}
