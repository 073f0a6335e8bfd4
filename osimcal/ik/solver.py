"""The least-squares core of inverse kinematics: weighted marker least squares per frame, many
frames at once.

For every frame n the solver minimises

    sum_k w_k |x_k(q_n) - e_nk|^2  +  sum_c w_c (q_nc - v_nc)^2

over the free coordinates (independent, not locked), with the clamped coordinates kept inside
their ranges, coupled coordinates following their constraints, and markers missing in a frame
left out of that frame. The minimisation is a projected Levenberg-Marquardt iteration with
analytic Jacobians (`normal.normal_equations`) whose normal equations are formed and solved for
all active frames in one batched numpy call per iteration. Its settings are `LeastSquares`.

How a whole trial is started and kept continuous is in `trial` and `starts`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..kinematics.forward import apply_couplers, kinematic_state, marker_arrays, markers_from_state
from .normal import moves, normal_equations, pair_terms, tree_structure

__all__ = ["IKProblem", "LeastSquares", "SETTINGS", "solve_batch", "marker_errors", "weighted_rms"]


@dataclass(frozen=True)
class LeastSquares:
    """Settings of the least-squares core (one place).

    tolerance : a frame has converged when its Gauss-Newton step moves no coordinate by more
        than this (rad or m; 1e-6 rad moves a marker 1 m away by 1 micrometre) ...
    rms_tolerance, rms_relative : ... or would lower its weighted RMS marker error by less than
        rms_tolerance (m) or rms_relative of it, whichever is larger (a fit 10 cm off converges
        to a micrometre: Gauss-Newton creeps when the residuals are large).
    max_iterations : cost evaluations per frame.
    initial_damping : Levenberg-Marquardt damping at the start, relative to the diagonal.
    max_step : no coordinate moves more than this in one step (rad or m): Gauss-Newton steps
        along a direction the markers barely see would otherwise fly from bound to bound.
    flat_damping : a damping floor, in m^2 per rad^2 (or per m^2) times the frame's marker
        weights: steps along a direction that moves the markers by less than about
        sqrt(flat_damping) m per rad (a joint near gimbal lock) are held back, so that the
        solver does not chase gains of micrometres across the floor of such a valley, frame
        by frame in different directions, and it stays near its start there.
    """

    tolerance: float = 1e-6
    rms_tolerance: float = 1e-7
    rms_relative: float = 1e-5
    max_iterations: int = 100
    initial_damping: float = 1e-5
    max_step: float = 0.5
    flat_damping: float = 1e-6


SETTINGS = LeastSquares()

STIFF = 1e6
"""An enforced point constraint weighs this many times the heaviest marker."""


@dataclass(frozen=True, eq=False)
class IKProblem:
    """What is solved: the model, the tracked markers, weights, tasks and bounds.

    markers : (K,) indices into model.markers of the tracked markers.
    targets : (N, K, 3) measured positions (m), NaN where missing.
    weights : (K,) marker weights (> 0).
    free : (n_independent,) True where the solver may move the coordinate.
    lower, upper : (n_independent,) bounds (-inf/inf where unclamped).
    base : (n_coordinates,) values of the coordinates that are not free (locked: their default).
    task_index : (C,) indices into the independent coordinates of coordinate tasks.
    task_values : (N, C) their target values (rad / m); task_weights : (C,).
    constraint_weight : weight of the model's point constraints' squared gaps (1/m^2 units of
        the marker weights); infinite (OpenSim's default: enforced) becomes `STIFF` times the
        largest marker weight, which leaves gaps of nanometres.
    """

    model: object
    markers: np.ndarray
    targets: np.ndarray
    weights: np.ndarray
    free: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    base: np.ndarray
    task_index: np.ndarray
    task_values: np.ndarray
    task_weights: np.ndarray
    constraint_weight: float = np.inf

    @property
    def n_frames(self) -> int:
        return self.targets.shape[0]

    def full(self, u: np.ndarray) -> np.ndarray:
        """Coordinates (n, n_coordinates) from independent values u (n, n_independent)."""
        q = np.broadcast_to(self.base, (u.shape[0], self.base.size)).copy()
        q[:, self.model.independent] = u
        return apply_couplers(self.model, q)

    @cached_property
    def bodies_local(self) -> tuple:
        """(bodies (K,), locations in their bodies (K, 3)) of the tracked markers."""
        return marker_arrays(self.model, self.markers)

    @cached_property
    def tree(self):
        return tree_structure(self.model, self.bodies_local[0], np.flatnonzero(self.free))

    @cached_property
    def pairs(self):
        """(bodies_1, locations_1, bodies_2, locations_2, moves_1, moves_2, weight) of the model's
        point constraints, or None when it has none."""
        points = self.model.point_constraints
        if not points or self.constraint_weight == 0:
            return None
        b1, b2 = (np.array([getattr(c, f"body_{k}") for c in points], dtype=int) for k in (1, 2))
        l1, l2 = (np.array([getattr(c, f"location_{k}") for c in points]).reshape(-1, 3) for k in (1, 2))
        weight = STIFF * float(self.weights.max()) if np.isinf(self.constraint_weight) else float(self.constraint_weight)
        return b1, l1, b2, l2, moves(self.model, self.tree, b1), moves(self.model, self.tree, b2), weight

    @cached_property
    def task_columns(self) -> tuple:
        """(task rows, their free columns) of the coordinate tasks on free coordinates."""
        col = {c: i for i, c in enumerate(np.flatnonzero(self.free))}
        rows = [t for t, c in enumerate(self.task_index) if c in col]
        return np.array(rows, dtype=int), np.array([col[self.task_index[t]] for t in rows], dtype=int)

    def markers_at(self, u) -> np.ndarray:
        """Tracked marker positions (n, K, 3) at independent values u (n, n_independent)."""
        return markers_from_state(kinematic_state(self.model, self.full(u), couple=False), *self.bodies_local)


def evaluate(problem: IKProblem, u, frames, jacobian: bool = True):
    """Cost (n,), gradient (n, F) and Gauss-Newton matrix (n, F, F) over the free coordinates."""
    state = kinematic_state(problem.model, problem.full(u), jacobian=jacobian, couple=False, accumulate=False)
    x = markers_from_state(state, *problem.bodies_local)
    targets = problem.targets[frames]
    present = ~np.isnan(targets[..., 0])
    w = np.where(present, problem.weights, 0.0)  # (n, K)
    diff = np.where(present[..., None], x - np.nan_to_num(targets), 0.0)
    cost = np.einsum("nk,nki,nki->n", w, diff, diff)
    task_diff = u[:, problem.task_index] - problem.task_values[frames]
    cost = cost + (problem.task_weights * task_diff**2).sum(axis=1)
    pairs = problem.pairs
    if pairs is not None:
        x1, x2 = markers_from_state(state, pairs[0], pairs[1]), markers_from_state(state, pairs[2], pairs[3])
        cost = cost + pairs[6] * ((x1 - x2) ** 2).sum(axis=(1, 2))
    if not jacobian:
        return cost, None, None
    extra = None if pairs is None else pair_terms(state, x1, x2, pairs[4], pairs[5], pairs[6], problem.tree)
    grad, H = normal_equations(state, x, w, diff, problem.tree, extra)
    rows, cols = problem.task_columns
    if rows.size:
        grad[:, cols] += problem.task_weights[rows] * task_diff[:, rows]
        H[:, cols, cols] += problem.task_weights[rows]
    return cost, grad, H


def weighted_rms(problem: IKProblem, cost, frames) -> np.ndarray:
    """sqrt(cost / sum of the weights present) per frame: an RMS-like error in metres."""
    present = ~np.isnan(problem.targets[frames, :, 0])
    total = np.maximum((present * problem.weights).sum(axis=1), 1e-30)
    return np.sqrt(np.maximum(cost, 0.0) / total)


def _damped_steps(g, H, lam, floor, hold, max_step):
    """Levenberg-Marquardt steps (n, F) with the held coordinates fixed, and the scale (n,) that
    capped them at `max_step`: damping lam times the diagonal (Marquardt) plus `floor` (n,)."""
    F = g.shape[1]
    eye = np.eye(F)
    diag = np.einsum("nii->ni", H)
    A = H + (lam[:, None] * (diag + 1e-9 * (1.0 + diag.max(axis=1, keepdims=True))) + floor[:, None])[:, :, None] * eye
    A = np.where(hold[:, :, None] | hold[:, None, :], 0.0, A) + hold[:, :, None] * eye
    step = np.linalg.solve(A, np.where(hold, 0.0, -g)[..., None])[..., 0]
    scale = np.minimum(1.0, max_step / np.maximum(np.abs(step).max(axis=1), 1e-300))
    return step * scale[:, None], scale


def solve_batch(problem: IKProblem, u0, frames=None, *, max_iterations: int | None = None, tolerance: float | None = None,
                settings: LeastSquares = SETTINGS):
    """Projected Levenberg-Marquardt on the given frames at once.

    Coordinates on a bound are held there while the gradient pushes them out and released as
    soon as it points inside. A frame stops when, at small damping, its step is below the
    tolerances (`LeastSquares`), before that step is even tried; or when no step lowers its cost.

    u0 : (n, n_independent) starting values for `frames` (indices into the problem's frames);
    max_iterations, tolerance : override the settings'.

    Returns u (n, n_independent), cost (n,), iterations (n,): steps tried, and
    max_iterations + 1 for a frame that had not settled when they ran out.
    """
    cap = settings.max_iterations if max_iterations is None else max_iterations
    tol = settings.tolerance if tolerance is None else tolerance
    frames = np.arange(problem.n_frames) if frames is None else np.asarray(frames)
    free = np.flatnonzero(problem.free)
    lo, hi = problem.lower[free], problem.upper[free]
    u = np.array(u0, dtype=float)
    u[:, free] = np.clip(u[:, free], lo, hi)
    n = len(frames)
    cost, grad, H = evaluate(problem, u, frames)
    total_weight = np.maximum((~np.isnan(problem.targets[frames, :, 0]) * problem.weights).sum(axis=1), 1e-30)
    lam, nu = np.full(n, settings.initial_damping), np.full(n, 2.0)
    iterations = np.zeros(n, dtype=int)
    active = np.ones(n, dtype=bool)
    for _ in range(cap):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        ua, g, Ha = u[idx][:, free], grad[idx], H[idx]
        hold = ((ua <= lo + 1e-12) & (g > 0)) | ((ua >= hi - 1e-12) & (g < 0))
        step, scale = _damped_steps(g, Ha, lam[idx], settings.flat_damping * total_weight[idx], hold, settings.max_step)
        moved = np.clip(ua + step, lo, hi) - ua
        predicted = -(np.einsum("ni,ni->n", g, moved) + 0.5 * np.einsum("ni,nij,nj->n", moved, Ha, moved))
        c = cost[idx]
        gain = np.sqrt(c / total_weight[idx]) - np.sqrt(np.maximum(c - predicted, 0.0) / total_weight[idx])  # m
        rms = np.sqrt(c / total_weight[idx])
        small_gain = (gain < np.maximum(settings.rms_tolerance, settings.rms_relative * rms)) & (gain < 0.01 * rms)  # a near-exact fit goes on to the step tolerance
        small_step = (lam[idx] <= 1.0) & (scale == 1.0) & (np.abs(moved).max(axis=1) < tol)
        settled = small_step | ((lam[idx] <= 1.0) & (scale == 1.0) & small_gain)
        # a step below the tolerance is taken without trying it: it is safe, and the last one
        # of a quadratically converging fit is what brings it to the tolerance
        last = idx[small_step]
        u[last[:, None], free] = np.clip(ua[small_step] + moved[small_step], lo, hi)
        cost[last] = np.maximum(c[small_step] - predicted[small_step], 0.0)
        active[idx[settled]] = False
        keep = ~settled
        idx, moved, predicted, c = idx[keep], moved[keep], predicted[keep], c[keep]
        if idx.size == 0:
            break
        trial = u[idx].copy()
        trial[:, free] += moved
        trial[:, free] = np.clip(trial[:, free], lo, hi)
        c_new, g_new, H_new = evaluate(problem, trial, frames[idx])
        iterations[idx] += 1
        better = c_new < c
        rho = (c - c_new) / np.maximum(predicted, 1e-300)
        acc = idx[better]
        u[acc], cost[acc], grad[acc], H[acc] = trial[better], c_new[better], g_new[better], H_new[better]
        lam[acc] *= np.maximum(1.0 / 3.0, 1.0 - (2.0 * np.minimum(rho[better], 1.0) - 1.0) ** 3)
        nu[acc] = 2.0
        rej = idx[~better]
        lam[rej] *= nu[rej]
        nu[rej] *= 2.0
        # no step lowers the cost any more (rounding level), or the damping has run away
        stuck = (~better & (c - c_new > -1e-15 * c) & (lam[idx] > 1.0)) | (lam[idx] > 1e12)
        active[idx[stuck]] = False
    iterations[active] = cap + 1
    return u, cost, iterations


def marker_errors(problem: IKProblem, u) -> np.ndarray:
    """Distances (N, K) in metres between model and measured markers (NaN where missing)."""
    out = np.empty(problem.targets.shape[:2])
    for start in range(0, problem.n_frames, 2000):
        frames = np.arange(start, min(problem.n_frames, start + 2000))
        out[frames] = np.linalg.norm(problem.markers_at(u[frames]) - problem.targets[frames], axis=-1)
    return out
