"""Frames solved without a warm start: where to start them, and how many starts to try.

The root joint (the body moving freely in the ground) is first fitted alone to its own markers,
at several headings about the vertical; the rest of the body starts at its default pose and, as
a second start, at the centres of its coordinate ranges (a default on a bound, where a
Gauss-Newton step barely sees a coordinate, is a poor place to start it from).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..kinematics.forward import kinematic_state
from ..model.types import GROUND
from .angles import canonical_angles
from .solver import IKProblem, solve_batch, weighted_rms

__all__ = ["POOR_FIT", "range_centres", "solve_robust", "solve_from_first"]

POOR_FIT = 0.04
"""A warm-started fit whose weighted RMS exceeds this (m) is retried robustly."""


def range_centres(problem: IKProblem, u0) -> np.ndarray:
    """u0 (..., n_independent) with every free rotational coordinate whose range spans less than
    a full turn at the centre of its range, except the root joint's (fitted to its markers)."""
    model = problem.model
    root = _root(problem)
    skip = set(root[1].coordinates) if root is not None else set()
    out = np.array(u0, dtype=float)
    for k, i in enumerate(model.independent):
        c = model.coordinates[i]
        lo, hi = c.range
        if problem.free[k] and i not in skip and c.motion_type == "rotational" and np.isfinite(lo) and np.isfinite(hi) \
                and 0 < hi - lo < 2 * np.pi:
            out[..., k] = 0.5 * (lo + hi)
    return out


def _root(problem: IKProblem):
    """(root body, its joint) of the first body moving in the ground, or None."""
    model = problem.model
    roots = [b for b, body in enumerate(model.bodies) if body.parent == GROUND]
    if not roots:
        return None
    return roots[0], model.joints[model.bodies[roots[0]].joint]


def _root_problem(problem: IKProblem, frames, copies: int):
    """The root body and its markers alone, every frame repeated `copies` times (fitting it
    needs no other body's kinematics), and the mask of its markers; None when it has fewer than
    6 free coordinates or 3 markers."""
    model = problem.model
    root, joint = _root(problem)
    ind = list(model.independent)
    root_free = np.zeros_like(problem.free)
    for c in joint.coordinates:
        if c in ind and problem.free[ind.index(c)]:
            root_free[ind.index(c)] = True
    on_root = np.array([model.markers[k].body == root for k in problem.markers])
    if root_free.sum() < 6 or on_root.sum() < 3:
        return None, on_root
    targets = problem.targets[np.repeat(frames, copies)][:, on_root]
    alone = dataclasses.replace(model, bodies=(dataclasses.replace(model.bodies[root], joint=0),),
                                joints=(dataclasses.replace(joint, child=0),), frames={}, point_constraints=(),
                                markers=tuple(dataclasses.replace(model.markers[k], body=0) for k in problem.markers[on_root]))
    sub = IKProblem(alone, np.arange(int(on_root.sum())), targets, problem.weights[on_root], root_free, problem.lower,
                    problem.upper, problem.base, np.zeros(0, int), np.zeros((targets.shape[0], 0)), np.zeros(0))
    return sub, on_root


