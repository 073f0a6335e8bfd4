"""Running a calibration from files: read and prepare the trials, scale uniformly to the
subject's height, calibrate, write the outputs and the filled-in setup."""

from __future__ import annotations

import contextlib
import dataclasses
import warnings
from pathlib import Path

from ..errors import ConfigError, OsimcalWarning
from ..ik.run import ROTATE_IN_MEMORY
from ..mocap import MarkerTrajectories, check_vertical, lowpass, read_markers, sampled_runs
from ..mocap.convert import NOMINAL_HEIGHT_M
from ..model import load_model
from ..health import empty_frames_text
from ..validate import check_distinct_files, check_height, check_options, check_subject, check_trial_names, check_trial_size
from .calibrate import CalibrationOptions, CalibrationResult, calibrate_trials
from .output import write_calibration, write_calibration_files
from .setup import CalibrationSetup, check_setup

__all__ = ["calibrate", "run_setup", "trial_names", "static_name", "prepare_trial"]


def _distinct(name: str, taken) -> str:
    """`name`, or `name_2`, `name_3` ... the first not in `taken`."""
    out, k = name, 2
    while out in taken:
        out, k = f"{name}_{k}", k + 1
    return out


def trial_names(trials) -> list[str]:
    """Distinct names of trial files (or of MarkerTrajectories, by their source file; 'trial' when
    built in memory): their stems; a stem that two trials share is prefixed by each one's folder
    name (a/walk.trc, b/walk.trc -> a_walk, b_walk), then numbered. They name the trials' outputs
    (NAME_ik.mot ...) and their entries in calibration.json."""
    paths = [Path(t.source or "trial") if isinstance(t, MarkerTrajectories) else Path(t) for t in trials]
    stems = [p.stem for p in paths]
    names = []
    for path, stem in zip(paths, stems):
        folder = Path(path).resolve().parent.name
        names.append(_distinct(f"{folder}_{stem}" if stems.count(stem) > 1 and folder else stem, names))
    return names


def static_name(static, trials) -> str:
    """The static trial's name beside the trials named `trials`: its stem ('static' when not a path),
    + '_static' when a trial has that name."""
    name = Path(static).stem if isinstance(static, (str, Path)) else "static"
    return _distinct(f"{name}_static" if name in trials else name, trials)


def prepare_trial(source, *, rotate, filter_hz, time_range=None):
    """A trial read from a path (rotated lab -> model) or given in memory (taken as is), cut to
    its time range (less the frames at its ends with no marker at all) and low-passed."""
    if isinstance(source, (str, Path)):
        trial = read_markers(source, rotate=None if rotate in (None, "none") else rotate)
    else:
        trial = source
    if time_range is not None:
        trial = trial.between(*time_range)
    trial = trial.without_empty_ends()  # frames without any marker at its ends: not part of the trial
    if filter_hz:
        runs = sampled_runs(trial.times, trial.rate, trial.source)
        trial = dataclasses.replace(trial, positions=lowpass(trial.positions, trial.rate, filter_hz, source=trial.source,
                                                             runs=runs),
                                    metadata=dict(trial.metadata, filter_hz=filter_hz))
    return trial


def _with_model_files(options: CalibrationOptions, model) -> CalibrationOptions:
    """The options completed by the files beside the model: free axes, ties and marker priors
    (`<model>_free_axes.json`, `<model>_tied.json`, `<model>_marker_priors.json`), each checked
    against the model; the options' own marker priors (setup file, command line) checked too."""
    from .default_job import declared_ties, free_axes
    from .priors import check_prior_entry, read_prior_sidecar, sidecar_path

    overrides = []
    if model.path is not None:
        declared = free_axes(model.path, model.marker_names) if options.uncertain is None else None
        if declared is not None:
            options = dataclasses.replace(options, uncertain=declared)
        ties = declared_ties(model.path, model.body_names)
        if ties:
            options = dataclasses.replace(options, tied=tuple(dict.fromkeys(ties + tuple(options.tied))))
        sidecar = read_prior_sidecar(model.path, model.marker_names)
        if sidecar:
            overrides.append(("sidecar", sidecar, str(sidecar_path(model.path))))
    for source, table, *where in options.marker_priors:
        label = where[0] if where else source
        overrides.append((source, {n: check_prior_entry(n, spec, label, model.marker_names) for n, spec in table.items()}, label))
    return dataclasses.replace(options, marker_priors=tuple(overrides))


