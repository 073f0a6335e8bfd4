"""A whole trial: frames solved coarse to fine in batches, then checked for continuity.

Coarse to fine: anchor frames far apart are solved without a warm start (`starts`), then every
`stride`-th frame (unless the trial is short), then all frames, each level in batches started
from a cubic interpolation of the level above. Then `continuity.repair` looks for frames in
another basin than their neighbours. Coordinates no measured marker determines in a frame are
held (`coverage.hold`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .angles import continuous_angles
from .continuity import JUMP_LIMIT, distinct_frames, joint_jumps, repair
from .coverage import determined, hold
from .solver import SETTINGS, IKProblem, solve_batch
from .starts import solve_robust

__all__ = ["TrialSolution", "solve_trial", "solve_warm"]

SHORT = 40
"""A trial of at most this many strides (about 4 s) skips the middle level of the coarse-to-fine solve."""


@dataclass(frozen=True, eq=False)
class TrialSolution:
    """u (N, n_independent), cost (N,), iterations (N,) steps tried; unsettled (N,) frames whose
    solve did not settle or that a neighbour's start still improved; jumps (N,) frames whose
    rotational coordinates moved more than JUMP_LIMIT from the frame before."""

    u: np.ndarray
    cost: np.ndarray
    iterations: np.ndarray
    unsettled: np.ndarray
    jumps: np.ndarray


def _interpolate(known, values, frames) -> np.ndarray:
    """Cubic (Catmull-Rom, non-uniform) interpolation of values (k, n) at `known` frames onto
    `frames` (linear with only two known frames)."""
    if known.size < 3:
        return np.stack([np.interp(frames, known, values[:, j]) for j in range(values.shape[1])], axis=1)
    i = np.clip(np.searchsorted(known, frames) - 1, 0, known.size - 2)
    t0, t1 = known[i].astype(float), known[i + 1].astype(float)
    p0, p1 = values[i], values[i + 1]
    slope = np.gradient(values, known.astype(float), axis=0)
    m0, m1 = slope[i] * (t1 - t0)[:, None], slope[i + 1] * (t1 - t0)[:, None]
    s = ((frames - t0) / (t1 - t0))[:, None]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


def _solve_level(problem, u, cost, iterations, solved, frames, chunk, progress, settings):
    """Frames started from the interpolation of the solved ones, in batched chunks."""
    known = np.flatnonzero(solved)
    init = _interpolate(known, u[known], frames)
    for first in range(0, frames.size, chunk):
        part = frames[first : first + chunk]
        u[part], cost[part], iterations[part] = solve_batch(problem, init[first : first + chunk], part, settings=settings)
        solved[part] = True
        if progress is not None:
            progress(int(solved.sum()), len(u))


def _finish(problem, u, cost, iterations, settings) -> TrialSolution:
    mask = determined(problem)
    u = hold(problem, u, mask)  # coordinates no marker sees: never the drift of their starts
    u, cost, iterations, unsettled = repair(problem, u, cost, iterations, settings.max_iterations, settings)
    u = hold(problem, continuous_angles(problem, u), mask)
    return TrialSolution(u, cost, iterations, unsettled, joint_jumps(problem, u) > JUMP_LIMIT)


def solve_trial(problem: IKProblem, u0, *, stride: int = 8, chunk: int = 2000, progress=None,
                settings=SETTINGS) -> TrialSolution:
    """Solve all frames coarse to fine (module docstring): anchor frames `4 * stride` apart,
    each robustly (`solve_robust`, in one batch), then frames `stride` apart (unless the trial
    is SHORT), then all frames."""
    N = problem.n_frames
    u = np.zeros((N, u0.size))
    cost = np.full(N, np.inf)
    iterations = np.zeros(N, dtype=int)
    solved = np.zeros(N, dtype=bool)
    anchors = distinct_frames(np.r_[np.arange(0, N, max(1, 4 * stride)), N - 1], N)
    u[anchors], cost[anchors], iterations[anchors] = solve_robust(problem, u0, anchors, tolerance=settings.tolerance,
                                                                  max_iterations=settings.max_iterations)
    solved[anchors] = True
    u[anchors] = continuous_angles(problem, u[anchors])
    # a short trial goes from the anchors to all frames at once: fewer batches, each slower
    for level in ((1,) if N <= SHORT * stride else (max(1, stride), 1)):
        frames = np.arange(0, N, level)
        frames = frames[~solved[frames]]
        if frames.size:
            _solve_level(problem, u, cost, iterations, solved, frames, chunk, progress, settings)
    return _finish(problem, u, cost, iterations, settings)


def solve_warm(problem: IKProblem, u_init, *, chunk: int = 2000, progress=None, settings=SETTINGS) -> TrialSolution:
    """All frames at once (in chunks), each from its own start (a previous solution)."""
    N = problem.n_frames
    u = np.array(u_init, dtype=float)
    cost = np.empty(N)
    iterations = np.empty(N, dtype=int)
    for first in range(0, N, chunk):
        part = np.arange(first, min(N, first + chunk))
        u[part], cost[part], iterations[part] = solve_batch(problem, u[part], part, settings=settings)
        if progress is not None:
            progress(int(part[-1]) + 1, N)
    return _finish(problem, u, cost, iterations, settings)