def _root_starts(problem: IKProblem, u0, frames, headings=(0.0, np.pi / 2, np.pi, -np.pi / 2)):
    """Starting points (S, F, n_independent) for frames F: the root joint fitted alone to its
    own markers for each heading (best first), then u0 itself; (F,) whether those fits settle
    the heading: every other heading's fit reached the best one's orientation or fits the
    root's markers at least 4 times worse (squared distances); and (S, F) whether each start is
    worth trying (its root fit no more than 4 times worse than the best; u0 always)."""
    model = problem.model
    frames = np.asarray(frames)
    u0 = np.broadcast_to(u0, (frames.size, u0.shape[-1]))
    plain = u0[None].copy()
    nothing_to_search = np.ones(frames.size, dtype=bool), np.ones((1, frames.size), dtype=bool)
    if _root(problem) is None:
        return plain, *nothing_to_search
    headings = np.asarray(headings, dtype=float)
    H = headings.size
    sub, on_root = _root_problem(problem, frames, H)
    if sub is None:  # a root that cannot turn freely (a planar model's): no heading to search
        return plain, *nothing_to_search
    _, joint = _root(problem)
    ind = list(model.independent)
    u = np.repeat(u0, H, axis=0)
    # Root translation at the centroid of its markers, turned to each heading about the vertical.
    seen = ~np.isnan(sub.targets)
    with np.errstate(invalid="ignore"):  # a frame with no marker: NaN centre, the start's value kept
        centre = np.where(seen, sub.targets, 0.0).sum(axis=1) / seen.sum(axis=1)
    rotations = [k for k in joint.coordinates if model.coordinates[k].motion_type == "rotational"]
    translations = [k for k in joint.coordinates if model.coordinates[k].motion_type == "translational"]
    for axis_i, k in enumerate(translations[:3]):
        if k in ind:
            u[:, ind.index(k)] = np.where(np.isnan(centre[:, axis_i]), u[:, ind.index(k)], centre[:, axis_i])
    vertical = [k for k in rotations if np.allclose(np.abs(_axis_of(joint, k)), [0, 1, 0])]
    if vertical and vertical[0] in ind:
        u[:, ind.index(vertical[0])] += np.tile(headings, frames.size)
    u_fit, cost, _ = solve_batch(sub, u, np.arange(sub.n_frames), max_iterations=60, tolerance=1e-5)
    u_fit = u_fit.reshape(frames.size, H, -1)
    order = np.argsort(cost.reshape(frames.size, H), axis=1)
    ranked = np.take_along_axis(u_fit, order[:, :, None], axis=1).transpose(1, 0, 2)
    ranked_cost = np.take_along_axis(cost.reshape(frames.size, H), order, axis=1).T  # (H, F)
    settled = np.zeros(frames.size, dtype=bool)
    if H > 1:
        R = _root_rotation(problem, ranked.reshape(H * frames.size, -1)).reshape(H, frames.size, 3, 3)
        same = np.abs(R - R[:1]).max(axis=(2, 3)) < 1e-3
        settled = np.all(same[1:] | (ranked_cost[1:] > 4.0 * ranked_cost[:1]), axis=0)
    worth = np.concatenate([ranked_cost <= 4.0 * ranked_cost[:1], np.ones((1, frames.size), dtype=bool)])
    return np.concatenate([ranked, plain], axis=0), settled, worth


def _root_rotation(problem: IKProblem, u) -> np.ndarray:
    """(n, 3, 3) orientation in ground of the (first) root body at independent values u (n, n_ind)."""
    root, _ = _root(problem)
    return kinematic_state(problem.model, problem.full(u), couple=False).R[:, root]


def _axis_of(joint, coordinate: int) -> np.ndarray:
    for ax in joint.axes:
        if ax.coordinate == coordinate and ax.kind == "rotation":
            return ax.axis
    return np.zeros(3)


def _best_of(problem: IKProblem, starts, frames, worth=None, **solve):
    """The starts (S, F, n) worth trying (S, F; default all) solved side by side; per frame the
    best (u (F, n), cost (F,), iterations (F,))."""
    S = starts.shape[0]
    worth = np.ones((S, frames.size), dtype=bool) if worth is None else worth
    s_i, f_i = np.nonzero(worth)
    u, cost, iterations = solve_batch(problem, starts[s_i, f_i], frames[f_i], **solve)
    best_u, best_cost = np.empty((frames.size, starts.shape[2])), np.full(frames.size, np.inf)
    best_iterations = np.zeros(frames.size, dtype=int)
    for k in np.argsort(-cost):  # the lowest cost written last
        best_u[f_i[k]], best_cost[f_i[k]], best_iterations[f_i[k]] = u[k], cost[k], iterations[k]
    return best_u, best_cost, best_iterations


