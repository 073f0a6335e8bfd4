"""The calibration loop (Muller, Germain, Pontonnier & Dumont, ISBS 2015), as a MAP estimate.

Start from the uniformly scaled model and an IK of a subset of frames (random, even, or the
most diverse marker clouds); then repeat
  (1) with the joint coordinates of those frames fixed, find the segment factors and the
      uncertain markers' local positions of highest posterior density (`stage1`: the marker
      residuals over the noise variance, the offsets over their prior variance from
      `priors`, optionally an anthropometric prior on the lengths);
  (2) redo the IK of those frames with the new geometry (warm-started);
until their mean marker distance changes by less than `tolerance` (5 %) between iterations.
Then every frame of every trial is solved loosely with the calibrated geometry, a last geometric
stage runs over evenly spread frames (`polish_frames`) with their poses refined together with the
geometry (`joint`), and the final IK of every frame starts from those poses.

Before that last stage, the same stage is fitted on part of the data only (blocks of frames, or
all trials but one) and the marker error of the rest is measured: the out-of-sample error
(`osimcal.calibration.holdout`). After it, every length gets an interval
(`osimcal.calibration.intervals`): the posterior covariance of the MAP problem, or, with
bootstrap resamples, their spread plus the part of the posterior the prior decides.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, OsimcalWarning
from ..ik import inverse_kinematics
from ..ik.run import MIN_MARKERS, build_problem
from ..ik.solver import marker_errors, solve_batch
from ..ik.starts import solve_from_first
from ..progress import as_progress
from . import lsq
from .geometry import linear_geometry, scaled_model, segment_lengths
from .identifiability import length_status, tie_notes
from .joint import joint_leverage, joint_precision, solve_joint
from .parameters import build_parameters
from .priors import CLASSES, marker_priors
from .noise import estimate_noise, noise_array
from .stage1 import Stage1Problem, isotropy_prior, solve_stage1, stack_priors, stage1_leverage, undetermined
from .subsets import choose_frames, correlation_frames

__all__ = ["CalibrationOptions", "CalibrationResult", "calibrate_trials", "parameters_at_bounds"]


@dataclass(frozen=True)
class CalibrationOptions:
    """Options of the method; defaults are the paper's where it gives them."""

    frames: int = 30  # frames in the geometric stage
    subset: str = "random"  # random | even | diverse
    seed: int = 0
    bootstrap: int = 0  # B resamples for the uncertainty (0: the posterior covariance alone)
    factor_bounds: tuple = (0.8, 1.2)  # relative to the uniformly scaled model
    max_displacement: float = 0.1  # m, per free marker axis: a safety bound; the prior holds offsets (osimcal.calibration.priors)
    marker_priors: tuple = ()  # (source, {marker: class | sigma (m) | {"class", "sigma_m"}}) pairs, later ones win
    class_sigma: dict | None = None  # class -> prior SD (m) replacing osimcal.calibration.priors.CLASS_SIGMA
    isotropy: float = 0.04  # per-axis factors: prior SD of each axis factor about its segment's mean (0: none)
    anthropometry: str = "weak"  # prior on lengths given height: off | weak | full (osimcal.calibration.anthropometry)
    sex: str | None = None  # "male" | "female" | None (both) for the anthropometric prior
    tolerance: float = 0.05  # relative change of the mean marker distance
    max_iterations: int = 20
    symmetric: bool = False
    follow_parent: bool = True
    uncertain: dict | None = None  # marker -> free axes; None: markers with fixed=false, xyz
    weights: dict | None = None  # marker weights (IK and stage 1); None: 1 for every marker; a dict: its markers only (an IKTaskSet)
    static_frames: int = 5  # frames taken from the static trial
    static_use: str = "both"  # frames of stage 1 from: "static", "dynamic", "both"
    tied: tuple = ()  # body names forced to follow their parent
    joint: bool = True  # the polish and the bootstrap refine their frames' poses too (osimcal.calibration.joint)
    polish_frames: int = 60  # after convergence, one last stage on this many evenly spaced frames (0: the paper's loop alone)
    per_axis: bool = False  # one factor per body axis (x, y, z) instead of one per segment
    holdout: bool = True  # measure the out-of-sample marker error (osimcal.calibration.holdout)


