"""The calibration's starting scale: one uniform factor fitted to the data.

The factor is the one-parameter fit of the uniformly scaled model to the static trial (or, without
one, to frames spread over the first trial): every body scaled by the same factor s, the poses of
a few frames (`START_FRAMES`; a static pose needs fewer) and s solved together (the joint stage of
`osimcal.calibration.joint` with a single factor and no marker offsets). When s moves by more
than `RESTART` from where the IK was solved, the IK is solved again from scratch at the new s
and the fit repeated (a model far from the subject's size can put the poses in a wrong basin).

The height-based factor (subject height / model height) is kept as a cross-check: when both are
known and differ by more than health's tighter `HEIGHT_START_MISMATCH`, a warning says so. A model
height measured without meshes (from its markers and body origins) is flagged as such instead of
being trusted.
"""

from __future__ import annotations

import numpy as np

from . import lsq
from ..errors import ConfigError
from ..health import HEIGHT_START_MISMATCH
from ..ik.run import MIN_MARKERS
from ..model.types import GROUND
from .calibrate import CalibrationOptions, Run, _targets_all, no_markers_error
from .geometry import scaled_model
from .parameters import build_parameters
from .priors import marker_priors
from .subsets import choose_frames

__all__ = ["data_factor", "starting_factor", "START_FRAMES"]

START_FRAMES = {"static": 3, "dynamic": 10}
RESTART = 0.15
START_BOUNDS = (0.4, 2.5)  # relative to the guess


def data_factor(model, trials: dict, static=None, weights=None, guess: float = 1.0) -> tuple[float, dict]:
    """(the uniform factor that fits the data best, a description: trial, frames, mean marker
    distance before and after). `guess` is where the fit starts."""
    name = static if static is not None else next(iter(trials))
    trial = trials[name]
    measured = _targets_all(trial, model.marker_names)
    names = model.marker_names
    tracked = [i for i, n in enumerate(names) if n in trial.names and (weights is None or weights.get(n, 0) > 0)]
    if not tracked:
        raise no_markers_error(names, set().union(*(set(t.names) for t in trials.values())), weights)
    usable = np.flatnonzero((~np.isnan(measured[:, tracked, 0])).sum(axis=1) >= MIN_MARKERS)
    if usable.size == 0:
        raise ConfigError(f"trial '{name}': no frame has {MIN_MARKERS} tracked markers")
    count = START_FRAMES["static" if static is not None else "dynamic"]
    pick = usable[choose_frames(np.column_stack([np.zeros(usable.size), usable]), count, "even", 0)]
    pairs = np.column_stack([np.zeros(pick.size, dtype=int), pick])
    roots = {b.name for b in model.bodies if b.parent == GROUND}
    params = build_parameters(model, tracked, uncertain={}, tied=tuple(b.name for b in model.bodies if b.name not in roots))
    w = np.zeros(len(names))
    w[tracked] = [1.0 if weights is None else weights[names[i]] for i in tracked]
    options = CalibrationOptions(factor_bounds=START_BOUNDS, weights=weights)
    priors = marker_priors(model, {})
    factor, errors = float(guess), []
    for _ in range(3):
        run = Run(model, {name: trial}, [name], None, [measured], w, np.full(len(model.bodies), factor), params, priors, options, [])
        q, error = run.subset_ik(scaled_model(model, run.k_base), pairs)
        errors.append(error)
        theta, _, _ = run.solve_joint(run.problem(pairs, q), run.start_theta(), q, lsq.POLISH)
        step = float(np.median(theta[: params.n_factors]))
        factor *= step
        if abs(step - 1.0) <= RESTART:
            break
    return factor, {"trial": name, "frames": int(pick.size), "guess": float(guess), "mean_error_at_guess_m": errors[0]}


def starting_factor(model, trials, static=None, weights=None, height=None, model_height=None, search_paths=()):
    """(uniform factor, start description for calibration.json, warnings): the data's factor,
    checked against the height's when a height is given."""
    from ..scaling.uniform import height_measure

    notes = []
    by_height, measured_from, rough = None, None, False
    if height is not None:
        if model_height is None:
            model_height, measured_from, meshes, _ = height_measure(
                model, search_paths=search_paths, subject_height=float(height))
            rough = not meshes
            if rough:
                notes.append(f"model height {model_height:.3f} m measured from {measured_from} (no mesh found): it is "
                             "usually a few cm short; the height cross-check is rough (give --model-height or --geometry)")
        else:
            measured_from = "given"
        by_height = float(height) / float(model_height)
    guess = by_height if by_height is not None and 0.5 < by_height < 2.0 else 1.0
    factor, info = data_factor(model, trials, static, weights, guess)
    if height is None:
        notes.append(f"no subject height given (--height / <height>): the calibration starts from the uniform factor "
                     f"{factor:.3f} fitted to {'the static trial' if static is not None else 'the first trial (no static trial)'}, "
                     "with no height to cross-check it and no anthropometric prior")
    info.update(factor=factor, height_factor=by_height, model_height_m=model_height, model_height_from=measured_from,
                model_height_rough=rough)
    if by_height is not None and abs(factor / by_height - 1.0) > HEIGHT_START_MISMATCH[0]:
        notes.append(f"the uniform factor fitted to the data ({factor:.3f}) and the one from the height ({by_height:.3f} = "
                     f"{height:.3f} m / {model_height:.3f} m model height, {measured_from}) differ by "
                     f"{100 * abs(factor / by_height - 1.0):.0f} %: the calibration starts from the data's; check the height "
                     "and the model height (--model-height, --geometry)")
    return factor, info, notes