def calibrate(model, trials=(), *, static=None, static_time_range=None, markers=None, height=None, mass=None,
              rotate=None, filter_hz=None, options: CalibrationOptions = CalibrationOptions(), progress=None,
              model_height=None, geometry=()) -> CalibrationResult:
    """Calibrate a generic model on motion trials (Python API).

    Parameters
    ----------
    model : `Model` or .osim path (generic, unscaled).
    trials : a .trc/.c3d path, a list of paths or MarkerTrajectories (named by `trial_names`; a file
        given twice is refused), or {name: MarkerTrajectories} (names fit for file names:
        `osimcal.validate.check_trial_names`).
    static : optional static trial (path or MarkerTrajectories).
    markers : MarkerSet .xml to attach when `model` is a path.
    height, mass : subject height (m: the cross-check of the starting scale and the anthropometric
        prior), and mass (kg, for writing).
    rotate : lab-to-model axes ('zup', 'none', 9 numbers) of trials given as paths; ValueError
        with a trial or static given as MarkerTrajectories (read it rotated instead);
    filter_hz : marker low-pass cut-off (Hz), applied to every trial.
    options : `CalibrationOptions`. When it names no uncertain markers and the model has a
        ``<model>_free_axes.json`` beside it, the markers and free axes declared there are used;
        bodies listed in a ``<model>_tied.json`` beside it are tied to their parent's factor,
        besides `options.tied`; a ``<model>_marker_priors.json`` overrides the marker classes
        (`osimcal.calibration.priors`), under the options' own.
    model_height : the model's height (m), instead of measuring it; geometry : mesh folders to
        measure it with.

    Returns
    -------
    CalibrationResult (write it with `osimcal.calibration.write_calibration`).
    """
    from .start import starting_factor

    check_subject(height, mass, filter_hz)
    check_options(options)
    trials = [trials] if isinstance(trials, (str, Path)) else trials if isinstance(trials, dict) else list(trials)
    given = _given_files(model, markers, trials, static)
    trials = _named_trials(trials, static, rotate)
    given_options = options
    read = []  # the reading's warnings, kept with the calibration's own
    with _kept_warnings(read):
        if isinstance(model, (str, Path)):
            model = load_model(model, markers=markers)
        if height is not None:
            height = check_height(height)
        if model_height is not None:
            model_height = check_height(model_height, "model height")
        options = _with_model_files(options, model)
        named = {name: prepare_trial(trial, rotate=rotate, filter_hz=filter_hz) for name, trial in trials.items()}
        static_named = None
        if static is not None:
            static_named = static_name(static, named)
            named[static_named] = prepare_trial(static, rotate=rotate, filter_hz=filter_hz, time_range=static_time_range)
        if not named:
            raise ConfigError("calibration needs at least one trial")
        for trial in named.values():
            check_trial_size(model, trial)
            check_vertical(trial, height or NOMINAL_HEIGHT_M)  # a Z-up trial not rotated: said before the run
            if any(trial.metadata.get("empty_frames", (0, 0))):
                warnings.warn(f"{trial.source or 'trial'}: {empty_frames_text(trial.metadata['empty_frames'])}", OsimcalWarning,
                              stacklevel=2)
    factor, start, notes = starting_factor(model, named, static_named, options.weights, height, model_height, geometry)
    for note in notes:
        warnings.warn(note, OsimcalWarning, stacklevel=2)
    result = calibrate_trials(model, named, static=static_named, uniform_factor=factor, options=options, progress=progress,
                              height=height, start=start)
    result.warnings[:0] = read + notes
    if given is not None:
        result.setup = CalibrationSetup(**given, static_time_range=static_time_range, height=height, model_height=model_height,
                                        geometry=tuple(Path(g) for g in geometry), mass=mass, lab_axes=rotate,
                                        filter_cutoff=filter_hz, options=given_options)
    return result


