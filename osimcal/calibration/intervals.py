"""95 % intervals of the calibrated factors, offsets and lengths.

Without resamples they come from the posterior covariance of the MAP problem at its optimum (the
inverse of the Gauss-Newton Hessian of the dimensionless cost, poses marginalised: Laplace's
approximation). It holds both what the noise leaves open and what only the prior decides.

With B bootstrap resamples (trials, then blocks of frames within each, `subsets.block_bootstrap`),
the final stage is re-solved on each; the spread of the estimates measures the noise as it is,
correlated in time and pose-dependent, which the posterior's noise model simplifies. What a
resample cannot show is the prior's pull, the same in every resample: its share of the
posterior, C P C (C the posterior covariance, P the prior's precision: the expected squared bias
from a prior whose truth is drawn from it), is added to the resamples' variance. The variance
reported is the larger of that and the posterior's: the resamples, each re-solved from the
estimate, can understate the spread along flat directions (on gait2392 subjects whose offsets
follow the priors, resamples plus prior share covered 74 % of the lengths, the posterior 100 %),
and the posterior understates a noise that is more correlated than its model.

Soft tissue moves with the pose, so a trial that comes back to its poses (every stride of a walk)
brings the same skin errors back: its frames, independent in time beyond the residuals'
correlation length, are not independent observations of the geometry. The posterior counts each
trial's information once per pose it holds (`pose_repeats`, `repeat_covariance`: C (sum_t r_t H_t
+ P) C); this is the posterior the bootstrap is compared with too, whose resamples of one trial
carry the same strides.

Soft tissue that follows the pose also biases the estimate, the same way in every resample: the
part of it the geometry absorbs leaves no residual (`osimcal.calibration.skin`). Its covariance,
from the share of the noise that follows the angles, is added to the posterior's and to the
resamples' (`bootstrap_intervals`' `systematic`). So is what the ties assume: a tied segment
scaled as its parent moves the measured factors beside it (`osimcal.calibration.ties`).

A length that is not measured (it follows another segment's factor, `identifiability`) gets no
interval. Every interval is the estimate +- 1.96 SD. Each measured length also gets its prior
share (`prior_share`): how much of its posterior variance the priors hold, near 1 for a length
the data hardly measure.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model.types import GROUND
from ..progress import as_progress
from .geometry import segment_length_jacobian, segment_lengths
from .joint import joint_precision
from .stage1 import posterior_covariance, prior_parts
from .subsets import block_bootstrap

__all__ = ["posterior_intervals", "bootstrap_intervals", "repeat_covariance", "trial_repeats", "pose_repeats", "prior_share"]


def _stats(estimate, sd, mean=None, **parts) -> dict:
    out = {"mean": float(estimate if mean is None else mean), "std": float(sd),
           "ci95": [float(estimate - 1.96 * sd), float(estimate + 1.96 * sd)]}
    out.update({k: float(v) for k, v in parts.items()})
    return out


def _jacobians(run, theta):
    """(length names, d length / d theta (L, n), d factor / d theta (B, 3, n))."""
    k, _ = run.geometry_of(theta)
    names, J = segment_length_jacobian(run.model, k)
    B, P, D = len(run.model.bodies), run.params.n_factors, len(run.params.displacements)
    slopes = (np.repeat(run.k_base, 3)[:, None] * run.params.tie_matrix()).reshape(B, 3, P)
    J_length = np.hstack([np.einsum("lba,bap->lp", J, slopes), np.zeros((len(names), D))])
    J_factor = np.concatenate([slopes, np.zeros((B, 3, D))], axis=2)
    return names, J_length, J_factor


def _prior_precision(problem, theta) -> np.ndarray:
    """P (n, n): the prior's share of the Gauss-Newton Hessian at theta."""
    J = prior_parts(np.asarray(theta, dtype=float), problem)[1]
    return J.T @ J


def prior_share(C, P, row) -> float:
    """The priors' share (0-1) of the posterior variance of the quantity d/d theta = row: the
    posterior covariance C splits exactly into what the data's precision H and the priors' P give,
    C = C H C + C P C, so the share is row C P C row / row C row. Near 0 the data measure the
    quantity; near 1 only the priors set it (a noiseless trial would not pin it down either)."""
    Ca = C @ row
    total = float(row @ Ca)
    return float(Ca @ P @ Ca) / total if total > 0 else 1.0


