"""Skin that moves with the pose, and what it leaves open in the geometry.

Soft tissue slides over the bone as the joints turn: much of a marker's skin artefact is a smooth
function of the angles of the joints next to its segment, the same in every trial of a session
(Camomilla et al. 2013, J Biomech 46:625-630, thigh markers as a function of the hip angles;
Dumas et al. 2014, J Biomech 47:476-481). The part the geometry and the poses can absorb (a shank
a little longer, a marker a little higher) leaves no residual: neither the residuals' noise model
nor resamples of the frames, which keep the same skin, can show it (`intervals`). It is modelled
as a random effect, in marker m's segment frame (rotation R_fm at frame f):

    e_fm = R_fm [ sum_k a_mk z_fk + c_m [f is a motion frame] ],    a_mk, c_m ~ N(0, tau^2 s_m^2 I_3),

z_fk = (q_fk - qbar_k) / (rms_k sqrt(K_m)) over the K_m moving, independent rotational coordinates
of the joints next to the segment (`adjacent_coordinates`), centred on the fitted frames' mean pose
and scaled to unit RMS over the marker's motion frames, so that tau^2 is the share of the marker's
noise variance s_m^2 (its SD in the motion trials) that follows the pose; c_m is where the skin
sits on average over the motion against where it sits in the static pose, a different pose (with
a static trial only).

tau^2 comes from the residuals r, by moments. The artefact the fit cannot absorb shows as residuals
that follow the basis B above (in the residuals' scaled units): r = (I - H)(B a + n), H the joint
problem's hat matrix (poses and geometry; the poses given are the final IK's, so each frame's
residuals are first re-fitted by its pose to the MAP weighting). With G = B^T (I - H) B,
G_2 = B^T (I - H)^2 B = G - V^T C P C V (H is not idempotent: P the prior's precision), noise of
variance sigma^2 per independent observation (frames that share one, `frame_weights`, count once:
the basis is smooth over them) and nu the residuals' degrees of freedom,

    E |B^T r|^2 = tau^2 tr(G^2) + sigma^2 tr(G_2),    E |r|^2 = tau^2 tr(G_2) + sigma^2 nu.

The estimate moves by C K^T B a with skin B a added to the measured markers (K the
pose-eliminated Jacobian, C the posterior covariance), so the skin adds tau^2 C V V^T C,
V = K^T B, to the geometry's covariance.
"""

from __future__ import annotations

import numpy as np

from ..kinematics.forward import kinematic_state
from ..model.types import GROUND
from .geometry import scaled_model
from .joint import pose_eliminated, residual_leverages, scaled_jacobians
from .stage1 import prior_parts

__all__ = ["adjacent_coordinates", "skin_covariance"]


def adjacent_coordinates(model) -> list[np.ndarray]:
    """Per body, the rotational, unlocked, independent coordinates of the joints next to it: its own
    joint's (unless it hangs from the ground: those place the model in the lab) and its children's."""
    rotational = np.zeros(len(model.coordinates), dtype=bool)
    rotational[model.independent] = True
    rotational &= [c.motion_type == "rotational" and not c.locked for c in model.coordinates]
    out = []
    for b in range(len(model.bodies)):
        joints = [j for j in model.joints if (j.child == b and j.parent != GROUND) or j.parent == b]
        out.append(np.array(sorted({c for j in joints for c in j.coordinates if rotational[c]}), dtype=int))
    return out


def _pose_features(q, omega, seen, coordinates, dynamic) -> np.ndarray:
    """(F, K') one marker's z_fk (module docstring) of its moving coordinates, then its motion
    frames' indicator when there are static frames."""
    dq = q[:, coordinates] - (omega[:, None] * q[:, coordinates]).sum(axis=0) / omega.sum()
    rms = np.sqrt((omega[seen, None] * dq[seen] ** 2).sum(axis=0) / omega[seen].sum())
    moving = rms > 1e-6
    z = dq[:, moving] / (rms[moving] * np.sqrt(max(moving.sum(), 1)))
    return np.c_[z, dynamic.astype(float)] if (~dynamic).any() else z


