"""The marker noise of the MAP problem: one SD per trial and marker class, estimated from the
residuals.

Trials differ (a static pose has no soft-tissue motion, a throw a lot) and so do marker classes
(skin over bone moves less than a thigh wand), so each (trial, class) group gets its own SD s_g:
the square root of its residuals' weighted sum of squares over its observations less the
parameters they use up,

    s_g^2 = sum_g omega w |r|^2 / (n_g - gamma_g),

n_g = 3 sum_g omega (present observations, each frame counted as omega of an independent one),
gamma_g the group's share of the effective parameters: the leverage of its residuals in the
joint problem of poses and geometry (`osimcal.calibration.joint.joint_leverage`).
Without gamma, a group whose markers have about as many free offsets as data (a static-only
marker) would find no noise at all. A group with few residual degrees of freedom left (a static
trial alone, whose offsets take up about as many parameters as it has data) says little about its
noise: each group's variance has a scaled inverse-chi-square prior centred on `PRIOR_NOISE`,
camera noise plus the skin's motion in a still pose, worth `PRIOR_DOF` observations,

    s_g^2 = (rss_g + nu s_0^2) / (n_g - gamma_g + nu).

A marker's SD is its group's over the square root of its weight (IK task weights are relative
precisions): the residual scale sqrt(omega w) / s_g of `stage1` applies the weight, so the SDs
the problem holds are per unit weight, never below `NOISE_FLOOR`.
"""

from __future__ import annotations

import numpy as np

from .stage1 import NOISE_FLOOR, _marker_residuals, _mask

__all__ = ["estimate_noise", "noise_array", "DEFAULT_NOISE"]

DEFAULT_NOISE = 0.01
"""m: the SD of a group before its first estimate."""

PRIOR_NOISE = 0.001
"""m: the centre of each group's noise prior."""

PRIOR_DOF = 5.0
"""Observations the noise prior is worth in each group's estimate."""


def noise_array(table: dict, groups: np.ndarray) -> np.ndarray:
    """(F, M) SDs per unit weight (m) from {group label: SD per unit weight} and the (F, M) labels."""
    unit = np.vectorize(lambda g: table.get(int(g), DEFAULT_NOISE), otypes=[float])(groups) if groups.size else np.zeros(groups.shape)
    return np.maximum(unit, NOISE_FLOOR)


def estimate_noise(problem, theta, leverage: np.ndarray, groups: np.ndarray) -> dict:
    """{group label: SD per unit weight (m)} from the residuals of `problem` at theta.

    leverage : (F, M) each marker's residuals' leverage; groups : (F, M) labels.
    """
    present, _ = _mask(problem)
    r2 = (_marker_residuals(theta, problem, present) ** 2).sum(axis=2)  # (F, M)
    omega = np.ones(present.shape[0]) if problem.frame_weights is None else problem.frame_weights
    counts = omega[:, None] * present  # (F, M) observations (x 3 axes)
    labels = np.unique(groups[present])
    rss, dof = np.zeros(labels.size), np.zeros(labels.size)
    for i, g in enumerate(labels):
        cells = (groups == g) & present
        rss[i] = (counts[cells] * problem.weights[np.nonzero(cells)[1]] * r2[cells]).sum()
        dof[i] = max(3.0 * counts[cells].sum() - leverage[cells].sum(), 0.0)
    sd = np.sqrt((rss + PRIOR_DOF * PRIOR_NOISE**2) / (dof + PRIOR_DOF))
    return {int(g): max(float(v), NOISE_FLOOR) for g, v in zip(labels, sd)}