def _table(run, theta, variance_of, status, share_of, mean_of=None):
    """The intervals dict from functions giving each quantity's variance (of a row of the
    Jacobians), each length's prior share (`share_of` of its row) and each resample mean."""
    names, J_length, J_factor = _jacobians(run, theta)
    k, _ = run.geometry_of(theta)
    lengths = segment_lengths(run.model, k)
    per_axis = np.asarray(k).ndim == 2
    factors = {}
    for b, body in enumerate(run.model.bodies):
        if run.params.follows[b] < 0:
            continue
        values = np.atleast_2d(k)[b] if per_axis else np.array([k[b]])
        sds = [np.sqrt(variance_of(J_factor[b, a], ("factor", b, a))) for a in range(3 if per_axis else 1)]
        stats = [_stats(v, s, None if mean_of is None else mean_of(("factor", b, a))) for a, (v, s) in enumerate(zip(values, sds))]
        factors[body.name] = dict(zip("xyz", stats)) if per_axis else stats[0]
    P = run.params.n_factors
    offsets = {}
    for j, name in enumerate(run.params.displacement_names()):
        row = np.zeros(theta.size)
        row[P + j] = 1.0
        offsets[name] = _stats(theta[P + j], np.sqrt(variance_of(row, ("offset", j))), None if mean_of is None else mean_of(("offset", j)))
    out_lengths = {}
    for i, name in enumerate(names):
        if status[name]["measured"]:
            out_lengths[name] = _stats(lengths[name], np.sqrt(variance_of(J_length[i], ("length", i))),
                                       None if mean_of is None else mean_of(("length", i)), prior_share=share_of(J_length[i]))
    return {"factors": factors, "offsets_m": offsets, "lengths_m": out_lengths}


def pose_repeats(q, block: int, joint_coordinates) -> float:
    """How many times a trial's frames repeat their poses (>= 1): of its independent samples,
    frames `block` apart (the residuals' correlation length), how many (itself included) lie
    within half the median step between neighbours in time of each one's pose, on average: the
    trial's pose comes back there. A trial that holds one pose repeats it at every sample.

    Soft tissue moves with the pose: frames that come back to a pose (every stride of a walk)
    bring its skin artefact back, so they are not independent observations of the geometry, however
    far apart in time. q : (N, n) the trial's coordinates; joint_coordinates : (n,) which of them are
    joint angles and translations between segments (not the model's placement in the lab)."""
    poses = np.asarray(q)[:: max(1, int(block))][:, joint_coordinates]
    poses = poses[np.all(np.isfinite(poses), axis=1)]
    if poses.shape[0] < 3:
        return 1.0
    step = np.median(np.linalg.norm(np.diff(poses, axis=0), axis=1))
    distance = np.linalg.norm(poses[:, None] - poses[None, :], axis=2)
    return float(np.mean((distance < 0.5 * step).sum(axis=1))) if step > 0 else float(poses.shape[0])


def repeat_covariance(run, problem, theta, q, pairs, precision, repeats: dict) -> np.ndarray:
    """(n, n) the posterior covariance with each trial's data counted `repeats[trial]` times too
    often (`trial_repeats`): C (sum_t r_t H_t + P) C = C + C (sum_t (r_t - 1) H_t) C, C the
    posterior covariance, H_t the precision trial t's data give (poses marginalised), P the
    prior's. The estimate is the same; its spread is that of a noise that comes back with the
    pose. With every r_t = 1 it is C."""
    C = posterior_covariance(precision)
    omega = np.ones(len(pairs)) if problem.frame_weights is None else problem.frame_weights
    free = run.coordinate_bounds()[0]
    P = _prior_precision(problem, theta)
    extra = np.zeros_like(C)
    for t in np.unique(pairs[:, 0]):
        if repeats.get(int(t), 1.0) > 1.0:
            alone = dataclasses.replace(problem, frame_weights=np.where(pairs[:, 0] == t, omega, 0.0))
            extra += (repeats[int(t)] - 1.0) * (joint_precision(alone, theta, run.model, q, free=free) - P)
    return C + C @ extra @ C


def trial_repeats(run, ik, fitted) -> dict:
    """{trial index: pose_repeats} of the dynamic trials among `fitted`'s (trial, frame) pairs."""
    model = run.model
    placement = {c for j in model.joints if j.parent == GROUND for c in j.coordinates}
    joint_coordinates = np.array([i not in placement and not model.coordinates[i].locked for i in range(len(model.coordinates))])
    out = {}
    for t in np.unique(fitted[:, 0]):
        name = run.trial_names[t]
        if name != run.static and int(t) in run.block:
            result = ik[name]
            out[int(t)] = pose_repeats(result.q[~result.failed], run.block[int(t)], joint_coordinates)
    return out


def _share_of(C, P):
    """row -> `prior_share` of the posterior covariance C and the priors' precision P."""
    return lambda row: prior_share(C, P, row)


