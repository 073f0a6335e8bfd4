"""Continuity of a trial solved in batches.

A sequential tool (OpenSim's) starts every frame from the previous one; a batched solve starts
every frame from an interpolation, so a frame is re-solved from its neighbours where continuity
says it may be in another basin:

- a coordinate jumps by more than `JUMP_LIMIT` from one frame to the next, or
- its error stands out of the trial's or above both its neighbours', or its solve did not settle.

Such frames are re-solved from the previous and the next frame's solution and, near the gimbal
lock of a three-rotation joint, from the joint's other Euler branch; a re-solve that fits
better replaces the frame, and the neighbours of every frame that changed are tried in turn,
until nothing improves.

Jumps that remain are where the best fit itself jumps: near gimbal lock, or along a direction
the markers barely see, it can slide far between frames. From the frame before such a jump the
trial is then re-solved in sequence, each frame from the one before it and lightly held there
(`MARCH_PINS`), as a warm-started solver goes, until the march rejoins the batched solution; it
is kept when every frame it passes fits within `CONTINUITY_BUDGET` of its best fit (else a
march backwards from the frame after the jump is tried). On OpenSim-made test subjects the
continuous solution is also where the truth lies.

What remains is reported: frames whose solve did not settle, or that a neighbour's start still
improved when the sweeps ran out (`unsettled`), and jumps larger than `JUMP_LIMIT` (`jumps`),
which then fit better, by more than the budget, than any continuous alternative found.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..stats import median
from .angles import continuous_angles, euler_joints, periodic_coordinates, twin, wrapped
from .solver import IKProblem, solve_batch, weighted_rms

__all__ = ["JUMP_LIMIT", "CONTINUITY_BUDGET", "joint_jumps", "repair"]

JUMP_LIMIT = np.radians(15.0)
"""A rotational coordinate changing by more than this between frames (rad) is a continuity break."""

GIMBAL_MARGIN = np.radians(20.0)
"""Within this of +-90 deg of its middle angle, a three-rotation joint is near gimbal lock."""

MAX_SWEEPS = 60
SMOOTHING_ROUNDS = 8

CONTINUITY_BUDGET = 1e-4
"""m of weighted RMS: a frame's solution may fit this much worse than the best fit found for it
when that keeps its coordinates continuous with its neighbours'."""

MARCH_PINS = (1e-6, 1e-5, 1e-4)
"""Strengths (m^2 per rad^2, times the marker weights) of the pull of a marching re-solve towards
the frame before it, weakest first: directions that move the markers by less than about
sqrt(pin) m per radian stay where that frame had them, as a warm-started solver that stops at
its accuracy leaves them."""

REJOIN = np.radians(2.0)
"""A march ends where its solution is within this of the current one in every rotational coordinate."""


def _turn_masks(problem: IKProblem) -> tuple:
    """(free rotational, periodic) masks over the independent coordinates: the angles a turn
    is measured on, and those among them that only matter modulo 2 pi."""
    model = problem.model
    return problem.free & model.rotational[model.independent], periodic_coordinates(model, problem)


def _largest_turns(d, masks) -> np.ndarray:
    """(n,) largest |change| (rad) of a free rotational coordinate in differences d (n,
    n_independent), periodic ones modulo 2 pi (`_turn_masks`)."""
    rot, periodic = masks
    d = np.array(d, dtype=float)
    d[:, periodic] = wrapped(d[:, periodic])
    return np.abs(d[:, rot]).max(axis=1, initial=0.0)


def joint_jumps(problem: IKProblem, u, masks=None) -> np.ndarray:
    """(N,) largest change of a free rotational coordinate from the frame before (rad; 0 for the
    first), angles that only matter modulo 2 pi compared modulo 2 pi."""
    return np.r_[0.0, _largest_turns(np.diff(u, axis=0), _turn_masks(problem) if masks is None else masks)]


def distinct_frames(frames, n_frames: int) -> np.ndarray:
    """The distinct frame indices among `frames` within [0, n_frames), sorted (np.unique
    without its first-call import of numpy.ma, a tenth of a short trial's start-up)."""
    frames = np.asarray(frames, dtype=int)
    chosen = np.zeros(n_frames, dtype=bool)
    chosen[frames[(frames >= 0) & (frames < n_frames)]] = True
    return np.flatnonzero(chosen)


def _spikes(rms) -> np.ndarray:
    """(N,) frames whose error stands above both neighbours' by more than the trial's usual
    frame-to-frame wobble (5 times the median absolute second difference, at least 20 um)."""
    spike = np.zeros(rms.size, dtype=bool)
    if rms.size >= 3:
        above = rms[1:-1] - np.maximum(rms[:-2], rms[2:])
        wobble = median(np.abs(rms[2:] - 2 * rms[1:-1] + rms[:-2]))
        spike[1:-1] = above > max(5.0 * wobble, 2e-5)
    return spike


