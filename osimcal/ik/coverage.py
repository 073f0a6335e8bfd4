"""Which coordinates the measured markers determine, frame by frame, and what the others do.

A coordinate is determined in a frame when a tracked marker with data there lies below one of
the joints it moves (the structure of the analytic Jacobian, `normal.tree_structure`), when a
coordinate task weighs it, or when it moves a body of one of the model's point constraints (not
checked further: the constraint ties it to the others). "Moves a marker" is necessary, not
sufficient: one marker below a ball joint moves all three of its coordinates.

A coordinate no measured marker determines has no effect on the cost, so the solver would leave
it wherever its start put it (a neighbour's value, an interpolated or a robust start): a made-up
angle. `hold` sets it, in such a frame, to its value in the last frame before that determined it,
or to the model's default when no frame before did. This is what OpenSim's IK does: it solves
each frame from the solution of the frame before, starting from the model's default pose, and its
assembler leaves a coordinate no goal moves where it was.
"""

from __future__ import annotations

import numpy as np

from .normal import tree_structure

__all__ = ["marker_columns", "tied", "determined", "hold"]


def marker_columns(model, marker_bodies, free_columns) -> np.ndarray:
    """(K, F) True where free independent column f (of `free_columns`, (F,) indices into the
    independent coordinates) moves a marker on body marker_bodies[k]."""
    tree = tree_structure(model, np.asarray(marker_bodies, dtype=int), np.asarray(free_columns, dtype=int))
    return _marker_columns(tree, len(free_columns))


def _marker_columns(tree, n_free: int) -> np.ndarray:
    below = tree.below[:, tree.owner]  # (K, P)
    to_free = np.eye(n_free) if tree.to_free is None else tree.to_free
    return (below @ to_free) > 0


def tied(problem) -> np.ndarray:
    """(F,) True where a free column is determined whatever the markers: a coordinate task weighs
    it, or it moves a body of one of the model's point constraints."""
    out = np.zeros(int(problem.free.sum()), dtype=bool)
    rows, cols = problem.task_columns
    out[cols[problem.task_weights[rows] > 0]] = True
    pairs = problem.pairs
    if pairs is not None:
        to_free = np.eye(out.size) if problem.tree.to_free is None else problem.tree.to_free
        out |= ((pairs[4] + pairs[5]) @ to_free).any(axis=0)
    return out


def determined(problem) -> np.ndarray:
    """(N, F) True where the problem's free column f is determined in frame n (module docstring)."""
    present = ~np.isnan(problem.targets[..., 0])  # (N, K); every tracked marker weighs > 0
    return ((present.astype(float) @ _marker_columns(problem.tree, int(problem.free.sum()))) > 0) | tied(problem)


def hold(problem, u, mask=None) -> np.ndarray:
    """u (N, n_independent) with each free coordinate, in the frames where it is not determined
    (`mask`, (N, F), default `determined(problem)`), set to its last determined value before, or
    to the model's default before the first frame that determines it."""
    mask = determined(problem) if mask is None else mask
    if mask.all():
        return u
    free = np.flatnonzero(problem.free)
    values = u[:, free]
    frames = np.arange(len(u))[:, None]
    last = np.maximum.accumulate(np.where(mask, frames, -1), axis=0)  # (N, F) last determined frame, -1: none
    default = problem.base[problem.model.independent][free]
    held = np.where(last >= 0, np.take_along_axis(values, np.maximum(last, 0), axis=0), default)
    out = np.array(u, dtype=float)
    out[:, free] = np.where(mask, values, held)
    return out
