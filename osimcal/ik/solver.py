"""Batched inverse kinematics: weighted marker least squares per frame, many frames at once.

For every frame n the solver minimises

    sum_k w_k |x_k(q_n) - e_nk|^2  +  sum_c w_c (q_nc - v_nc)^2

over the free coordinates (independent, not locked), with the clamped coordinates kept inside
their ranges, coupled coordinates following their constraints, and markers missing in a frame
left out of that frame. The minimisation is a projected Levenberg-Marquardt iteration with
analytic Jacobians whose normal equations are formed and solved for all active frames in one
batched numpy call per iteration.

A trial is solved coarse to fine: every `stride`-th frame sequentially, each warm-started from
the previous one (the first from a rigid fit of the root segment with several starts), then all
frames together, each started from the interpolation of its coarse neighbours. Frames are
processed in chunks so that memory stays bounded on long trials.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..kinematics.forward import apply_couplers, cross, kinematic_state, markers_from_state
from ..kinematics.transforms import skew
from ..model.types import GROUND

__all__ = ["IKProblem", "solve_batch", "solve_from_first", "solve_robust", "solve_trial", "solve_warm", "marker_errors"]


@dataclass(frozen=True)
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

    @property
    def n_frames(self) -> int:
        return self.targets.shape[0]

    def full(self, u: np.ndarray) -> np.ndarray:
        """Coordinates (n, n_coordinates) from independent values u (n, n_independent)."""
        q = np.broadcast_to(self.base, (u.shape[0], self.base.size)).copy()
        q[:, self.model.independent] = u
        return apply_couplers(self.model, q)


def _bodies_local(problem):
    model = problem.model
    bodies = np.array([model.markers[k].body for k in problem.markers], dtype=int)
    local = np.array([model.markers[k].location_in_body for k in problem.markers]).reshape(-1, 3)
    return bodies, local


def normal_equations(state, bodies, x, w, diff, free):
    """Gradient (n, F) and Gauss-Newton matrix (n, F, F) of sum_k w_k |x_k - e_k|^2 / 2.

    Summed per body rather than per marker. With the body's Jacobian rows A_b = [W_b | V_b]
    (F x 6) and J_k = V_b - [x_k]x W_b for marker k on body b, sum_k w_k J_k^T J_k equals
    A_b M_b A_b^T where M_b (6 x 6) holds the weighted moments of the body's markers
    (sum w (|x|^2 I - x x^T), sum w x, sum w), so marker Jacobians are never formed.
    """
    n, F = x.shape[0], free.size
    used, slot = np.unique(bodies, return_inverse=True)
    S = np.zeros((bodies.size, used.size))
    S[np.arange(bodies.size), slot] = 1.0  # marker -> body (one-hot): sums per body are products
    A = np.concatenate([state.W[:, used][:, :, free, :], state.V[:, used][:, :, free, :]], axis=3)  # (n, B', F, 6)
    wx = w[:, :, None] * x  # (n, K, 3)
    S1 = np.swapaxes(np.swapaxes(wx, 1, 2) @ S, 1, 2)  # (n, B', 3)
    outer = (wx[:, :, :, None] * x[:, :, None, :]).reshape(n, -1, 9)  # (n, K, 9)
    XX = np.swapaxes(np.swapaxes(outer, 1, 2) @ S, 1, 2).reshape(n, used.size, 3, 3)
    M = np.zeros((n, used.size, 6, 6))
    M[:, :, :3, :3] = np.einsum("nbii->nb", XX)[:, :, None, None] * np.eye(3) - XX
    K = skew(S1)
    M[:, :, :3, 3:] = K
    M[:, :, 3:, :3] = -K
    M[:, :, 3:, 3:] = (w @ S)[:, :, None, None] * np.eye(3)
    r = np.concatenate([np.swapaxes(np.swapaxes(w[:, :, None] * cross(x, diff), 1, 2) @ S, 1, 2),
                        np.swapaxes(np.swapaxes(w[:, :, None] * diff, 1, 2) @ S, 1, 2)], axis=2)  # (n, B', 6)
    G = A @ M  # (n, B', F, 6)
    A2 = np.swapaxes(A, 1, 2).reshape(n, F, -1)
    G2 = np.swapaxes(G, 1, 2).reshape(n, F, -1)
    H = G2 @ np.swapaxes(A2, 1, 2)
    grad = (A2 @ r.reshape(n, -1, 1))[..., 0]
    return grad, H


def _evaluate(problem: IKProblem, u, frames, bodies, local, jacobian: bool):
    """Cost (n,), gradient (n, F) and Gauss-Newton matrix (n, F, F) over the free coordinates."""
    q = problem.full(u)
    state = kinematic_state(problem.model, q, jacobian=jacobian, couple=False)
    x = markers_from_state(state, bodies, local)
    targets = problem.targets[frames]
    present = ~np.isnan(targets[..., 0])
    w = np.where(present, problem.weights, 0.0)  # (n, K)
    diff = np.where(present[..., None], x - np.nan_to_num(targets), 0.0)
    cost = np.einsum("nk,nki,nki->n", w, diff, diff)
    task_diff = u[:, problem.task_index] - problem.task_values[frames]
    cost = cost + (problem.task_weights * task_diff**2).sum(axis=1)
    if not jacobian:
        return cost, None, None, x
    free = np.flatnonzero(problem.free)
    grad, H = normal_equations(state, bodies, x, w, diff, free)
    if problem.task_index.size:
        col = {c: i for i, c in enumerate(free)}
        for t, c in enumerate(problem.task_index):
            if c in col:
                i = col[c]
                grad[:, i] += problem.task_weights[t] * task_diff[:, t]
                H[:, i, i] += problem.task_weights[t]
    return cost, grad, H, x


def solve_batch(problem: IKProblem, u0, frames=None, *, max_iterations: int = 100, tolerance: float = 1e-6):
    """Projected Levenberg-Marquardt on the given frames at once.

    Parameters
    ----------
    u0 : (n, n_independent) starting values for `frames` (indices into the problem's frames).
    tolerance : a frame stops when its largest step is below this (rad or m; 1e-6 rad moves a
        marker 1 m away by 1 micrometre) or its cost falls by less than 1e-12 relative.

    Returns
    -------
    u (n, n_independent), cost (n,), iterations (n,)
    """
    frames = np.arange(problem.n_frames) if frames is None else np.asarray(frames)
    bodies, local = _bodies_local(problem)
    free = np.flatnonzero(problem.free)
    lo, hi = problem.lower[free], problem.upper[free]
    u = np.array(u0, dtype=float)
    u[:, free] = np.clip(u[:, free], lo, hi)
    n = len(frames)
    cost, grad, H, _ = _evaluate(problem, u, frames, bodies, local, True)
    lam = np.full(n, 1e-5)
    iterations = np.zeros(n, dtype=int)
    active = np.ones(n, dtype=bool)
    eye = np.eye(free.size)
    for _ in range(max_iterations):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        ua = u[idx]
        g, Ha = grad[idx], H[idx]
        # Coordinates pressed against a bound by the gradient are held there this step.
        at_lo = (ua[:, free] <= lo + 1e-12) & (g > 0)
        at_hi = (ua[:, free] >= hi - 1e-12) & (g < 0)
        hold = at_lo | at_hi
        diag = np.einsum("nii->ni", Ha)
        A = Ha + (lam[idx, None] * (diag + 1e-9))[:, :, None] * eye
        A = np.where(hold[:, :, None] | hold[:, None, :], 0.0, A) + hold[:, :, None] * eye
        rhs = np.where(hold, 0.0, -g)
        step = np.linalg.solve(A, rhs[..., None])[..., 0]
        trial = ua.copy()
        trial[:, free] = np.clip(ua[:, free] + step, lo, hi)
        c_new, g_new, H_new, _ = _evaluate(problem, trial, frames[idx], bodies, local, True)
        better = c_new <= cost[idx]
        moved = np.abs(trial[:, free] - ua[:, free]).max(axis=1)
        decrease = (cost[idx] - c_new) / np.maximum(cost[idx], 1e-30)
        acc = idx[better]
        u[acc], cost[acc], grad[acc], H[acc] = trial[better], c_new[better], g_new[better], H_new[better]
        lam[acc] = np.maximum(lam[acc] / 10.0, 1e-12)
        lam[idx[~better]] *= 8.0
        iterations[idx] += 1
        done = (better & ((moved < tolerance) | (decrease < 1e-10))) | (lam[idx] > 1e12)
        active[idx[done]] = False
    return u, cost, iterations


def _root_starts(problem: IKProblem, u0, frames, headings=(0.0, np.pi / 2, np.pi, -np.pi / 2)):
    """Starting points (S, F, n_independent) for frames F: the root joint fitted alone to its
    own markers for each heading (best first), then u0 itself; and (F,) whether those fits
    settle the heading: every other heading's fit reached the best one's orientation or fits
    the root's markers at least 4 times worse (squared distances)."""
    model = problem.model
    frames = np.asarray(frames)
    plain = np.broadcast_to(u0, (1, frames.size, u0.size)).copy()
    root_bodies = [b for b, body in enumerate(model.bodies) if body.parent == GROUND]
    if not root_bodies:
        return plain, np.zeros(frames.size, dtype=bool)
    root = root_bodies[0]
    joint = model.joints[model.bodies[root].joint]
    ind = list(model.independent)
    root_free = np.zeros_like(problem.free)
    for c in joint.coordinates:
        if c in ind and problem.free[ind.index(c)]:
            root_free[ind.index(c)] = True
    on_root = np.array([model.markers[k].body == root for k in problem.markers])
    if root_free.sum() < 6 or on_root.sum() < 3:
        return plain, np.zeros(frames.size, dtype=bool)
    headings = np.asarray(headings, dtype=float)
    H = headings.size
    targets = problem.targets[np.repeat(frames, H)][:, on_root]
    # The root and its markers alone: fitting it needs no other body's kinematics.
    alone = dataclasses.replace(model, bodies=(dataclasses.replace(model.bodies[root], joint=0),),
                                joints=(dataclasses.replace(joint, child=0),), frames={},
                                markers=tuple(dataclasses.replace(model.markers[k], body=0) for k in problem.markers[on_root]))
    sub = IKProblem(alone, np.arange(int(on_root.sum())), targets, problem.weights[on_root], root_free, problem.lower,
                    problem.upper, problem.base, np.zeros(0, int), np.zeros((targets.shape[0], 0)), np.zeros(0))
    u = np.repeat(np.broadcast_to(u0, (frames.size, u0.size)), H, axis=0)
    # Root translation at the centroid of its markers, turned to each heading about the vertical.
    with np.errstate(invalid="ignore"):
        centre = np.nanmean(targets, axis=1)
    rotations = [k for k in joint.coordinates if model.coordinates[k].motion_type == "rotational"]
    translations = [k for k in joint.coordinates if model.coordinates[k].motion_type == "translational"]
    for axis_i, k in enumerate(translations[:3]):
        if k in ind:
            u[:, ind.index(k)] = np.where(np.isnan(centre[:, axis_i]), u[:, ind.index(k)], centre[:, axis_i])
    vertical = [k for k in rotations if np.allclose(np.abs(_axis_of(joint, k)), [0, 1, 0])]
    if vertical and vertical[0] in ind:
        u[:, ind.index(vertical[0])] += np.tile(headings, frames.size)
    u_fit, cost, _ = solve_batch(sub, u, np.arange(targets.shape[0]), max_iterations=60, tolerance=1e-5)
    u_fit = u_fit.reshape(frames.size, H, -1)
    order = np.argsort(cost.reshape(frames.size, H), axis=1)
    ranked = np.take_along_axis(u_fit, order[:, :, None], axis=1).transpose(1, 0, 2)
    ranked_cost = np.take_along_axis(cost.reshape(frames.size, H), order, axis=1).T  # (H, F)
    settled = np.zeros(frames.size, dtype=bool)
    if H > 1:
        R = _root_rotation(problem, ranked.reshape(H * frames.size, -1)).reshape(H, frames.size, 3, 3)
        same = np.abs(R - R[:1]).max(axis=(2, 3)) < 1e-3
        settled = np.all(same[1:] | (ranked_cost[1:] > 4.0 * ranked_cost[:1]), axis=0)
    return np.concatenate([ranked, plain], axis=0), settled


def _root_rotation(problem: IKProblem, u) -> np.ndarray:
    """(n, 3, 3) orientation in ground of the (first) root body at independent values u (n, n_ind)."""
    model = problem.model
    root = next(b for b, body in enumerate(model.bodies) if body.parent == GROUND)
    return kinematic_state(model, problem.full(u), couple=False).R[:, root]


def _axis_of(joint, coordinate: int) -> np.ndarray:
    for ax in joint.axes:
        if ax.coordinate == coordinate and ax.kind == "rotation":
            return ax.axis
    return np.zeros(3)


def _weighted_rms(problem: IKProblem, cost, frames) -> np.ndarray:
    """sqrt(cost / sum of the weights present) per frame: an RMS-like error in metres."""
    present = ~np.isnan(problem.targets[frames, :, 0])
    total = np.maximum((present * problem.weights).sum(axis=1), 1e-30)
    return np.sqrt(cost / total)


POOR_FIT = 0.04
"""A warm-started anchor fit whose weighted RMS exceeds this (m) is retried robustly."""


def _branch_score(angles, default, lo, hi) -> np.ndarray:
    """Lower is more plausible: angles outside their ranges first, then distance to default."""
    outside = ((angles < lo) | (angles > hi)).sum(axis=1)
    return 1e3 * outside + ((angles - default) ** 2).sum(axis=1)


def canonical_angles(problem: IKProblem, u, frames=None) -> np.ndarray:
    """The same poses with angles that only matter modulo 2 pi wrapped to (-pi, pi], and each
    three-rotation joint on the Euler branch inside its coordinate ranges and nearest its
    default angles: (a, b, c) and (a + pi, pi - b, c + pi) give one rotation for orthogonal
    axes. A switch is made only where the marker positions are unchanged (checked)."""
    model = problem.model
    periodic = periodic_coordinates(model, problem)
    out = np.array(u, dtype=float)
    out[:, periodic] = (out[:, periodic] + np.pi) % (2 * np.pi) - np.pi
    ind = list(model.independent)
    default = problem.base[model.independent]
    lo = np.array([model.coordinates[i].range[0] for i in model.independent])
    hi = np.array([model.coordinates[i].range[1] for i in model.independent])
    bodies, local = _bodies_local(problem)
    for joint in model.joints:
        rot = [ax for ax in joint.axes if ax.kind == "rotation" and ax.coordinate >= 0]
        cols = [ind.index(ax.coordinate) for ax in rot if ax.coordinate in ind]
        if len(rot) != 3 or len(cols) != 3 or not periodic[cols].all():
            continue
        axes = np.array([ax.axis for ax in rot])
        if not np.allclose(axes @ axes.T, np.eye(3), atol=1e-12):
            continue
        alt = out.copy()
        alt[:, cols] = out[:, cols] + np.array([np.pi, 0.0, np.pi])
        alt[:, cols[1]] = np.pi - out[:, cols[1]]
        alt[:, cols] = (alt[:, cols] + np.pi) % (2 * np.pi) - np.pi
        nearer = _branch_score(alt[:, cols], default[cols], lo[cols], hi[cols]) < _branch_score(out[:, cols], default[cols], lo[cols], hi[cols])
        if not nearer.any():
            continue
        same = np.abs(markers_from_state(kinematic_state(model, problem.full(alt[nearer]), couple=False), bodies, local)
                      - markers_from_state(kinematic_state(model, problem.full(out[nearer]), couple=False), bodies, local)).max(axis=(1, 2)) < 1e-9
        switch = np.flatnonzero(nearer)[same]
        out[switch] = alt[switch]
    return out


def solve_robust(problem: IKProblem, u0, frames, *, tolerance: float = 1e-6, max_iterations: int = 100):
    """Frames solved without a warm start: from the root fitted to its markers, and where that
    fits poorly, from the best of the root fitted at every heading when those fits settle the
    heading, else from every root-fitted heading and the plain start. Returns (u, cost)."""
    frames = np.asarray(frames)
    # Most trials start facing the model's way: try that alone first, and look at the other
    # headings only for the frames it fits poorly.
    first = _root_starts(problem, u0, frames, headings=(0.0,))[0][0]
    u_first, cost_first, _ = solve_batch(problem, first, frames, tolerance=tolerance, max_iterations=max_iterations)
    good = _weighted_rms(problem, cost_first, frames) < POOR_FIT / 2
    if good.all():
        return canonical_angles(problem, u_first, frames), cost_first
    rest = np.flatnonzero(~good)
    starts, settled = _root_starts(problem, u0, frames[rest])
    u_rest, cost_rest = np.empty((rest.size, u0.size)), np.empty(rest.size)
    # A geometry still far from the subject's fits every marker loosely; root fits that leave no
    # doubt about the heading then settle it without the search over every start, and where the
    # heading they settle is the model's own, the first solution stands.
    own = np.abs(_root_rotation(problem, starts[0]) - _root_rotation(problem, first[rest])).max(axis=(1, 2)) < 1e-3
    keep, turn = settled & own, settled & ~own
    u_rest[keep], cost_rest[keep] = u_first[rest[keep]], cost_first[rest[keep]]
    if turn.any():
        u_rest[turn], cost_rest[turn], _ = solve_batch(problem, starts[0, turn], frames[rest[turn]], tolerance=tolerance,
                                                       max_iterations=max_iterations)
    if (~settled).any():
        u_rest[~settled], cost_rest[~settled] = _solve_all_starts(problem, frames[rest[~settled]], tolerance, max_iterations,
                                                                  starts[:, ~settled])
    better = cost_rest < cost_first[rest]
    u_first[rest[better]], cost_first[rest[better]] = u_rest[better], cost_rest[better]
    return canonical_angles(problem, u_first, frames), cost_first


def solve_from_first(problem: IKProblem, u0, frames, *, tolerance: float = 1e-6, max_iterations: int = 100):
    """Frames far apart in time, without a warm start: the first solved robustly, every other
    one from the first's pose with its root refitted to its own markers, and those that then
    fit poorly (beyond POOR_FIT and clearly worse than the first: a geometry that fits every
    frame loosely is not a reason to search again) robustly. Returns (u, cost)."""
    frames = np.asarray(frames)
    u = np.zeros((frames.size, u0.size))
    cost = np.zeros(frames.size)
    u[:1], cost[:1] = solve_robust(problem, u0, frames[:1], tolerance=tolerance, max_iterations=max_iterations)
    if frames.size > 1:
        rest = frames[1:]
        start = _root_starts(problem, u[0], rest, headings=(0.0,))[0][0]
        u[1:], cost[1:], _ = solve_batch(problem, start, rest, tolerance=tolerance, max_iterations=max_iterations)
        u[1:] = canonical_angles(problem, u[1:], rest)
        limit = max(POOR_FIT, 1.5 * _weighted_rms(problem, cost[:1], frames[:1])[0])
        poor = np.flatnonzero(_weighted_rms(problem, cost[1:], rest) > limit) + 1
        if poor.size:
            u[poor], cost[poor] = solve_robust(problem, u0, frames[poor], tolerance=tolerance, max_iterations=max_iterations)
    return u, cost


def _solve_all_starts(problem: IKProblem, frames, tolerance, max_iterations, starts):
    """Every start (S, F, n) side by side; the best finished."""
    S = starts.shape[0]
    # A few iterations from every start tell the basins apart; only the best start is finished.
    u, cost, _ = solve_batch(problem, starts.reshape(S * frames.size, -1), np.tile(frames, S), max_iterations=12)
    u, cost = u.reshape(S, frames.size, -1), cost.reshape(S, frames.size)
    pick = np.arange(frames.size)
    best = np.argmin(cost, axis=0)
    u, cost, _ = solve_batch(problem, u[best, pick], frames, tolerance=tolerance, max_iterations=max_iterations)
    return u, cost


def _rescue(problem: IKProblem, u, cost, solved):
    """Re-solve frames whose cost stands out, warm-started from a neighbour, sweeping forward
    then backward so that runs of poor frames are repaired from their good ends."""
    frames = np.flatnonzero(solved)
    typical = np.median(cost[frames])
    poor = set(frames[(cost[frames] > 4.0 * typical) & (_weighted_rms(problem, cost[frames], frames) > 0.01)].tolist())
    for direction in (1, -1):
        for f in sorted(poor, reverse=direction < 0):
            g = f - direction
            if 0 <= g < u.shape[0] and solved[g] and g not in poor:
                u_new, c_new, _ = solve_batch(problem, u[g][None], [f])
                if c_new[0] < cost[f]:
                    u[f], cost[f] = u_new[0], c_new[0]
                    if c_new[0] <= 4.0 * typical:
                        poor.discard(f)
    return u, cost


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


def solve_trial(problem: IKProblem, u0, *, stride: int = 8, run: int = 2, chunk: int = 2000, progress=None,
                tolerance: float = 1e-6, max_iterations: int = 100):
    """Solve all frames coarse to fine, with a bounded number of sequential steps.

    Frame 0 is solved robustly. Anchor frames `4 * stride` apart are grouped in runs of four;
    the first anchor of every run starts from frame 0's solution with its root refitted (poor
    fits are retried robustly), then every run marches to its next anchor warm-started from the
    previous one (the runs side by side in one batch). Angles that only matter modulo 2 pi are
    unwrapped along time. Then frames `stride` apart, then all frames, each level in batched
    chunks started from the interpolation of the level above. Frames whose cost stands out are
    re-solved from a neighbour.

    Returns u (N, n_independent), cost (N,), iterations (N,).
    """
    N = problem.n_frames
    n_u = u0.size
    u = np.zeros((N, n_u))
    cost = np.full(N, np.inf)
    iterations = np.zeros(N, dtype=int)
    solved = np.zeros(N, dtype=bool)
    anchors = np.unique(np.r_[np.arange(0, N, max(1, 4 * stride)), N - 1])
    runs = [anchors[i : i + run] for i in range(0, anchors.size, run)]
    heads = np.array([r[0] for r in runs])
    rough = dict(tolerance=max(tolerance, 1e-4), max_iterations=max_iterations)  # the anchors are polished last
    u[heads], cost[heads] = solve_from_first(problem, u0, heads, **rough)
    solved[heads] = True
    for step in range(1, run):
        frames = np.array([r[step] for r in runs if len(r) > step], dtype=int)
        previous = np.array([r[step - 1] for r in runs if len(r) > step], dtype=int)
        if frames.size:
            u[frames], cost[frames], iterations[frames] = solve_batch(problem, u[previous], frames, **rough)
            solved[frames] = True
    periodic = periodic_coordinates(problem.model, problem)
    u[anchors] = canonical_angles(problem, u[anchors])
    u[np.ix_(anchors, periodic)] = np.unwrap(u[np.ix_(anchors, periodic)], axis=0)
    for level in (max(1, stride), 1):
        frames = np.setdiff1d(np.arange(0, N, level), np.flatnonzero(solved))
        if frames.size == 0:
            continue
        known = np.flatnonzero(solved)
        init = np.stack([np.interp(frames, known, u[known, j]) for j in range(n_u)], axis=1)
        tol = tolerance if level == 1 else max(tolerance, 1e-4)
        for first in range(0, frames.size, chunk):
            part = frames[first : first + chunk]
            u[part], cost[part], iterations[part] = solve_batch(problem, init[first : first + chunk], part, tolerance=tol,
                                                                max_iterations=max_iterations)
            solved[part] = True
            if progress is not None:
                progress(int(solved.sum()), N)
        u, cost = _rescue(problem, u, cost, solved)
    # The levels above were solved loosely: polish them to the final tolerance.
    loose = np.arange(0, N, max(1, stride))
    u[loose], cost[loose], extra = solve_batch(problem, u[loose], loose, tolerance=tolerance, max_iterations=max_iterations)
    iterations[loose] += extra
    # One Euler branch per joint for the whole trial, continuous angles, frame 0 in (-pi, pi].
    u = canonical_angles(problem, u)
    u[:, periodic] = np.unwrap(u[:, periodic], axis=0)
    u[:, periodic] -= 2 * np.pi * np.round(u[:1, periodic] / (2 * np.pi))
    return u, cost, iterations


def solve_warm(problem: IKProblem, u_init, *, chunk: int = 2000, progress=None, tolerance: float = 1e-6,
               max_iterations: int = 100):
    """All frames at once (in chunks), each from its own start (a previous solution).

    Returns u (N, n_independent), cost (N,), iterations (N,)."""
    N = problem.n_frames
    u = np.array(u_init, dtype=float)
    cost = np.empty(N)
    iterations = np.empty(N, dtype=int)
    for first in range(0, N, chunk):
        part = np.arange(first, min(N, first + chunk))
        u[part], cost[part], iterations[part] = solve_batch(problem, u[part], part, tolerance=tolerance,
                                                            max_iterations=max_iterations)
        if progress is not None:
            progress(int(part[-1]) + 1, N)
    u, cost = _rescue(problem, u, cost, np.ones(N, dtype=bool))
    periodic = periodic_coordinates(problem.model, problem)
    u = canonical_angles(problem, u)
    u[:, periodic] = np.unwrap(u[:, periodic], axis=0)
    return u, cost, iterations


def marker_errors(problem: IKProblem, u) -> np.ndarray:
    """Distances (N, K) in metres between model and measured markers (NaN where missing)."""
    bodies, local = _bodies_local(problem)
    out = np.empty(problem.targets.shape[:2])
    for start in range(0, problem.n_frames, 2000):
        frames = np.arange(start, min(problem.n_frames, start + 2000))
        state = kinematic_state(problem.model, problem.full(u[frames]), couple=False)
        x = markers_from_state(state, bodies, local)
        out[frames] = np.linalg.norm(x - problem.targets[frames], axis=-1)
    return out