def _suspects(problem: IKProblem, u, cost, iterations, cap) -> np.ndarray:
    """Frames to check against their neighbours: either side of a jump, frames whose error
    stands out of the trial's or above their neighbours', and unsettled ones."""
    N = len(u)
    jump = np.flatnonzero(joint_jumps(problem, u) > JUMP_LIMIT)
    frames = np.arange(N)
    rms = weighted_rms(problem, cost, frames)
    outlier = ((cost > 4.0 * median(cost)) & (rms > 0.01)) | _spikes(rms)
    out = np.r_[jump, jump - 1, frames[outlier], frames[iterations > cap]]
    return distinct_frames(out, N)


def _near_gimbal_lock(problem: IKProblem, u, joints) -> np.ndarray:
    """(n,) True where some three-rotation joint's middle angle is within GIMBAL_MARGIN of +-90 deg."""
    near = np.zeros(len(u), dtype=bool)
    for cols in joints:
        near |= np.abs(np.cos(u[:, cols[1]])) < np.sin(GIMBAL_MARGIN)
    return near


def _other_branches(problem: IKProblem, u, joints) -> np.ndarray:
    """u with every joint near gimbal lock on its other Euler branch, clipped into the bounds."""
    out = np.array(u, dtype=float)
    for cols in joints:
        near = np.abs(np.cos(u[:, cols[1]])) < np.sin(GIMBAL_MARGIN)
        out[near] = twin(out[near], cols)
    return np.clip(out, problem.lower, problem.upper)


def _pinned(problem: IKProblem, frames, refs, scale: float, settings):
    """Re-solves of `frames` from `refs` (k, n) with every free coordinate also pulled towards
    its ref by a weight `scale` times the frame's marker weights (per rad^2 or m^2): directions
    the markers barely see stay where the refs have them. Returns u, the cost without the pull
    (as `solve_batch` reports a cost: that of its last step, predicted when the step was below
    the tolerance), iterations."""
    free = np.flatnonzero(problem.free)
    present = ~np.isnan(problem.targets[frames, :, 0])
    weight = scale * float(np.mean((present * problem.weights).sum(axis=1)))
    sub = dataclasses.replace(problem, targets=problem.targets[frames],
                              task_index=np.r_[problem.task_index, free].astype(int),
                              task_values=np.concatenate([problem.task_values[frames], refs[:, free]], axis=1),
                              task_weights=np.r_[problem.task_weights, np.full(free.size, weight)])
    for shared in ("tree", "bodies_local", "pairs"):  # the same model and markers: no need to derive them again
        sub.__dict__[shared] = getattr(problem, shared)
    u, cost, iterations = solve_batch(sub, refs, np.arange(len(frames)), settings=settings)
    pull = weight * ((u[:, free] - refs[:, free]) ** 2).sum(axis=1)
    return u, np.maximum(cost - pull, 0.0), iterations


def _resolve_from_neighbours(problem: IKProblem, u, cost, iterations, cap, settings):
    """Suspect frames re-solved from the previous and the next frame's solution and, near
    gimbal lock, from the other Euler branch; a re-solve that fits better (by more than the
    solver's tolerance) replaces the frame, and the neighbours of every frame that changed are
    tried next, until nothing improves. Returns unsettled (N,)."""
    N = len(u)
    joints = euler_joints(problem)
    check = _suspects(problem, u, cost, iterations, cap)
    unsettled = iterations > cap
    for _ in range(MAX_SWEEPS):
        if check.size == 0:
            break
        before, after = check[check > 0], check[check < N - 1]
        near = check[_near_gimbal_lock(problem, u[check], joints)]
        frames = np.r_[before, after, near].astype(int)
        starts = np.concatenate([u[before - 1], u[after + 1], _other_branches(problem, u[near], joints)])
        u_new, c_new, it_new = solve_batch(problem, starts, frames, settings=settings)
        gain = weighted_rms(problem, cost[frames], frames) - weighted_rms(problem, c_new, frames)
        best = {}
        for k in np.flatnonzero(gain > 10 * settings.rms_tolerance):
            if frames[k] not in best or c_new[k] < c_new[best[frames[k]]]:
                best[frames[k]] = k
        changed = np.array(sorted(best), dtype=int)
        for f, k in best.items():
            u[f], cost[f], iterations[f] = u_new[k], c_new[k], it_new[k]
            unsettled[f] = it_new[k] > cap
        check = distinct_frames(np.r_[changed - 1, changed + 1], N)
    else:
        unsettled[check] = True
    return unsettled


