"""Out-of-sample marker error: the last geometric stage fitted on part of the data, and the
marker error of that geometry on the rest (the paper's Table 2 does it across trials).

With two or more dynamic trials the last one is held out whole ("trials"); with one, its frames
are cut into blocks at least as long as its residuals stay correlated (and at most a sixth of
the trial), and every other block is held out ("blocks"); a trial too short for its residuals'
correlation to be measured (still alike at the longest lag looked at) is not cut: the error is
then not measured (neighbouring frames are not independent samples). The static trial, when there is one,
always stays in. Both errors are the mean marker distance of an IK of those frames with the
geometry fitted on the training part alone. A close fit bought by free offsets shows as a gap
between them.
"""

from __future__ import annotations

import numpy as np

from . import lsq
from .geometry import scaled_model
from .subsets import longest_lag

__all__ = ["out_of_sample", "split"]


NOTHING_TO_HOLD = "no dynamic frames to hold out"


def split(run, pairs):
    """(held-out mask over pairs, scheme, what is held out), or a str saying why nothing can be
    held out."""
    dynamic = [int(t) for t in np.unique(pairs[:, 0]) if run.trial_names[t] != run.static]
    if len(dynamic) >= 2:
        held = dynamic[-1]
        return pairs[:, 0] == held, "trials", f"trial {run.trial_names[held]}"
    if not dynamic:
        return NOTHING_TO_HOLD
    t = dynamic[0]
    n_frames = run.measured[t].shape[0]
    if t in run.block and run.block[t] >= longest_lag(n_frames):
        return (f"trial {run.trial_names[t]} ({n_frames} frames) is too short to hold out blocks: its residuals are "
                f"still alike {run.block[t]} frames apart, the longest lag measured, so no frames are independent of "
                "the ones fitted (a second trial gives a measured out-of-sample error)")
    rows = pairs[:, 0] == t
    frames = pairs[rows, 1]
    span = int(np.ptp(frames)) + 1
    block = max(run.block.get(t, 1), int(np.ceil(span / 6)))
    ids = (pairs[:, 1] - frames.min()) // block
    held = rows & (ids % 2 == 1)
    if not held.any() or held.sum() == rows.sum():
        return NOTHING_TO_HOLD
    return held, "blocks", f"every other block of {block} frames of {run.trial_names[t]}"


def out_of_sample(run, pairs, q, theta):
    """(calibration.json's "out_of_sample" dict, the geometry fitted on the training part and the
    poses of every pair with it (F, n), to start the full stage from). Without frames to hold
    out: a dict saying why, theta and q unchanged."""
    cut = split(run, pairs)
    if isinstance(cut, str):
        return {"scheme": "none", "reason": cut}, theta, q
    held, scheme, what = cut
    train = ~held
    problem = run.with_noise(pairs[train], q[train], theta)
    theta_train, q_train, _ = run.solve_joint(problem, theta, q[train], lsq.HOLDOUT)
    fitted = scaled_model(run.model, *run.geometry_of(theta_train))
    dynamic = np.array([run.trial_names[t] != run.static for t in pairs[:, 0]])
    q_all = np.array(q)
    q_all[train] = q_train
    q_all[train & dynamic], inside = run.subset_ik(fitted, pairs[train & dynamic], q_train[dynamic[train]])
    q_all[held], outside = run.subset_ik(fitted, pairs[held], q[held])
    return {"scheme": scheme, "held_out": what, "in_sample_mean_m": inside, "out_of_sample_mean_m": outside,
            "ratio": outside / inside if inside > 0 else float("inf"), "frames_in": int((train & dynamic).sum()),
            "frames_out": int(held.sum())}, theta_train, q_all