@contextlib.contextmanager
def _kept_warnings(kept: list):
    """The OsimcalWarnings raised inside (reading the model and the trials), their texts appended
    to `kept`; every warning raised inside is passed on as it was raised when the block ends,
    also when it ends by an error."""
    caught = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield
    finally:
        for w in caught:
            if issubclass(w.category, OsimcalWarning) and str(w.message) not in kept:
                kept.append(str(w.message))
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _named_trials(trials, static, rotate) -> dict:
    """{name: trial (path or MarkerTrajectories)} of `calibrate`'s `trials`, checked: names that can
    name files inside the output folder, no file or MarkerTrajectories given twice (parts of one
    trial, `between`, are distinct trials), no rotation of trials in memory."""
    if not isinstance(trials, dict):
        wrong = [t for t in trials if not isinstance(t, (str, Path, MarkerTrajectories))]
        if wrong:
            raise ConfigError(f"trials must be .trc/.c3d paths, MarkerTrajectories or {{name: MarkerTrajectories}}, "
                              f"got a {type(wrong[0]).__name__}")
        check_distinct_files([t for t in trials if not isinstance(t, MarkerTrajectories)])
        trials = dict(zip(trial_names(trials), trials))
    check_trial_names(trials)
    objects = {}
    for name, trial in trials.items():
        if isinstance(trial, MarkerTrajectories) and objects.setdefault(id(trial), name) != name:
            raise ConfigError(f"trials {objects[id(trial)]!r} and {name!r} are the same MarkerTrajectories: each trial is given once")
    in_memory = [t for t in (*trials.values(), static) if isinstance(t, MarkerTrajectories)]
    if rotate is not None and in_memory:
        raise ValueError(ROTATE_IN_MEMORY)
    return trials


def _given_files(model, markers, trials, static) -> dict | None:
    """The `CalibrationSetup` file fields of `calibrate`'s arguments, or None when one of them is
    not a file (a model built in memory, trials given as MarkerTrajectories or named by the caller)."""
    if isinstance(model, (str, Path)):
        model_file, marker_set_file = Path(model), Path(markers) if markers else None
    else:
        model_file, marker_set_file = getattr(model, "path", None), getattr(model, "marker_set_file", None)
    paths = (*([] if isinstance(trials, dict) else trials), *(() if static is None else (static,)))
    if model_file is None or isinstance(trials, dict) or not all(isinstance(p, (str, Path)) for p in paths):
        return None
    return {"model_file": Path(model_file), "marker_set_file": marker_set_file, "trial_files": tuple(Path(t) for t in trials),
            "static_file": Path(static) if static is not None else None}


def run_setup(setup: CalibrationSetup, outdir=None, progress=None, *, overwrite: bool = False,
              claimed: bool = False) -> tuple[CalibrationResult, list[Path]]:
    """Run a calibration setup and write everything into `outdir` (or its results_directory), as
    `write_calibration` does (`overwrite`: replace a previous run there); `claimed`: `outdir` is a
    folder already taken for this run (`claim_output_folder`, the CLI's staging folder), written
    into as it is (`write_calibration_files`)."""
    check_setup(setup)
    outdir = Path(outdir or setup.results_directory or "calibration_out")
    setup = dataclasses.replace(setup, results_directory=outdir)
    result = calibrate(setup.model_file, list(setup.trial_files), static=setup.static_file,
                       static_time_range=setup.static_time_range, markers=setup.marker_set_file, height=setup.height,
                       mass=setup.mass, rotate=setup.lab_axes, filter_hz=setup.filter_cutoff, options=setup.options,
                       progress=progress, model_height=setup.model_height, geometry=setup.geometry)
    result.setup = setup
    if claimed:
        return result, write_calibration_files(result, outdir)
    return result, write_calibration(result, outdir, overwrite=overwrite)
