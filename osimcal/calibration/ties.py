"""What a tie leaves open in the geometry that is measured.

A tied segment takes its parent's factor (`osimcal.calibration.identifiability`): it has no
tracked marker of its own, the model or the user declares it, or the data cannot determine it.
The tie is an assumption about the subject: a patella, talus or ulna scaled as its parent is. Its
segment gets no interval, but the factors that are measured depend on it too: the ulna carries
the radius and the hand, so an ulna that is in truth 5 % shorter than the humerus says moves the
wrist, and the radius factor makes up for it. Neither the residuals' noise model nor resamples of
the frames can show this: every resample keeps the tie.

Each tied body b is given a factor k_b (1 + e_b) with e_b ~ N(0, TIE_SD^2), independent between
bodies. The markers then move by v_b e_b (v_b their change per unit e_b, in scaled residual
units), which moves the estimate by C K^T v_b e_b (C the posterior covariance, K the
pose-eliminated Jacobian, as for the skin: `osimcal.calibration.skin`). So the ties add
TIE_SD^2 sum_b C V_b V_b^T C, V_b = K^T v_b, to the geometry's covariance.

TIE_SD: segment lengths vary about 5 % between people of one stature and are taken as independent
between segments (`osimcal.calibration.anthropometry.RELATIVE_SD`), so the ratio of a segment to
its parent varies about sqrt(2) x 5 % = 7 %.
"""

from __future__ import annotations

import numpy as np

from ..model.types import GROUND
from .anthropometry import RELATIVE_SD
from .identifiability import driver, tie_reasons
from .joint import pose_eliminated, scaled_jacobians

__all__ = ["tie_covariance", "tie_responses", "TIE_SD"]

TIE_SD = float(np.sqrt(2.0) * RELATIVE_SD)


def _factor_sensitivity(s, body: int) -> np.ndarray:
    """(F, M, 3) the scaled residuals' change per unit relative change of `body`'s factor, at the
    joint state s (`scaled_jacobians`' first part)."""
    geometry = s.prob.geometry
    k = np.asarray(s.k, dtype=float).reshape(-1, 3)
    dx = np.einsum("fmia,a->fmi", geometry.A[:, :, :, body, :], k[body])
    own = geometry.marker_bodies == body
    if own.any():
        dx[:, own] += np.einsum("fmij,mj->fmi", geometry.R[:, own], k[body] * s.d[own])
    return np.where(s.present[..., None], dx, 0.0) * s.sw[..., None]


def tie_responses(problem, theta, model, q, params, *, free, declared=(), detected=(), precision=None) -> tuple[np.ndarray, dict]:
    """(C V (n_t, n_tied): how theta moves per unit relative change of each tied body's factor,
    {tied body: the body it follows}) at the geometry theta and poses q (F, n_coordinates);
    params : the calibration's `Parameters`; declared, detected : the tied body names
    (`tie_reasons`); precision : `joint_precision` there, if known."""
    tied = [b for b in tie_reasons(model, params, declared, detected) if model.bodies[b].parent != GROUND]
    s, J_t, J_q, A_inv, C = scaled_jacobians(problem, theta, model, q, free=free, precision=precision)
    F, M = s.present.shape
    if not tied:
        return np.zeros((J_t.shape[2], 0)), {}
    v = np.stack([_factor_sensitivity(s, b).reshape(F, 3 * M) for b in tied], axis=2)  # (F, 3M, n_tied)
    V = pose_eliminated(J_t, J_q, A_inv, np.einsum("fxt,fxj->tj", J_t, v), np.swapaxes(J_q, 1, 2) @ v)
    return C @ V, {model.bodies[b].name: model.bodies[driver(model, params, b)].name for b in tied}


def tie_covariance(problem, theta, model, q, params, **kwargs) -> tuple[np.ndarray, dict]:
    """((n_t, n_t) the covariance the ties add to theta's (module docstring), {tied body: the
    body it follows}); arguments as `tie_responses`'. No tie: zero."""
    CV, parents = tie_responses(problem, theta, model, q, params, **kwargs)
    return TIE_SD**2 * (CV @ CV.T), parents