def posterior_intervals(run, theta, precision, status, problem, covariance=None) -> dict:
    """Intervals from the posterior covariance inv(precision) at the MAP estimate theta of
    `problem`, or from `covariance` (`repeat_covariance`) when given."""
    posterior = posterior_covariance(precision)
    C = posterior if covariance is None else covariance
    table = _table(run, theta, lambda row, key: float(row @ C @ row), status, _share_of(posterior, _prior_precision(problem, theta)))
    return dict(table, method="the posterior" if covariance is None else "the posterior, poses that repeat counted once", resamples=0)


def _resample_pairs(run, fitted, blocks, rng):
    """One bootstrap resample of the (trial, frame) pairs: dynamic trials drawn with replacement
    (when there are two or more), blocks of frames within each; the static trial always kept."""
    dynamic = [t for t in blocks if run.trial_names[t] != run.static]
    kept = [t for t in blocks if run.trial_names[t] == run.static]
    drawn = kept + (list(rng.choice(dynamic, size=len(dynamic), replace=True)) if len(dynamic) > 1 else dynamic)
    pairs = []
    for t in drawn:
        rows = np.flatnonzero(fitted[:, 0] == t)
        pairs.append(fitted[rows[block_bootstrap(fitted[rows, 1], blocks[t], rng)]])
    return np.concatenate(pairs)


def bootstrap_intervals(run, current, ik, fitted, theta, precision, status, final_problem, covariance=None, systematic=None) -> dict:
    """The final geometric stage re-solved on `run.options.bootstrap` resamples of the frames it
    was fitted on (`fitted`, (trial, frame) pairs), from the converged coordinates: each
    quantity's variance is the resamples' plus the prior's share of the posterior and what no
    resample can show (`systematic`, (n, n): the skin's, `osimcal.calibration.skin`, and the
    ties', `osimcal.calibration.ties`), at least the posterior's (or `covariance`'s,
    `repeat_covariance` + the systematic part; module docstring)."""
    rng = np.random.default_rng(run.options.seed + 7919)
    blocks = run.correlation_lengths(current, ik, np.unique(fitted[:, 0]))
    samples = []
    report = as_progress(run.report)
    report.event(f"bootstrap: {run.options.bootstrap} resamples of the final geometric stage")
    report.step("bootstrap", 0, run.options.bootstrap)
    for b in range(run.options.bootstrap):
        pairs = _resample_pairs(run, fitted, blocks, rng)
        q = np.concatenate([ik[run.trial_names[t]].q[[f]] for t, f in pairs])
        problem = run.problem(pairs, q)
        if run.options.joint:
            th, _, _ = run.solve_joint(problem, theta, q)
        else:
            from .stage1 import solve_stage1

            th, _ = solve_stage1(problem, theta)
        samples.append(th)
        report.step("bootstrap", b + 1, run.options.bootstrap)
    samples = np.array(samples)
    C, P = posterior_covariance(precision), _prior_precision(final_problem, theta)
    bias = C @ P @ C + (0.0 if systematic is None else systematic)
    values = _resampled_values(run, samples)
    floor = C if covariance is None else covariance

    def variance_of(row, key):
        spread = np.var(values[key], ddof=1) if len(samples) > 1 else 0.0
        return float(max(spread + row @ bias @ row, row @ floor @ row))

    table = _table(run, theta, variance_of, status, _share_of(C, P), mean_of=lambda key: float(np.mean(values[key])))
    dynamic = [t for t in blocks if run.trial_names[t] != run.static]
    return dict(table, method="the larger of the posterior (poses that repeat counted once) and the bootstrap + the prior's share", resamples=int(run.options.bootstrap),
                block_frames={run.trial_names[t]: int(b) for t, b in blocks.items()}, trials_resampled=len(dynamic) > 1)


def _resampled_values(run, samples) -> dict:
    """(kind, index...) -> the values of every factor, offset and length over the resamples."""
    out = {}
    P = run.params.n_factors
    per_axis = run.params.per_axis
    for s in samples:
        k, _ = run.geometry_of(s)
        k3 = np.atleast_2d(k) if per_axis else np.asarray(k)[:, None]
        for b in range(len(run.model.bodies)):
            for a in range(k3.shape[1]):
                out.setdefault(("factor", b, a), []).append(k3[b, a])
        for j in range(len(run.params.displacements)):
            out.setdefault(("offset", j), []).append(s[P + j])
        for i, value in enumerate(segment_lengths(run.model, k).values()):
            out.setdefault(("length", i), []).append(value)
    return {key: np.array(v) for key, v in out.items()}