def solve_robust(problem: IKProblem, u0, frames, *, tolerance: float | None = None, max_iterations: int | None = None):
    """Frames solved without a warm start, from two body poses (u0, and u0 with the range
    centres) with the root fitted to its markers facing the model's way. Where both fit poorly,
    the root is fitted at every heading: when those fits settle the heading, from the best one;
    else from every heading and the plain starts (a few iterations each, the best finished).
    Returns (u, cost, iterations of the solve kept per frame)."""
    frames = np.asarray(frames)
    solve = dict(tolerance=tolerance, max_iterations=max_iterations)
    facing = _root_starts(problem, u0, frames, headings=(0.0,))[0][0]
    first = np.stack([facing, range_centres(problem, facing)])
    u_first, cost_first, it_first = _best_of(problem, first, frames, **solve)
    good = weighted_rms(problem, cost_first, frames) < POOR_FIT / 2
    if good.all():
        return canonical_angles(problem, u_first), cost_first, it_first
    rest = np.flatnonzero(~good)
    starts, settled, worth = _root_starts(problem, u0, frames[rest])
    centred = range_centres(problem, starts)
    u_rest, cost_rest = np.empty((rest.size, u_first.shape[1])), np.empty(rest.size)
    it_rest = it_first[rest].copy()
    # A geometry still far from the subject's fits every marker loosely; root fits that leave no
    # doubt about the heading then settle it without the search over every start, and where the
    # heading they settle is the model's own, the first solution stands.
    own = np.abs(_root_rotation(problem, starts[0]) - _root_rotation(problem, first[0, rest])).max(axis=(1, 2)) < 1e-3
    own |= starts.shape[0] == 1  # no root fit: the first solution started from u0 itself
    keep, turn = settled & own, settled & ~own
    u_rest[keep], cost_rest[keep] = u_first[rest[keep]], cost_first[rest[keep]]
    if turn.any():
        u_rest[turn], cost_rest[turn], it_rest[turn] = _best_of(problem, np.stack([starts[0, turn], centred[0, turn]]), frames[rest[turn]], **solve)
    search = ~settled
    if search.any():
        every = np.concatenate([starts[:, search], centred[:, search]])
        # a few iterations from every start tell the basins apart; only the best is finished
        u_s, *_ = _best_of(problem, every, frames[rest[search]], np.concatenate([worth[:, search]] * 2), max_iterations=12)
        u_rest[search], cost_rest[search], it_rest[search] = solve_batch(problem, u_s, frames[rest[search]], **solve)
    better = cost_rest < cost_first[rest]
    u_first[rest[better]], cost_first[rest[better]], it_first[rest[better]] = u_rest[better], cost_rest[better], it_rest[better]
    return canonical_angles(problem, u_first), cost_first, it_first


def solve_from_first(problem: IKProblem, u0, frames, *, tolerance: float | None = None, max_iterations: int | None = None):
    """Frames far apart in time, without a warm start: the first solved robustly, every other
    one from the first's pose with its root refitted to its own markers, and those that then
    fit poorly (beyond POOR_FIT and clearly worse than the first: a geometry that fits every
    frame loosely is not a reason to search again) robustly. Returns (u, cost)."""
    frames = np.asarray(frames)
    solve = dict(tolerance=tolerance, max_iterations=max_iterations)
    u = np.zeros((frames.size, np.shape(u0)[-1]))
    cost = np.zeros(frames.size)
    u[:1], cost[:1], _ = solve_robust(problem, u0, frames[:1], **solve)
    if frames.size > 1:
        rest = frames[1:]
        start = _root_starts(problem, u[0], rest, headings=(0.0,))[0][0]
        u[1:], cost[1:], _ = solve_batch(problem, start, rest, **solve)
        u[1:] = canonical_angles(problem, u[1:])
        limit = max(POOR_FIT, 1.5 * weighted_rms(problem, cost[:1], frames[:1])[0])
        poor = np.flatnonzero(weighted_rms(problem, cost[1:], rest) > limit) + 1
        if poor.size:
            u[poor], cost[poor], _ = solve_robust(problem, u0, frames[poor], **solve)
    return u, cost
