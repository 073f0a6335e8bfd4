"""Gauss-Newton normal equations of the weighted marker cost, summed over the body tree.

For markers k on bodies b(k) with weights w_k, the cost sum_k w_k |x_k - e_k|^2 / 2 has the
gradient g = sum_k w_k J_k^T (x_k - e_k) and the Gauss-Newton matrix H = sum_k w_k J_k^T J_k.
A marker's Jacobian column for coordinate i is the 6-vector s = (w, v) of i's joint axis in
ground (the marker moves as w x x + v), summed over the joints between the ground and the
marker's body. So, as in the composite-rigid-body algorithm for a mass matrix,

    H_ij = s_i^T C_b s_j,   g_i = s_i^T c_b,

where b is the deeper of the two joints' bodies, C_b (6 x 6) and c_b (6) sum the weighted marker
moments over the subtree of b, and H_ij = 0 when neither joint is on the other's path to the
ground. Work per frame is one 6 x 6 product per joint axis instead of one per marker and
coordinate pair. A coordinate that moves several joints (coupled coordinates, spline functions
of one coordinate in two joints) has one "pseudo-column" per joint; they are summed at the end.

Point constraints (two points on two bodies that should meet, weighted as a penalty) add their
own, dense terms (`pair_terms`): there are few of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.forward import cross
from ..model.types import GROUND

__all__ = ["TreeStructure", "tree_structure", "normal_equations", "moves", "pair_terms"]


@dataclass(frozen=True, eq=False)
class TreeStructure:
    """Which body's joint moves which free coordinate, and which markers lie below it.

    body : (P,) body whose own joint axes move pseudo-column p; independent : (P,) its column
    among the independent coordinates; to_free : (P, F) sums pseudo-columns into the free
    columns (None when that is the identity). owner : (P,) slot of body(p) among the distinct
    such bodies, and below : (K, O) 1 where marker k lies in the subtree of owner body o;
    ancestor : (P, P) 1 where body(p) is body(q) or one of its ancestors, and descendant :
    (P, P) 1 where body(q) is a strict ancestor of body(p).
    """

    body: np.ndarray
    independent: np.ndarray
    owner: np.ndarray
    below: np.ndarray
    ancestor: np.ndarray
    descendant: np.ndarray
    to_free: np.ndarray | None


def _joint_columns(model) -> list[set]:
    """For each body, the independent columns its own joint's axes move: the nonzero columns
    of its own-joint Jacobian at the default pose and three poses about it, each coordinate
    moved by up to 0.3 (rad or m) in a fixed, irregular pattern (a zero at one pose, say a
    spline's flat point, is not structural)."""
    from ..kinematics.forward import kinematic_state

    q = np.tile(model.default_q, (4, 1))
    pattern = np.arange(1, 4)[:, None] * np.arange(1, model.independent.size + 1) * 2.399963  # golden angle: no repeats
    q[1:, model.independent] += 0.3 * np.sin(pattern)
    state = kinematic_state(model, q, jacobian=True, accumulate=False)
    moved = (np.abs(state.W) + np.abs(state.V)).max(axis=(0, 3))[:-1] > 0  # (B, n_ind)
    return [set(np.flatnonzero(row).tolist()) for row in moved]


def _chain(model, body: int) -> set:
    """The body and all its ancestors."""
    out = set()
    while body != GROUND:
        out.add(body)
        body = model.bodies[body].parent
    return out


def tree_structure(model, marker_bodies, free) -> TreeStructure:
    """The static structure of the normal equations for markers on `marker_bodies` (K,) and the
    free independent columns `free` (F,)."""
    position = {int(c): i for i, c in enumerate(free)}
    pairs = sorted(((position[k], b) for b, cols in enumerate(_joint_columns(model)) for k in cols if k in position))
    body = np.array([b for _, b in pairs], dtype=int).reshape(-1)
    independent = np.array([int(free[c]) for c, _ in pairs], dtype=int).reshape(-1)
    owners, owner = np.unique(body, return_inverse=True)
    chains = {int(b): _chain(model, int(b)) for b in set(np.asarray(marker_bodies).tolist()) | set(body.tolist())}
    below = np.array([[o in chains[int(b)] for o in owners] for b in marker_bodies], dtype=float).reshape(-1, owners.size)
    ancestor = np.array([[p in chains[int(q)] for q in body] for p in body], dtype=bool).reshape(body.size, body.size)
    column = [c for c, _ in pairs]
    to_free = None
    if column != list(range(len(free))):
        to_free = np.zeros((body.size, len(free)))
        to_free[np.arange(body.size), column] = 1.0
    return TreeStructure(body, independent, owner, below, ancestor.astype(float), (ancestor.T & ~ancestor).astype(float), to_free)


def _composite_moments(x, w, diff, tree: TreeStructure):
    """Weighted marker moments summed over each owner body's subtree, (n, 19, O): sum w x x^T
    (9), sum w x (3), sum w (1), sum w x x (x - e) (3), sum w (x - e) (3)."""
    n, K = w.shape
    xt = np.swapaxes(x, 1, 2)  # (n, 3, K)
    wdt = w[:, None, :] * np.swapaxes(diff, 1, 2)
    wxt = w[:, None, :] * xt
    crossed = np.stack([xt[:, 1] * wdt[:, 2] - xt[:, 2] * wdt[:, 1], xt[:, 2] * wdt[:, 0] - xt[:, 0] * wdt[:, 2],
                        xt[:, 0] * wdt[:, 1] - xt[:, 1] * wdt[:, 0]], axis=1)
    features = np.concatenate([(wxt[:, :, None, :] * xt[:, None, :, :]).reshape(n, 9, K), wxt, w[:, None, :], crossed, wdt], axis=1)
    return (features.reshape(n * 19, K) @ tree.below).reshape(n, 19, -1)


def moves(model, tree: TreeStructure, bodies) -> np.ndarray:
    """(len(bodies), P) 1 where pseudo-column p moves a point fixed on the body."""
    chains = [_chain(model, int(b)) for b in bodies]
    return np.array([[int(p) in chain for p in tree.body] for chain in chains], dtype=float).reshape(len(chains), tree.body.size)


def pair_terms(state, x1, x2, moves_1, moves_2, weight: float, tree: TreeStructure):
    """Pseudo-column gradient (n, P) and Gauss-Newton matrix (n, P, P) of weight * sum_c
    |x1_c - x2_c|^2 / 2, for pairs of points x1, x2 (n, C, 3) on two bodies that should meet
    (moves_1, moves_2 (C, P): `moves` of their bodies)."""
    omega, v = state.W[:, tree.body, tree.independent], state.V[:, tree.body, tree.independent]  # (n, P, 3)
    J = moves_1[None, :, :, None] * (cross(omega[:, None], x1[:, :, None]) + v[:, None]) \
        - moves_2[None, :, :, None] * (cross(omega[:, None], x2[:, :, None]) + v[:, None])  # (n, C, P, 3)
    r = x1 - x2
    return weight * np.einsum("ncpi,nci->np", J, r), weight * np.einsum("ncpi,ncqi->npq", J, J)


def normal_equations(state, x, w, diff, tree: TreeStructure, pairs=None):
    """Gradient (n, F) and Gauss-Newton matrix (n, F, F) of sum_k w_k |x_k - e_k|^2 / 2.

    state : a `KinematicState` with `accumulate=False` Jacobians (each body's own joint axes);
    x, diff : (n, K, 3) model markers and model - measured (0 where missing); w : (n, K);
    pairs : (gradient, matrix) over the pseudo-columns to add (`pair_terms`), or None."""
    n = x.shape[0]
    m = np.swapaxes(_composite_moments(x, w, diff, tree), 1, 2)[:, tree.owner]  # (n, P, 19)
    omega, v = state.W[:, tree.body, tree.independent], state.V[:, tree.body, tree.independent]  # (n, P, 3) each
    XX, S1, total = m[..., :9].reshape(n, -1, 3, 3), m[..., 9:12], m[..., 12:13]
    # C s for the subtree's 6 x 6 moment C = [[tr(XX) I - XX, [S1]x], [-[S1]x, total I]]
    top = np.einsum("npii->np", XX)[..., None] * omega - np.einsum("npij,npj->npi", XX, omega) + cross(S1, v)
    bottom = total * v - cross(S1, omega)
    s = np.concatenate([omega, v], axis=2)
    SF = s @ np.swapaxes(np.concatenate([top, bottom], axis=2), 1, 2)  # (n, P, P): s_p . C_q s_q
    H = SF * tree.ancestor + np.swapaxes(SF, 1, 2) * tree.descendant
    g = np.einsum("npi,npi->np", s, m[..., 13:])
    if pairs is not None:
        g, H = g + pairs[0], H + pairs[1]
    if tree.to_free is None:
        return g, H
    return g @ tree.to_free, tree.to_free.T @ H @ tree.to_free
