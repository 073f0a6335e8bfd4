"""The calibration's least-squares core: one damped Gauss-Newton (Levenberg-Marquardt) loop
with box bounds, and its settings in one place.

Both geometric problems use it: stage 1 (the geometry at fixed poses, `stage1`) and the joint
problem (geometry and poses together, `joint`). Each supplies how to linearise at a state and how
to take a damped, bounded step; the loop decides acceptance, damping and stopping. (scipy's
least_squares has no exact active-set box step and cannot eliminate the per-frame pose blocks
of the joint problem by a Schur complement, which is what makes it fast.)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

__all__ = ["LSQSettings", "STAGE1", "JOINT", "POLISH", "HOLDOUT", "minimise", "bounded_step"]


@dataclass(frozen=True)
class LSQSettings:
    """max_iterations; damping: the first lambda (relative to the Hessian's diagonal), its floor
    and the ceiling at which a failed step ends the loop; stop when no variable moves more than
    step_tolerance, or the cost decreases by less than the fraction min_decrease."""

    max_iterations: int
    damping: float
    damping_floor: float
    damping_ceiling: float
    step_tolerance: float
    min_decrease: float


STAGE1 = LSQSettings(max_iterations=50, damping=1e-6, damping_floor=1e-12, damping_ceiling=1e10, step_tolerance=1e-8,
                     min_decrease=1e-6)
"""Stage 1 is nearly linear: a handful of iterations reach its minimum."""

JOINT = LSQSettings(max_iterations=15, damping=1e-4, damping_floor=1e-5, damping_ceiling=1e8, step_tolerance=1e-6,
                    min_decrease=1e-5)
"""The joint problem inside the bootstrap. The damping floor keeps steps short along the nearly
free directions where lengths trade with poses (the offsets' prior bounds them: 1e-5 reaches the
minimum of gait2392's polish in 7 iterations where 1e-4 took 19, at the same cost)."""

POLISH = dataclasses.replace(JOINT, max_iterations=200, min_decrease=1e-8)
"""The joint problem of the final geometry: run to convergence. Its iterations are cheap (the
poses' blocks are per frame); most runs stop within 4-10. Along a nearly free direction
Levenberg-Marquardt crawls: on walk3d (a Rajagopal model) a forearm's pronation against a
tracking marker's offset took 62, each lowering chi-square by about 1e-4 at the end. A larger
cost decrease as the tolerance would stop at a damped step instead (3 iterations there, a
length 0.4 mm off), so the cap is what gives room. Hitting it is a health problem."""

HOLDOUT = dataclasses.replace(JOINT, max_iterations=8)
"""The joint problem fitted on part of the data for the out-of-sample error: close is enough."""


def minimise(state, linearise, step, settings: LSQSettings, progress=None):
    """Levenberg-Marquardt from `state` (anything with a ``cost``).

    linearise(state) -> system; step(state, system, lam) -> (trial state, largest change of a
    variable); progress: callable(iteration, max_iterations) after each iteration.
    Returns (state, iterations, converged): converged is False when the iterations ran out
    before a stopping rule was met (no step lowers the cost, or the last one was below the
    tolerances)."""
    lam = settings.damping
    iteration = 0
    for iteration in range(1, settings.max_iterations + 1):
        system = linearise(state)
        while True:
            trial, moved = step(state, system, lam)
            if trial.cost <= state.cost or lam > settings.damping_ceiling:
                break
            lam *= 10.0
        if trial.cost > state.cost:
            return state, iteration, True
        decrease = (state.cost - trial.cost) / max(state.cost, 1e-300)
        state = trial
        lam = max(lam / 10.0, settings.damping_floor)
        if progress is not None:
            progress(iteration, settings.max_iterations)
        if moved < settings.step_tolerance or decrease < settings.min_decrease:
            return state, iteration, True
    return state, iteration, settings.max_iterations == 0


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