def _basis(model, problem, s, q, dynamic):
    """The artefact's basis in scaled residual units: the marker of each column (J,) and its
    values (F, J, 3) on that marker's three residuals (columns: marker, feature, segment axis)."""
    present, sw = s.present, s.sw
    sd = np.broadcast_to(problem.noise_sd, present.shape) / np.sqrt(np.maximum(problem.weights, 1e-300))[None, :]
    omega = np.ones(len(q)) if problem.frame_weights is None else problem.frame_weights
    R = kinematic_state(scaled_model(model, s.k, s.d), q).R
    adjacent = adjacent_coordinates(model)
    markers, values = [], []
    for m, marker in enumerate(model.markers):
        seen = present[:, m] & dynamic
        if marker.body == GROUND or not seen.any():
            continue
        scale = sw[:, m] * np.sqrt(np.mean(sd[seen, m] ** 2))  # (F,) s_m in scaled units
        for feature in _pose_features(q, omega, seen, adjacent[marker.body], dynamic).T:
            for axis in range(3):
                markers.append(m)
                values.append((scale * feature)[:, None] * R[:, marker.body, :, axis])
    return np.array(markers, dtype=int), (np.stack(values, axis=1) if values else np.zeros((len(q), 0, 3)))


def _moments(s, J_t, J_q, A_inv, C, markers, b, omega):
    """(G (J, J), V (n_t, J), B^T r (J,), |r|^2, nu): the pieces of the module docstring, r the
    residuals with each frame's pose re-fitted (r - J_q A^-1 J_q^T r)."""
    F, M = s.present.shape
    r = s.r.reshape(F, 3 * M)
    r = (r - (J_q @ (A_inv @ (np.swapaxes(J_q, 1, 2) @ r[..., None])))[..., 0]).reshape(F, M, 3)
    J_t4, J_q4 = J_t.reshape(F, M, 3, -1), J_q.reshape(F, M, 3, -1)
    n_b = markers.size
    JqB, JtB = np.zeros((F, J_q.shape[2], n_b)), np.zeros((J_t.shape[2], n_b))
    BtB, Btr = np.zeros((n_b, n_b)), np.zeros(n_b)
    for m in np.unique(markers):
        js = np.flatnonzero(markers == m)
        JqB[:, :, js] = np.einsum("fiq,fji->fqj", J_q4[:, m], b[:, js])
        JtB[:, js] = np.einsum("fit,fji->tj", J_t4[:, m], b[:, js])
        BtB[np.ix_(js, js)] = np.einsum("fji,fki->jk", b[:, js], b[:, js])
        Btr[js] = np.einsum("fji,fi->j", b[:, js], r[:, m])
    V = pose_eliminated(J_t, J_q, A_inv, JtB, JqB)
    G = BtB - np.einsum("fqj,fqk->jk", JqB, A_inv @ JqB, optimize=True) - V.T @ C @ V
    nu = 3.0 * (omega[:, None] * s.present).sum() - residual_leverages(J_t, J_q, A_inv, C, omega).sum()
    return G, V, Btr, float((r**2).sum()), float(nu)


def skin_covariance(problem, theta, model, q, *, free, dynamic, precision=None) -> tuple[np.ndarray, dict]:
    """((n_t, n_t) the covariance the pose-following skin adds to theta's, a summary) at the
    geometry theta and poses q (F, n_coordinates); dynamic : (F,) which frames are of motion trials
    (the artefact's size is measured on theirs); precision : `joint_precision` there, if known.
    No motion frame: zero."""
    s, J_t, J_q, A_inv, C = scaled_jacobians(problem, theta, model, q, free=free, precision=precision)
    markers, b = _basis(model, problem, s, q, np.asarray(dynamic, dtype=bool))
    n_t = J_t.shape[2]
    if markers.size == 0:
        return np.zeros((n_t, n_t)), {"pose_share": 0.0, "absorbed_share": None, "columns": 0}
    omega = np.ones(len(q)) if problem.frame_weights is None else problem.frame_weights
    G, V, Btr, rr, nu = _moments(s, J_t, J_q, A_inv, C, markers, b, omega)
    CV = C @ V
    J_prior = prior_parts(np.asarray(theta, dtype=float), problem)[1]
    trG, trG2 = float(np.trace(G)), float((G * G).sum())
    trG_2 = trG - float(((J_prior @ CV) ** 2).sum())  # tr(G_2) = tr G - tr(V^T C P C V), P = J_prior^T J_prior
    det = trG2 * nu - trG_2**2
    tau2 = max((float(Btr @ Btr) * nu - trG_2 * rr) / det, 0.0) if det > 0 else 0.0
    summary = {"pose_share": tau2, "absorbed_share": 1.0 - trG / max(float((b**2).sum()), 1e-300), "columns": int(markers.size)}
    return tau2 * (CV @ CV.T), summary