@dataclass
class CalibrationResult:
    """Everything a calibration produced (see `osimcal.calibration.output` for the files)."""

    model: object  # kinematic model with the calibrated geometry
    generic: object  # the model before any scaling
    uniform_factor: float
    factors: np.ndarray  # (B,) absolute factors relative to the generic model
    displacements: np.ndarray  # (M, 3) m, in body frames of the generic model
    parameter_names: list
    ik: dict  # trial name -> IKResult
    history: list  # per iteration: mean error (m), criterion, factors
    frames_used: list  # (trial name, frame index, time)
    lengths: dict  # segment name -> length (m)
    generic_lengths: dict
    uncertainty: dict = field(default_factory=dict)
    undetermined: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    converged: bool = False
    markers: dict = field(default_factory=dict)  # marker -> MarkerPrior
    length_table: dict = field(default_factory=dict)  # length -> {measured, follows, ...}
    out_of_sample: dict = field(default_factory=dict)
    anthropometry: dict = field(default_factory=dict)
    start: dict = field(default_factory=dict)  # how the uniform factor was found (osimcal.calibration.start)
    noise_sd: dict = field(default_factory=dict)  # trial -> marker class -> the noise SD (m) the final stage assumed
    options: CalibrationOptions | None = None  # the options it ran with
    static: str | None = None  # the static trial's name among `ik`, if any
    stage_frames: dict = field(default_factory=dict)  # motion frames of the geometric stages, unknowns per segment
    setup: object | None = None  # the CalibrationSetup of files and subject it ran on, when they were paths

    @property
    def health(self) -> dict:
        """The health verdict (`osimcal.health`) calibration.json carries: {"trustworthy", "problems", ...}."""
        from .output import result_summary  # noqa: PLC0415 (output builds on this module)

        options = {} if self.options is None else {"options": dataclasses.asdict(self.options)}
        return result_summary(self, inputs=options)["health"]


def _mean_error(results) -> float:
    values = [r.errors[~r.failed].ravel() for r in results]
    values = np.concatenate(values) if values else np.zeros(0)
    values = values[~np.isnan(values)]
    if values.size == 0:
        raise ConfigError("every frame of every trial failed IK: nothing to calibrate on")
    return float(values.mean())


ITERATION_TOLERANCE = 1e-4
"""IK step tolerance (rad / m) inside the iterations; the final IK uses the IK default (1e-6)."""


def _run_ik(model, trials, weights, initial=None, tolerance=ITERATION_TOLERANCE, report=None, label="IK"):
    """IK of every trial; `initial` maps (some) trial names to starting coordinates (N, n). Inside the
    iterations (loose tolerance) a frame gets at most 30 iterations: far from the subject's
    geometry, poses crawl along flat valleys that the next geometric stage reshapes anyway.
    `report` (`osimcal.progress`) counts the frames solved over all trials under `label`."""
    out = {}
    cap = 30 if tolerance >= ITERATION_TOLERANCE else 100
    report = as_progress(report)
    total, before = sum(t.n_frames for t in trials.values()), 0
    report.step(label, 0, total)
    for name, trial in trials.items():
        init = None if initial is None else initial.get(name)
        counted = lambda done, n, before=before: report.step(label, before + done, total)  # noqa: E731
        out[name] = inverse_kinematics(model, trial, weights, initial=init, quiet=True, tolerance=tolerance, max_iterations=cap,
                                       progress=counted)
        before += trial.n_frames
    report.step(label, total, total)
    return out