def _zones(jump) -> list[tuple[int, int]]:
    """(last frame before, first frame after) every run of consecutive jumps; jump[f] is a jump
    from f - 1 to f."""
    edges = np.flatnonzero(jump)
    zones = []
    for k, f in enumerate(edges):
        if k == 0 or edges[k - 1] != f - 1:
            zones.append([f - 1, f])
        else:
            zones[-1][1] = f
    return [tuple(z) for z in zones]


def _march_step(problem: IKProblem, frames, refs, floor, masks, settings):
    """Each frame re-solved from its ref (the march's previous frame), held there at the
    weakest of MARCH_PINS that keeps it within JUMP_LIMIT of the ref and within
    CONTINUITY_BUDGET of its best fit. Returns u (k, n), cost (k,), ok (k,)."""
    u_out, c_out = refs.copy(), np.full(len(frames), np.inf)
    ok = np.zeros(len(frames), dtype=bool)
    for pin in MARCH_PINS:
        todo = np.flatnonzero(~ok)
        if todo.size == 0:
            break
        u_new, c_new, _ = _pinned(problem, frames[todo], refs[todo], pin, settings)
        good = (_largest_turns(u_new - refs[todo], masks) <= JUMP_LIMIT) & (
            weighted_rms(problem, c_new, frames[todo]) <= weighted_rms(problem, floor[frames[todo]], frames[todo]) + CONTINUITY_BUDGET)
        u_out[todo[good]], c_out[todo[good]], ok[todo[good]] = u_new[good], c_new[good], True
    return u_out, c_out, ok


def _march(problem: IKProblem, u, floor, origins, direction: int, masks, settings) -> dict:
    """Sequential re-solves, as a warm-started solver makes them: from each origin frame, the
    next frame in `direction` from its solution (`_march_step`), and so on, all marches in step,
    until a march rejoins the current solution (within REJOIN of it) or reaches the end of the
    trial; a march fails where a step finds no continuous fit within the budget.
    Returns {origin: (frames, u, cost)} of the marches that succeeded."""
    N = len(u)
    marches = {o: ([], [], []) for o in origins}
    current = {o: u[o] for o in origins}
    alive = set(origins)
    step = 1
    while alive:
        live = sorted(o for o in alive if 0 <= o + direction * step < N)
        alive = set(live)  # the others reached the end of the trial: done
        if not live:
            break
        frames = np.array([o + direction * step for o in live])
        u_new, c_new, ok = _march_step(problem, frames, np.array([current[o] for o in live]), floor, masks, settings)
        rejoined = _largest_turns(u_new - u[frames], masks) < REJOIN
        for k, o in enumerate(live):
            if not ok[k]:
                alive.discard(o)
                marches.pop(o)
            elif rejoined[k]:
                alive.discard(o)
            else:
                for part, value in zip(marches[o], (frames[k], u_new[k], c_new[k])):
                    part.append(value)
                current[o] = u_new[k]
        step += 1
    return {o: tuple(np.array(x) for x in m) for o, m in marches.items()}


def _smooth(problem: IKProblem, u, cost, floor, masks, settings) -> bool:
    """Jumps the markers do not ask for removed (module docstring): across every run of jumps,
    a forward march from the frame before it, or, where that fails, a backward march from the
    frame after it. Changes u, cost in place; returns whether anything changed."""
    zones = _zones(joint_jumps(problem, u, masks) > JUMP_LIMIT)
    if not zones:
        return False
    forward = _march(problem, u, floor, [a for a, _ in zones], 1, masks, settings)
    backward = _march(problem, u, floor, [b for a, b in zones if a not in forward], -1, masks, settings)
    claimed = np.zeros(len(u), dtype=bool)  # marches that overlap one already taken wait for the next round
    for frames, u_new, c_new in list(forward.values()) + list(backward.values()):
        if frames.size and not claimed[frames].any():
            u[frames], cost[frames] = u_new, c_new
            claimed[frames] = True
    return bool(claimed.any())


def repair(problem: IKProblem, u, cost, iterations, cap, settings):
    """Neighbour re-solves for a better fit, then marches for continuity until nothing changes
    (module docstring). Returns u, cost, iterations, unsettled (N,)."""
    unsettled = _resolve_from_neighbours(problem, u, cost, iterations, cap, settings)
    u = continuous_angles(problem, u)  # a frame re-solved from the other Euler branch: the same pose, no jump
    floor = cost.copy()
    masks = _turn_masks(problem)
    for _ in range(SMOOTHING_ROUNDS):
        if not _smooth(problem, u, cost, floor, masks, settings):
            break
    return u, cost, iterations, unsettled