@dataclass
class Run:
    """What every step of one calibration shares: the model, the data and the parameter layout."""

    model: object
    trials: dict
    trial_names: list
    static: str | None
    measured: list  # (N, M, 3) per trial
    weights: np.ndarray  # (M,)
    k_base: np.ndarray  # (B,)
    params: object
    priors: dict  # marker -> MarkerPrior
    options: CalibrationOptions
    pools: list  # (trial index, name, usable frames, count)
    height: float | None = None  # m, for the anthropometric prior
    factor_prior: object = None  # FactorPrior of the lengths (anthropometry), or None
    anthropometry: dict = field(default_factory=dict)  # length -> prior entry
    block: dict = field(default_factory=dict)  # trial index -> correlation length (frames)
    noise: dict = field(default_factory=dict)  # noise group (trial x 3 + class) -> SD (m) per unit weight
    detected: tuple = ()  # bodies tied because nothing determines their factor
    report: object = None  # osimcal.progress object

    def geometry_of(self, theta):
        """(factors (B,), or (B, 3) per axis; displacements (M, 3)) of a parameter vector."""
        kappa, d = self.params.split(theta)
        T = self.params.tie_matrix()
        driven = T.sum(axis=1) > 0
        k = (np.repeat(self.k_base, 3) * np.where(driven, T @ kappa, 1.0)).reshape(-1, 3)
        return (k if self.params.per_axis else k[:, 0]), d

    def start_theta(self):
        return np.r_[np.ones(self.params.n_factors), np.zeros(len(self.params.displacements))]

    def offset_sd(self) -> np.ndarray:
        """(D,) prior SD of each displacement parameter in the generic body frame (m)."""
        names = self.model.marker_names
        return np.array([self.priors[names[m]].sigma / self.k_base[max(self.model.markers[m].body, 0)]
                         for m, _ in self.params.displacements])

    def frame_weights(self, pairs) -> np.ndarray:
        """omega (F,) of (trial, frame) pairs: the frames of one static pose share one observation;
        dynamic frames closer than their trial's correlation length share theirs."""
        omega = np.ones(len(pairs))
        for t in np.unique(pairs[:, 0]):
            rows = pairs[:, 0] == t
            if self.trial_names[t] == self.static:
                omega[rows] = 1.0 / rows.sum()
            elif t in self.block:
                span = max(1, np.ptp(pairs[rows, 1]) + 1)
                omega[rows] = min(1.0, span / rows.sum() / self.block[t])
        return omega

    def set_parameters(self, params):
        """Use a parameter layout, and the anthropometric prior on its lengths."""
        from .anthropometry import length_prior

        self.params = params
        self.factor_prior, self.anthropometry = length_prior(self.model, params, self.k_base, self.height,
                                                             self.options.anthropometry, self.options.sex)

    def factor_axes(self) -> int:
        """3 when each segment's three axis factors are held together by the isotropy prior, else 1."""
        return 3 if self.params.per_axis and self.options.isotropy else 1

    def factor_priors(self):
        """The FactorPrior rows of the lengths and, for per-axis factors, of the isotropy (or None)."""
        iso = isotropy_prior(self.params.n_factors, self.options.isotropy) if self.params.per_axis and self.options.isotropy else None
        return stack_priors(self.factor_prior, iso)

    def problem(self, pairs, q, noise_sd=None) -> Stage1Problem:
        """The geometric stage of (trial, frame) pairs at poses q (F, n), with the run's noise SDs
        (or `noise_sd` for every marker)."""
        targets = np.stack([self.measured[t][f] for t, f in pairs])
        noise = noise_array(self.noise, self.noise_groups(pairs)) if noise_sd is None else noise_sd
        return Stage1Problem(linear_geometry(self.model, q), targets, self.weights, self.k_base, self.params.tie_matrix(),
                             self.params.displacements, self.options.factor_bounds, self.options.max_displacement,
                             self.offset_sd(), noise, self.frame_weights(pairs), self.factor_priors())

    def with_noise(self, pairs, q, theta, joint: bool = True) -> Stage1Problem:
        """The stage of `pairs` at poses q with the noise SDs its residuals at theta show (kept as
        the run's; `osimcal.calibration.noise`): the residuals' leverages from the joint problem,
        or (`joint` false, inside the paper's loop, which only has to come close) from stage 1's
        with each frame's pose taking its share of the frame's observations."""
        problem = self.problem(pairs, q)
        free = self.coordinate_bounds()[0]
        leverage = (joint_leverage(problem, theta, self.model, q, free=free) if joint
                    else stage1_leverage(problem, theta, int(free.sum())))
        groups = self.noise_groups(pairs)
        self.noise.update(estimate_noise(problem, theta, leverage, groups))
        return dataclasses.replace(problem, noise_sd=noise_array(self.noise, groups))

    def noise_groups(self, pairs) -> np.ndarray:
        """(F, M) the noise group of each marker in each frame: its trial and prior class."""
        classes = np.array([CLASSES.index(self.priors[n].cls) for n in self.model.marker_names])
        return np.asarray(pairs)[:, :1] * len(CLASSES) + classes[None, :]

    def noise_table(self) -> dict:
        """{trial: {class: SD (m) per unit weight}} of the noise the run assumes."""
        out = {}
        for g, sd in sorted(self.noise.items()):
            out.setdefault(self.trial_names[g // len(CLASSES)], {})[CLASSES[g % len(CLASSES)]] = sd
        return out

    def coordinate_bounds(self):
        """(free, lower, upper) of the independent coordinates."""
        cs = [self.model.coordinates[i] for i in self.model.independent]
        free = np.array([not c.locked for c in cs])
        lower = np.array([c.range[0] if c.clamped else -np.inf for c in cs])
        upper = np.array([c.range[1] if c.clamped else np.inf for c in cs])
        return free, lower, upper

    def solve_joint(self, problem, theta, q, settings=lsq.JOINT, label=None):
        """The joint stage from (theta, q); `label`: count its iterations in the run's progress."""
        free, lower, upper = self.coordinate_bounds()
        counted = None if label is None or self.report is None else (lambda i, n: self.report.step(label, i, n))
        return solve_joint(problem, theta, self.model, q, free=free, lower=lower, upper=upper, settings=settings, progress=counted)

    def precision(self, problem, theta, q):
        return joint_precision(problem, theta, self.model, q, free=self.coordinate_bounds()[0])

    def subset_ik(self, geometry_model, pairs, q_start=None):
        """IK of the chosen frames only (as the paper's loop does): coordinates and distances."""
        q_out = np.zeros((len(pairs), len(self.model.coordinates)))
        errors = []
        for t in np.unique(pairs[:, 0]):
            rows = np.flatnonzero(pairs[:, 0] == t)
            q_out[rows], e = _frames_ik(geometry_model, self.trials[self.trial_names[t]], pairs[rows, 1], self.options.weights,
                                        None if q_start is None else q_start[rows])
            errors.append(e[~np.isnan(e)])
        return q_out, float(np.concatenate(errors).mean())

    def correlation_lengths(self, current, ik, trials) -> dict:
        """{trial index: how many frames apart its marker residuals stop being alike} of `trials`
        (indices), with the geometry `current` at the poses of `ik` (trial name -> IKResult)."""
        out = {}
        for t in trials:
            name = self.trial_names[t]
            residuals = current.marker_positions(ik[name].q) - self.measured[t]
            residuals[:, self.weights == 0] = np.nan
            residuals[ik[name].failed] = np.nan
            out[int(t)] = correlation_frames(residuals)
        return out

    def labels(self) -> list[str]:
        return [f"factor:{n}" for n in self.params.factor_names()] + [f"offset:{n}" for n in self.params.displacement_names()]


def calibrate_trials(model, trials: dict, *, static: str | None = None, uniform_factor: float = 1.0,
                     options: CalibrationOptions = CalibrationOptions(), progress=None, height=None,
                     start: dict | None = None) -> CalibrationResult:
    """Calibrate `model` (generic, unscaled) on named `MarkerTrajectories` (dict name -> trial).

    static : the name of the static trial among `trials`, if any.
    uniform_factor : the initial uniform scale (`osimcal.calibration.start`).
    progress : told of every iteration (`osimcal.progress.as_progress`: a callable(message), or an
        object whose step() also counts the frames of each IK, the polish's iterations and the
        bootstrap's resamples).
    height : subject height (m), for the anthropometric prior (none without it).
    start : how the uniform factor was found (kept in the result).
    """
    from .holdout import out_of_sample

    report = as_progress(progress)
    say = report.event
    run, notes = _prepare(model, trials, static, uniform_factor, options, height)
    run.report = report
    chosen = _choose_subset(run)
    theta, q_sub, history, converged, weak_notes = _loop(run, chosen, say)
    notes += weak_notes
    if not converged:
        notes.append(f"stopped after {options.max_iterations} iterations without meeting the {100 * options.tolerance:g} % rule")
    if options.symmetric:
        notes.append("left and right segments share one factor (symmetric): the lengths and their intervals assume "
                     "a symmetric subject and do not cover a difference between the sides")
    k, d = run.geometry_of(theta)
    current = scaled_model(model, k, d)
    initial, pairs, holdout, solved = None, chosen, {}, {}
    if options.polish_frames > 0 and options.joint:
        rough = _run_ik(current, run.trials, options.weights, report=report, label=f"IK of {len(run.trials)} trial(s), loose")
        run.block = run.correlation_lengths(current, rough, [t for t, n in enumerate(run.trial_names) if n != run.static])
        pairs = _polish_pairs(run, rough)
        q_polish = np.concatenate([rough[run.trial_names[t]].q[[f]] for t, f in pairs])
        if options.holdout:
            say("out-of-sample check: the last stage fitted on part of the data")
            holdout, theta, q_polish = out_of_sample(run, pairs, q_polish, theta)
        say(f"polish: geometric stage on {pairs.shape[0]} frames")
        theta, q_polish, solved = _polish(run, pairs, q_polish, theta)
        if not solved["converged"]:
            notes.append(f"the polish stopped at its cap of {solved['iterations']} iterations, still lowering its cost: "
                         "the lengths and offsets are not at their optimum")
        k, d = run.geometry_of(theta)
        current = scaled_model(model, k, d)
        initial = {name: np.array(r.q) for name, r in rough.items()}
        for row, (t, f) in enumerate(pairs):
            initial[run.trial_names[t]][f] = q_polish[row]
    say(f"IK of every frame of {len(run.trials)} trial(s) with the calibrated geometry")
    ik = _run_ik(current, run.trials, options.weights, initial=initial, tolerance=1e-6, report=report, label="final IK")
    final_error = _mean_error(ik.values())  # (raises when every frame failed)
    loop_error = _calibration_frames_error(run, ik, chosen)  # on the frames iteration 0 measured the start on
    if initial is not None:
        history.append({"iteration": "polish", "mean_error_m": final_error, "criterion": None,
                        "factors": np.asarray(k).tolist(), "frames": int(pairs.shape[0]),
                        "calibration_frames_error_m": _finite_or_none(loop_error),
                        "solver_iterations": int(solved["iterations"]), "solver_converged": bool(solved["converged"])})
        say(f"polish on {pairs.shape[0]} frames: mean marker distance {1000 * final_error:.2f} mm")
    q_fit = np.concatenate([ik[run.trial_names[t]].q[[f]] for t, f in pairs])
    final_problem = run.problem(pairs, q_fit)
    notes += _bound_notes(run, theta)
    labels = run.labels()
    weak = undetermined(final_problem, theta, labels, axes=run.factor_axes())
    factors_weak = [w for w in weak if w.startswith("factor:")]
    if factors_weak:
        notes.append("segment factors the data and the priors barely determine (posterior SD above 5 %): " + ", ".join(factors_weak))
    notes += _worse_than_start(history[0]["mean_error_m"], loop_error)
    status = length_status(model, run.params, options.tied, run.detected)
    intervals = _uncertainty(run, current, ik, pairs, theta, q_fit, final_problem, status)
    notes += _prior_set_notes(intervals["lengths_m"])
    lengths = segment_lengths(model, k)
    anthropometry = _z_scores(run.anthropometry, lengths)
    for n in notes:
        warnings.warn(n, OsimcalWarning, stacklevel=2)
    frames_used = [(run.trial_names[t], int(f), float(run.trials[run.trial_names[t]].times[f])) for t, f in chosen]
    table = {name: dict(status[name], length_m=value) for name, value in lengths.items()}
    return CalibrationResult(current, model, float(uniform_factor), k, d, labels, ik, history, frames_used, lengths,
                             segment_lengths(model, run.k_base), intervals, weak, notes, converged, run.priors, table,
                             holdout, anthropometry, start or {}, run.noise_table(), options, static,
                             _stage_frames(run, chosen, pairs if initial is not None else None))


def _stage_frames(run, chosen, pairs) -> dict:
    """The motion (non-static) frames the loop's and the polish's geometric stages fitted on, and
    the most unknowns one segment has (its factor(s) and its markers' free offset components),
    for the health check `osimcal.health.STAGE_FRAMES_RULE`."""
    params = run.params
    counts = np.zeros(len(params.body_names), dtype=int)
    for m, _ in params.displacements:
        if run.model.markers[m].body >= 0:
            counts[run.model.markers[m].body] += 1
    for b in np.flatnonzero(params.follows >= 0):
        if params.groups[params.follows[b]][0] == b:  # the body that owns its factor group
            counts[b] += 3 if params.per_axis else 1
    motion = [int(run.trial_names[int(t)] != run.static) for t, _ in chosen]
    out = {"loop_motion_frames": int(sum(motion)), "loop_frames": len(motion),
           "unknowns_per_segment": int(counts.max()), "segment": params.body_names[int(counts.argmax())]}
    if pairs is not None:
        out.update(polish_motion_frames=int(sum(run.trial_names[int(t)] != run.static for t in pairs[:, 0])),
                   polish_frames=int(pairs.shape[0]))
    return out


def _uncertainty(run, current, ik, pairs, theta, q_fit, final_problem, status) -> dict:
    """The intervals of the final geometry (`osimcal.calibration.intervals`): the posterior with
    poses that repeat counted once, plus the skin that follows the pose (`osimcal.calibration.skin`)
    and what the ties assume (`osimcal.calibration.ties`), with the bootstrap's resamples when asked for."""
    from .intervals import bootstrap_intervals, posterior_intervals, repeat_covariance, trial_repeats
    from .skin import skin_covariance
    from .ties import TIE_SD, tie_covariance

    precision = run.precision(final_problem, theta, q_fit)
    repeats = trial_repeats(run, ik, pairs)
    dynamic = np.array([run.trial_names[t] != run.static for t in pairs[:, 0]])
    free = run.coordinate_bounds()[0]
    skin, skin_summary = skin_covariance(final_problem, theta, run.model, q_fit, free=free, dynamic=dynamic, precision=precision)
    ties, tied = tie_covariance(final_problem, theta, run.model, q_fit, run.params, free=free, declared=run.options.tied,
                                detected=run.detected, precision=precision)
    systematic = skin + ties  # what no resample of the frames can show
    covariance = repeat_covariance(run, final_problem, theta, q_fit, pairs, precision, repeats) + systematic
    intervals = posterior_intervals(run, theta, precision, status, final_problem, covariance)
    if run.options.bootstrap:
        intervals = bootstrap_intervals(run, current, ik, pairs, theta, precision, status, final_problem, covariance, systematic)
    intervals["pose_repeats"] = {run.trial_names[t]: r for t, r in repeats.items()}
    intervals["skin"] = skin_summary
    intervals["ties"] = {"sd": TIE_SD, "follows": tied}
    intervals["method"] += f", and the skin that follows the pose ({100 * skin_summary['pose_share']:.0f} % of the marker noise)"
    if tied:
        intervals["method"] += f", and the ties (each tied segment's factor within {100 * TIE_SD:.0f} % SD of the one it follows)"
    return intervals


def _prepare(model, trials, static, uniform_factor, options, height=None):
    """The Run of a calibration, and the notes so far (units, markers without data, ties)."""
    notes: list[str] = []
    trials = {name: trial.without_empty_ends() for name, trial in trials.items()}  # as the IK sees them
    if options.static_use not in ("static", "dynamic", "both"):
        raise ConfigError(f"static_use must be static, dynamic or both, got '{options.static_use}'")
    if options.static_use == "static" and static is None:
        raise ConfigError("static_use='static' needs a static trial")
    units = {t.metadata.get("units") for t in trials.values()}
    if len(units - {None}) > 1:
        notes.append(f"trials were recorded in different units ({', '.join(sorted(u for u in units if u))}); all were converted to metres")
    names = model.marker_names
    in_data = set().union(*(t.names_with_data() for t in trials.values()))  # a blank column is no data
    weights = options.weights
    tracked = [i for i, n in enumerate(names) if n in in_data and (weights is None or weights.get(n, 0) > 0)]
    if not tracked:
        named = set().union(*(t.names for t in trials.values()))
        raise no_markers_error(names, in_data, weights, blank=sorted((named - in_data) & set(names)))
    absent = [n for n in names if n not in in_data]
    if absent:
        notes.append(f"model markers with no data in any trial, not used: {', '.join(absent)}")
    params = _parameters(model, tracked, options, options.tied)
    _check_per_axis(model, params)
    if params.n == 0:
        raise ConfigError("nothing to calibrate: no segment factor is free and no marker is uncertain")
    w = np.zeros(len(names))
    w[tracked] = [1.0 if weights is None else weights[names[i]] for i in tracked]
    axes = {names[m]: "" for m in range(len(names))}
    for m, a in params.displacements:
        axes[names[m]] += "xyz"[a]
    priors = marker_priors(model, axes, options.marker_priors, options.class_sigma)
    trial_names = list(trials)
    measured = [_targets_all(trials[name], names) for name in trial_names]
    run = Run(model, trials, trial_names, static, measured, w, np.full(len(model.bodies), float(uniform_factor)), params, priors,
              options, _pools(trials, trial_names, static, measured, tracked, options), height)
    run.set_parameters(params)
    return run, notes


def _check_per_axis(model, params) -> None:
    """ConfigError, before any work, for per-axis factors on a body OpenSim scales only uniformly."""
    from ..scaling.rules import uniform_only_bodies

    if not params.per_axis:
        return
    for body, why in uniform_only_bodies(model).items():
        if params.follows[body] >= 0:
            raise ConfigError(f"per-axis factors: body '{model.bodies[body].name}' needs one uniform factor: it is {why} "
                              "(OpenSim does not define non-uniform scaling there); calibrate without per-axis factors")


def no_markers_error(names, in_data, weights, blank=()) -> ConfigError:
    """The error for trials that share no (weighted) marker with the model, listing both sides;
    blank : model markers the trials name but hold no data for in any frame."""
    weighted = "" if weights is None else f"; weighted markers: {', '.join(sorted(weights)) or 'none'}"
    empty = f"; the trials name {len(blank)} of the model's markers but hold no data for them in any frame ({', '.join(blank)})" if blank else ""
    return ConfigError(f"no model marker appears in the trials: the model has {len(names)} "
                       f"({', '.join(names) or 'none: attach a marker set with --markers'}); the trials have {len(in_data)} with data "
                       f"({', '.join(sorted(in_data)) or 'none'}){empty}{weighted}")


def _parameters(model, tracked, options, tied):
    return build_parameters(model, tracked, uncertain=options.uncertain, follow_parent=options.follow_parent,
                            symmetric=options.symmetric, tied=tuple(tied), per_axis=options.per_axis)


def _pools(trials, trial_names, static, measured, tracked, options):
    """Candidate frames of the geometric stage per trial: (trial index, name, frames with enough
    tracked markers, how many to take)."""
    pools = []
    for t_i, name in enumerate(trial_names):
        is_static = name == static
        if (options.static_use == "static" and not is_static) or (options.static_use == "dynamic" and is_static and len(trials) > 1):
            continue
        cloud = measured[t_i][:, tracked]  # (N, K, 3)
        frames = np.flatnonzero((~np.isnan(cloud[..., 0])).sum(axis=1) >= MIN_MARKERS)
        pools.append((t_i, name, frames, options.static_frames if is_static else options.frames))
    if not any(p[2].size for p in pools):
        raise ConfigError(f"every frame of every trial failed IK: none has {MIN_MARKERS} tracked markers")
    return pools


def _choose_subset(run) -> np.ndarray:
    """(F, 2) the (trial, frame) pairs of the paper's loop."""
    tracked = np.flatnonzero(run.weights > 0)
    chosen = []
    for t_i, name, frames, count in run.pools:
        cand = np.column_stack([np.full(frames.size, t_i), frames])
        cloud = run.measured[t_i][frames][:, tracked].reshape(frames.size, -1)
        gaps = np.isnan(cloud)
        means = np.where(gaps, 0.0, cloud).sum(axis=0) / np.maximum((~gaps).sum(axis=0), 1)
        cloud = np.where(gaps, means, cloud)  # k-means ("diverse") needs no gaps: a gap takes its column's mean
        pick = choose_frames(cand, count, run.options.subset, run.options.seed + t_i, cloud)
        chosen.append(cand[pick])
    return np.concatenate(chosen)


def _loop(run, chosen, say):
    """The paper's loop on the chosen frames: (theta, their poses, history, converged, notes)."""
    options, notes = run.options, []
    theta = run.start_theta()
    k, d = run.geometry_of(theta)
    say(f"iteration 0: IK of {len(chosen)} calibration frames with the uniformly scaled model (factor {run.k_base[0]:.4f})")
    q_sub, error = run.subset_ik(scaled_model(run.model, k, d), chosen)
    history = [{"iteration": 0, "mean_error_m": error, "criterion": None, "factors": k.tolist()}]
    say(f"iteration 0: mean marker distance {1000 * error:.2f} mm")
    theta, run.detected = _tie_undetermined(run, chosen, q_sub, theta)
    notes += tie_notes(run.model, run.params, options.tied, run.detected)
    converged = False
    for g in range(1, options.max_iterations + 1):
        theta, _ = solve_stage1(run.with_noise(chosen, q_sub, theta, joint=False), theta)
        k, d = run.geometry_of(theta)
        q_sub, new_error = run.subset_ik(scaled_model(run.model, k, d), chosen, q_sub)
        criterion = abs(new_error - error) / error
        history.append({"iteration": g, "mean_error_m": new_error, "criterion": criterion, "factors": np.asarray(k).tolist()})
        say(f"iteration {g}: mean marker distance {1000 * new_error:.2f} mm (change {100 * criterion:.1f} %)")
        error = new_error
        if criterion < options.tolerance:
            converged = True
            break
    return theta, q_sub, history, converged, notes


NOMINAL_NOISE = 0.002
"""m: the marker noise at which the tie check asks whether a factor is determined (a good fit's)."""


def _tie_undetermined(run, chosen, q_sub, theta):
    """Segments whose factor neither the frames nor the priors determine follow their parent
    (said, not hidden): the run's parameters are rebuilt; returns (theta, the bodies tied)."""
    probe = run.problem(chosen, q_sub, noise_sd=NOMINAL_NOISE)
    weak = [n[len("factor:"):] for n in undetermined(probe, theta, run.labels(), axes=run.factor_axes()) if n.startswith("factor:")]
    if not weak:
        return theta, ()
    params = run.params
    groups = {n.rsplit(".", 1)[0] if params.per_axis else n for n in weak}
    bodies = tuple(sorted({run.model.bodies[b].name for grp, gname in zip(params.groups, params.group_names())
                           if gname in groups for b in grp}))
    tracked = list(np.flatnonzero(run.weights > 0))
    run.set_parameters(_parameters(run.model, tracked, run.options, tuple(run.options.tied) + bodies))
    return run.start_theta(), bodies


def _polish_pairs(run, rough) -> np.ndarray:
    """Evenly spread (trial, frame) pairs over every pool, for the last geometric stage."""
    pairs = []
    total = max(1, sum(p[2].size for p in run.pools))
    for t_i, name, frames, count in run.pools:
        usable = np.intersect1d(frames, np.flatnonzero(~rough[name].failed))
        share = max(count, int(round(run.options.polish_frames * usable.size / total)))
        pick = choose_frames(np.column_stack([np.full(usable.size, t_i), usable]), share, "even", run.options.seed)
        pairs.append(np.column_stack([np.full(pick.size, t_i), usable[pick]]))
    return np.concatenate(pairs)


def _polish(run, pairs, q, theta, passes: int = 2):
    """The joint MAP stage on `pairs`: the noise is re-estimated from its residuals and the stage
    solved once more if the estimate moved by more than 10 %. Returns theta, q and the last
    solve's info (`solve_joint`)."""
    problem = run.with_noise(pairs, q, theta)
    for _ in range(passes):
        before = dict(run.noise)
        theta, q, info = run.solve_joint(problem, theta, q, lsq.POLISH, label="polish (iterations, at most)")
        problem = run.with_noise(pairs, q, theta)
        if all(abs(run.noise[g] - before[g]) <= 0.1 * before[g] for g in before):
            break
    return theta, q, info


def _bound_notes(run, theta) -> list[str]:
    """Warnings for parameters on their bounds and offsets far outside their prior, saying why."""
    out = []
    labels = run.labels()
    P = run.params.n_factors
    stopped = parameters_at_bounds(theta, labels, P, run.options.factor_bounds, run.options.max_displacement)
    if stopped:
        out.append("calibrated parameters stopped at their bounds (the markers pull further: check the marker placement and "
                   "labels, or the model): " + ", ".join(stopped))
    sd = run.offset_sd()
    far = np.flatnonzero(np.abs(theta[P:]) > 3.0 * sd)
    if far.size:
        names = run.model.marker_names
        items = [f"{labels[P + j]} = {1000 * theta[P + j]:+.1f} mm ({run.priors[names[run.params.displacements[j, 0]]].cls}, "
                 f"prior SD {1000 * sd[j]:.0f} mm)" for j in far]
        out.append("marker offsets more than 3 prior SDs from their model site (the data pull them there: check the marker's "
                   "placement or class, or the model): " + ", ".join(items))
    return out


PRIOR_SET_SHARE = 0.9
"""A measured length whose posterior variance is more than this share the priors' is one the data
hardly measure (`osimcal.calibration.intervals.prior_share`; along one direction the share is
P / (H + P): 0.9 when the data hold a ninth of the priors' information, 0.5 when as much). On
real trials most lengths lie at 0.3-0.85, landmark-based scaling as it is (gait2392: thigh 0.55,
pelvis 0.79); a foot with only a heel and a toe marker, both free, at 0.96-0.99."""


def _prior_set_notes(lengths: dict) -> list[str]:
    """A warning naming the measured lengths that the data hardly measure."""
    items = [f"{name} ({100 * s['prior_share']:.0f} %)" for name, s in lengths.items() if s["prior_share"] > PRIOR_SET_SHARE]
    if not items:
        return []
    return [f"lengths the data hardly measure (the priors' share of their variance over {100 * PRIOR_SET_SHARE:.0f} %): "
            + ", ".join(items) + ". The markers leave these open: each value follows where the marker priors expect the "
            "segment's markers, so a marker placed off its usual site biases it (its interval allows for this); more markers "
            "on the segment would measure it"]


def _calibration_frames_error(run, ik, chosen) -> float:
    """Mean marker distance (m) of the final IK over the loop's frames (`chosen`), the frames its
    iteration 0 measured the uniform start on; inf when every one of them failed."""
    errors = [ik[run.trial_names[t]].errors[f] for t, f in chosen if not ik[run.trial_names[t]].failed[f]]
    return float(np.nanmean(np.concatenate(errors))) if errors else np.inf


def _finite_or_none(value: float):
    return value if np.isfinite(value) else None


def _worse_than_start(start: float, final: float) -> list[str]:
    """A warning when the calibrated geometry fits the loop's frames worse than the uniform start (m)
    by the health check's rule (`osimcal.health.worse_than_start`: the verdict then fails too)."""
    from ..health import worse_than_start

    if worse_than_start(start, final):
        return [f"the calibrated model fits the calibration frames worse than the uniformly scaled start "
                f"({1000 * final:.2f} mm against {1000 * start:.2f} mm): do not use it"]
    return []


def _z_scores(anthropometry: dict, lengths: dict) -> dict:
    """The anthropometric prior's entries with each calibrated length's distance from it in SDs."""
    return {name: dict(entry, length_m=lengths[name], z=(lengths[name] - entry["prior_mean_m"]) / entry["prior_sd_m"])
            for name, entry in anthropometry.items()}


def parameters_at_bounds(theta, labels, n_factors: int, factor_bounds, max_displacement: float, tolerance: float = 1e-6) -> list[str]:
    """Labels of the parameters of `theta` (factors first, then displacements in m) that lie on a
    bound, each with its value: 'factor:humerus_r.x = 1.2000', 'offset:LFHD.z = -50.0 mm'."""
    out = []
    for i, (label, value) in enumerate(zip(labels, theta)):
        lo, hi = factor_bounds if i < n_factors else (-max_displacement, max_displacement)
        if value <= lo + tolerance or value >= hi - tolerance:
            out.append(f"{label} = {value:.4f}" if i < n_factors else f"{label} = {1000 * value:+.1f} mm")
    return out


def _targets_all(trial, names) -> np.ndarray:
    """(N, M, 3) measured positions of the model's markers in every frame (NaN where absent)."""
    out = np.full((trial.n_frames, len(names), 3), np.nan)
    index = {n: i for i, n in enumerate(trial.names)}
    for m, n in enumerate(names):
        if n in index:
            out[:, m] = trial.positions[:, index[n]]
    return out


def _frames_ik(model, trial, frames, weights, initial=None):
    """IK of some frames of a trial, without a warm start (`solve_from_first`) or from `initial` (F, n):
    coordinates (F, n_coordinates) and marker distances (F, K) in m."""
    sub = dataclasses.replace(trial, times=trial.times[frames], positions=trial.positions[frames])
    problem, _ = build_problem(model, sub, weights)
    every = np.arange(len(frames))
    # at most 15 iterations: on the first geometry, poses crawl along flat valleys that the next
    # geometric stage reshapes anyway (30 gave the same calibration of gait2392 and the sample)
    loose = dict(tolerance=ITERATION_TOLERANCE, max_iterations=15)
    if initial is None:
        u, _ = solve_from_first(problem, problem.base[model.independent], every, **loose)
    else:
        u, _, _ = solve_batch(problem, np.asarray(initial)[:, model.independent], every, **loose)
    return problem.full(u), marker_errors(problem, u)
