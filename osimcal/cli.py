"""The `osimcal` command line: thin wrappers that parse options, call one library function and
write outputs.

Exit status: 0 when the outputs were written; 2 for bad input (the message names the file and
what is wrong); 3 when a calibration ran but its result should not be trusted (the reasons are
printed first; --accept-poor turns it into 0). Events are printed on stderr as they happen, with a
progress bar for long steps on a terminal (-q: neither); results go to stdout.
"""

from __future__ import annotations

import argparse
import re
import sys
import warnings

from . import __version__
from .errors import OsimcalError, OsimcalWarning

__all__ = ["main", "build_parser"]

EXIT_BAD_INPUT = 2
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a reader that went away
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C
ROTATE_HELP = ("lab axes to OpenSim's Y-up frame: 'zup' (a Z-up lab: (x,y,z)->(x,z,-y)), 'yup' or 'none' (as they are), "
               "or the nine numbers of a row-major rotation matrix, separated by commas or spaces ('1,0,0,0,0,1,0,-1,0')")
"""The --rotate help of every command that reads a trial (`osimcal.mocap.lab_rotation`)."""
KEEP_PREFIX_HELP = "keep Subject: label prefixes (S1:RASI), for a trial whose subjects or objects share labels"


def _show_warning(message, category, filename, lineno, file=None, line=None):
    stream = file or sys.stderr
    if issubclass(category, OsimcalWarning):
        print(f"warning: {message}", file=stream)
    else:
        print(warnings.formatwarning(message, category, filename, lineno, line), end="", file=stream)


def _display(args):
    """The progress display of a command (`osimcal.progress`): None with -q; events only when
    stderr is not a terminal; events and bars on a terminal."""
    if getattr(args, "quiet", False):
        return None
    from .progress import TerminalProgress

    return TerminalProgress(sys.stderr, bars=sys.stderr.isatty())


def _frame_counter(display, label: str):
    """callable(done, total) for the IK's progress argument, drawing `label`'s bar (None without display)."""
    if display is None:
        return None
    return lambda done, total: display.step(label, done, total)


class _CommandParser(argparse.ArgumentParser):
    """A sub-command's parser: options may come between its positionals (`calibrate MODEL --height
    1.8 TRIAL`, as OpenSim users write model, marker set, trial), and what it does not know is an
    error under its own usage, not the top-level one."""

    _parsing = False

    def parse_known_args(self, args=None, namespace=None):
        if self._parsing:  # parse_known_intermixed_args parses in two passes through this method
            return super().parse_known_args(args, namespace)
        self._parsing = True
        try:
            namespace, extras = self.parse_known_intermixed_args(args, namespace)
        finally:
            self._parsing = False
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace, extras


def _parser(sub, name: str, help: str, example: str, description: str | None = None):
    """A sub-command parser whose help ends with an example."""
    p = sub.add_parser(name, help=help, description=description or help[0].upper() + help[1:] + ".",
                       epilog=f"example:\n  {example}", formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help="no progress display")
    return p


def _add_overwrite(p) -> None:
    p.add_argument("--overwrite", action="store_true", help="replace outputs that exist already (refused otherwise)")


def _cmd_info(args) -> int:
    import json

    from .model import load_model
    from .model.summary import format_summary, model_summary

    summary = model_summary(load_model(args.model, markers=args.markers))
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def _add_info(sub) -> None:
    p = _parser(sub, "info", "show a model's bodies, joints, coordinates and markers",
                "osimcal info gait2392_simbody.osim --markers gait2392_Scale_MarkerSet.xml --json | head")
    p.add_argument("model", help="OpenSim model (.osim, 4.x or 3.x)")
    p.add_argument("--markers", default=None, help="OpenSim MarkerSet .xml to attach")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_info)


def _parse_weights(items, marker_names=None) -> dict | None:
    """{marker: weight} of --weight MARKER=W items (None without any); ConfigError naming --weight for
    a bad weight or a marker not in `marker_names` (when given)."""
    if not items:
        return None
    from .errors import ConfigError, did_you_mean
    from .validate import number

    weights = {}
    for item in items:
        name, sep, value = item.partition("=")
        weights[name] = number(value, f"--weight {item!r} (NAME=WEIGHT)", lo=0.0, hi=1e12) if sep else 1.0
        if marker_names is not None and name not in marker_names:
            raise ConfigError(f"--weight {item!r}: the model has no marker '{name}'{did_you_mean(name, marker_names)}")
    return weights


def _weights_over(base, marker_names, items) -> dict | None:
    """`base` ({marker: weight} of a task set, None: every marker at 1) with the --weight MARKER=W
    items on top: each named marker gets its weight, every other keeps its own. ConfigError (see
    `_parse_weights`) for a marker not in `marker_names`."""
    given = _parse_weights(items, marker_names)
    if given is None:
        return base
    weights = dict.fromkeys(marker_names, 1.0) if base is None else dict(base)
    return {**weights, **given}


def _check_tracked(weights, model, trial, source: str, need: int = 3, why: str = "") -> None:
    """ConfigError naming `source` when `weights` leave fewer than `need` markers of both the model
    and `trial` (a `MarkerTrajectories`) tracked, while more are there to track; `why` is appended."""
    from .errors import ConfigError

    common = [n for n in model.marker_names if n in set(trial.names)]
    tracked = [n for n in common if weights is None or weights.get(n, 0.0) > 0]
    need = min(need, len(common))
    if len(tracked) < need:
        listed = f" ({', '.join(tracked)})" if tracked else ""
        raise ConfigError(f"{source} leaves {len(tracked)} tracked marker{'s' * (len(tracked) != 1)}{listed} "
                          f"of the {len(common)} the model and {trial.source or 'the trial'} share; IK needs {need}{why}")


def _cmd_fk(args) -> int:
    from .atomic import refuse_overwrite_input
    from .kinematics.motion import coordinates_from_motion, held_at_locks
    from .mocap import MarkerTrajectories, read_motion, write_trc
    from .model import load_model
    from .output_folder import check_new_files

    check_new_files([args.output], overwrite=args.overwrite, inputs=[args.model, args.motion, args.markers])
    model = load_model(args.model, markers=args.markers)
    if not model.markers:
        raise OsimcalError(f"{args.model}: the model has no markers (attach a marker set with --markers)")
    table = read_motion(args.motion)
    q = held_at_locks(model, coordinates_from_motion(model, table), args.motion)
    x = model.marker_positions(q)
    # one row (a static pose) has no rate of its own: 1 Hz, as any would do
    rate = (table.n_rows - 1) / float(table.times[-1] - table.times[0]) if table.n_rows > 1 else 1.0
    trajectories = MarkerTrajectories(table.times, tuple(model.marker_names), x, rate, str(args.motion), {"units": "m"})
    refuse_overwrite_input(args.output, [args.model, args.motion, args.markers])
    write_trc(args.output, trajectories, units="mm")
    print(f"wrote {args.output}: {len(model.markers)} markers, {table.n_rows} frames")
    return 0


def _add_fk(sub) -> None:
    p = _parser(sub, "fk", "marker trajectories of a motion (.mot/.sto) -> .trc (mm)",
                "osimcal fk gait2392_simbody.osim walk1_ik.mot --markers gait2392_Scale_MarkerSet.xml -o walk1_model.trc")
    p.add_argument("model", help="OpenSim model (.osim)")
    p.add_argument("motion", help="coordinates (.mot/.sto; degrees or radians as its header says; locked coordinates are held at their locked values, as OpenSim does)")
    p.add_argument("--markers", help="OpenSim MarkerSet .xml to attach")
    p.add_argument("-o", "--output", required=True, help="output .trc")
    _add_overwrite(p)
    p.set_defaults(func=_cmd_fk)


def _ik_outputs(args, setup):
    """(motion path, errors path or None) of `osimcal ik`. A setup decides as OpenSim's IK tool
    does: the motion goes to its <output_motion_file> and, when <report_errors> is true (OpenSim's
    default), the errors to <results_directory>/<tool name>_ik_marker_errors.sto, both relative to
    the setup's folder. -o moves both beside the -o file (nothing is written near the setup
    then), and --errors names the errors file."""
    from pathlib import Path

    if setup is None:
        return args.output, args.errors
    if setup.report_marker_locations:
        warnings.warn(f"{setup.path}: <report_marker_locations> is true, but osimcal does not write the model marker "
                      "locations (osimcal fk MODEL MOTION gives them as a .trc)", OsimcalWarning, stacklevel=2)
    if args.output:
        errors = Path(args.output).parent / f"{setup.name}_ik_marker_errors.sto" if setup.report_errors else None
        return args.output, args.errors or errors
    return setup.output_motion_file, args.errors or setup.errors_file()


def _check_ik_outputs(args, setup, output, errors) -> None:
    """Outputs named by a setup stay inside its folder or results directory; -o and --errors differ."""
    from .atomic import distinct_outputs

    if setup is not None:
        if not args.output:
            _inside_setup_folders(output, setup, "<output_motion_file>")
        if errors is not None and not args.errors and not args.output:
            _inside_setup_folders(errors, setup, "the marker errors of <report_errors>")
    distinct_outputs({"the motion (-o)": output, "the marker errors (--errors)": errors})


def _inside_setup_folders(path, setup, what: str) -> None:
    """ConfigError when an output an IK setup names leaves its folder and its <results_directory>
    (Pose2Sim's setups name '../...' paths), naming each folder once and -o as the way out."""
    from .atomic import is_inside
    from .errors import ConfigError

    folders = [setup.path.parent] + ([setup.results_directory] if setup.results_directory else [])
    if any(is_inside(path, f) for f in folders):
        return
    where = f"the setup's folder {setup.path.parent.resolve()}"
    results = setup.results_directory
    if results and not (is_inside(results, setup.path.parent) and is_inside(setup.path.parent, results)):  # another folder
        where += f" and its <results_directory> {results.resolve()}"
    raise ConfigError(f"{setup.path}: {what} {path} lies outside {where}: osimcal writes a setup's outputs only there "
                      "(a name with '..' may not leave; OpenSim would write it); -o FILE overrides <output_motion_file> (the motion goes "
                      "there, the marker errors beside it)")


def _cmd_ik(args) -> int:
    from pathlib import Path

    from .ik import inverse_kinematics, write_ik_outputs
    from .ik.setup import read_task_set, setup_file
    from .mocap import read_markers
    from .model import load_model
    from .output_folder import check_new_files
    from .validate import check_time_range

    setup = _read_ik_setup(args.setup) if args.setup else None
    model_path = args.model or (setup_file(setup, "model_file") if setup else None)
    trial_path = args.trial or (setup_file(setup, "marker_file") if setup else None)
    output, errors = _ik_outputs(args, setup)
    if model_path is None or trial_path is None or output is None:
        where = f"{setup.path}: names no " + ", ".join(tag for tag, v in (("<model_file>", model_path), ("<marker_file>", trial_path),
                                                                           ("<output_motion_file>", output)) if v is None) + "; " if setup else ""
        raise OsimcalError(f"{where}ik needs a model, a trial and an output (-o), on the command line or in --setup")
    _check_ik_outputs(args, setup, output, errors)
    start, end = args.start, args.end
    check_time_range(start, end, ("--start", "--end"))
    if setup and setup.time_range and start is None and end is None:
        start, end = setup.time_range
    model = load_model(model_path, markers=args.markers)
    task_set, task_source = (read_task_set(args.tasks), args.tasks) if args.tasks else (setup.tasks if setup else None, args.setup)
    base = task_set.marker_weights if task_set is not None and task_set.marker_weights else None
    misnamed = task_set.misnamed_markers(model.marker_names, model_path) if base else []
    for text in misnamed:  # OpenSim 4.6's IK tool ignores such a task silently
        warnings.warn(f"{text}: ignored, as OpenSim's IK tool ignores it (a model marker without an applied task "
                      "is not tracked)", OsimcalWarning, stacklevel=1)
    if base:
        base = {n: w for n, w in base.items() if n in model.marker_names}
    weights = _weights_over(base, model.marker_names, args.weight)
    trial = read_markers(trial_path, rotate=args.rotate, strip_prefix=not args.keep_prefix)
    if weights is not None:
        _check_tracked(weights, model, trial, "--weight" if args.weight else f"{task_source}: <IKTaskSet>",
                       why="".join(f"; {t}" for t in misnamed))
    tasks = task_set.coordinate_tasks if task_set else ()
    coordinate_file = setup_file(setup, "coordinate_file") if setup else None
    check_new_files([output, errors], overwrite=args.overwrite,  # after the inputs' own checks: their errors come first
                    inputs=[model_path, trial_path, args.markers, args.setup, args.tasks])
    result = inverse_kinematics(model, trial, weights, start=start, end=end, coordinate_tasks=tasks,
                                coordinate_file=coordinate_file,
                                progress=_frame_counter(_display(args), "IK"),
                                constraint_weight=setup.constraint_weight if setup else float("inf"))
    inputs = [p for p in (model_path, trial_path, args.markers, args.setup, args.tasks) if p]
    written = write_ik_outputs(model, result, output, errors, inputs=inputs, overwrite=args.overwrite)
    health = result.health
    lines = _verdict_lines(health)
    if lines:
        print("\n".join(lines))
    print(result.summary())
    for path in written:
        print(f"wrote {Path(path)}")
    return _health_exit(args, health)


def _read_ik_setup(path):
    """`read_ik_setup(path)`; a task set file given as the setup is told to go to --tasks."""
    from .errors import OsimParseError
    from .ik import read_ik_setup
    from .model.parse import document_element

    try:
        return read_ik_setup(path)
    except OsimParseError as exc:
        try:
            document_element(path, "IKTaskSet", "")
        except OsimParseError:
            raise exc from None
        raise OsimParseError(path, "is an IKTaskSet, not an IK setup (<InverseKinematicsTool>): give it with --tasks "
                                   "(osimcal ik MODEL TRIAL --tasks TASKS.xml -o OUT.mot)") from None


def _add_ik(sub) -> None:
    p = _parser(sub, "ik", "inverse kinematics of a trial -> .mot (OpenSim IK format)",
                "osimcal ik --setup subject01_Setup_IK.xml      (or: osimcal ik MODEL.osim TRIAL.trc -o TRIAL_ik.mot)",
                description="Inverse kinematics of a trial, written as OpenSim's IK tool writes it. With --setup, the "
                            "setup's files, weights, tasks and time range are used, the motion goes to its "
                            "<output_motion_file> and, when <report_errors> is true (OpenSim's default), the marker errors "
                            "to <results_directory>/<name>_ik_marker_errors.sto, as OpenSim writes them; options given here win.")
    p.add_argument("model", nargs="?", help="OpenSim model (.osim); optional with --setup")
    p.add_argument("trial", nargs="?", help="marker trial (.trc or .c3d); optional with --setup")
    p.add_argument("-o", "--output", help="output .mot (degrees for rotational coordinates)")
    p.add_argument("--markers", help="OpenSim MarkerSet .xml to attach to the model")
    p.add_argument("--setup", help="OpenSim InverseKinematicsTool setup .xml (weights, tasks, time range, files)")
    p.add_argument("--tasks", metavar="TASKS.xml", help="OpenSim IKTaskSet .xml (marker weights, coordinate tasks), "
                                                        "in place of the setup's <IKTaskSet>")
    p.add_argument("--start", type=float, help="first time (s)")
    p.add_argument("--end", type=float, help="last time (s)")
    p.add_argument("--errors", help="write per-frame and per-marker errors to this .sto")
    p.add_argument("--weight", action="append", metavar="MARKER=W", help="weight of one marker (repeat); the others keep theirs (the --tasks or setup's IKTaskSet, else 1); W=0 leaves the marker out")
    p.add_argument("--rotate", help=ROTATE_HELP)
    p.add_argument("--keep-prefix", action="store_true", help=KEEP_PREFIX_HELP)
    p.add_argument("--accept-poor", action="store_true", help="exit 0 even when the result is flagged as not trustworthy")
    _add_overwrite(p)
    p.set_defaults(func=_cmd_ik)


def _health_exit(args, health) -> int:
    """0, or health.UNTRUSTWORTHY_EXIT when `health` (calibration.json's "health" dict) says the
    result is not trustworthy and --accept-poor was not given."""
    if not health or health.get("trustworthy", True):
        return 0
    if getattr(args, "accept_poor", False):
        print("osimcal: the result is NOT TRUSTWORTHY (accepted with --accept-poor)", file=sys.stderr)
        return 0
    from .health import UNTRUSTWORTHY_EXIT

    print(f"osimcal: the result is NOT TRUSTWORTHY (exit {UNTRUSTWORTHY_EXIT}; --accept-poor to exit 0)", file=sys.stderr)
    return UNTRUSTWORTHY_EXIT


def _verdict_lines(health, name: str | None = None) -> list[str]:
    """The lines that say why a result (`name`: which one) is not trustworthy ([] when it is, or has no verdict)."""
    if not health or health.get("trustworthy", True):
        return []
    reasons = health.get("problems") or ["(no reason given)"]
    return [f"NOT TRUSTWORTHY{f' ({name})' if name else ''}:"] + [f"  - {problem}" for problem in reasons]


def _calibration_setup(args):
    """(setup, default job?) of `osimcal calibrate`: the setup file, the shipped default job or the
    command line, then the command line's options on top."""
    import dataclasses
    from pathlib import Path

    from .calibration.setup import CalibrationSetup, read_setup

    default_job = args.setup is None and args.model is None
    if args.setup:
        setup = read_setup(args.setup)
    elif default_job:
        from .calibration.default_job import default_setup

        setup = default_setup()
    else:
        setup = CalibrationSetup(model_file=Path(args.model), trial_files=tuple(Path(t) for t in args.trials))
    overrides = {k: v for k, v in (("frames", args.frames), ("subset", args.subset), ("seed", args.seed),
                                    ("bootstrap", args.bootstrap)) if v is not None}
    if args.symmetric:
        overrides["symmetric"] = True
    if args.per_axis:
        overrides["per_axis"] = True
    if args.uncertain:
        overrides["uncertain"] = dict(_parse_uncertain(u) for u in args.uncertain)
    if args.marker_prior:
        table = dict(_parse_marker_prior(item) for item in args.marker_prior)
        overrides["marker_priors"] = tuple(setup.options.marker_priors) + (("cli", table, "--marker-prior"),)
    if args.anthropometry:
        overrides["anthropometry"] = args.anthropometry
    if args.sex:
        overrides["sex"] = args.sex
    setup = dataclasses.replace(
        setup,
        model_height=args.model_height if args.model_height is not None else setup.model_height,
        geometry=tuple(args.geometry) if args.geometry else setup.geometry,
        options=dataclasses.replace(setup.options, **overrides),
        marker_set_file=Path(args.markers) if args.markers else setup.marker_set_file,
        static_file=Path(args.static) if args.static else setup.static_file,
        static_time_range=_static_range(args.static_range) or setup.static_time_range,
        height=args.height if args.height is not None else setup.height,
        mass=args.mass if args.mass is not None else setup.mass,
        lab_axes=args.rotate or setup.lab_axes,
        filter_cutoff=args.filter if args.filter is not None else setup.filter_cutoff,
        results_directory=Path(args.output) if args.output else (setup.results_directory or Path("calibration_out")),
    )
    return setup, default_job


def _with_weights(setup, items):
    """`setup` with the --weight MARKER=W items on top: each named marker gets its weight, every other
    marker keeps its own (the setup's IKTaskSet, else 1). ConfigError for a marker the model lacks."""
    if not items:
        return setup
    import dataclasses

    from .model import load_model

    names = load_model(setup.model_file, markers=setup.marker_set_file).marker_names
    weights = _weights_over(setup.options.weights, names, items)
    return dataclasses.replace(setup, options=dataclasses.replace(setup.options, weights=weights))


def _static_range(values):
    """--static-range START END as a tuple (None when not given), not reversed."""
    from .validate import check_time_range

    if not values:
        return None
    check_time_range(*values, ("--static-range START", "END"))
    return tuple(values)


def _parse_marker_prior(item: str):
    """'MARKER=CLASS', 'MARKER=CLASS:SIGMA_M' or 'MARKER=SIGMA_M' -> (marker, spec); checked later
    against the model (osimcal.calibration.priors.check_prior_entry)."""
    name, sep, value = item.partition("=")
    if not sep or not name:
        raise OsimcalError(f"--marker-prior {item!r}: expected MARKER=CLASS[:SIGMA_M] or MARKER=SIGMA_M")
    try:
        return name, float(value)  # MARKER=SIGMA_M (any spelling of a number: 5e-3, 1E-2, +0.01)
    except ValueError:
        pass
    cls, _, sigma = value.partition(":")
    try:
        return name, {"class": cls} if not sigma else {"class": cls, "sigma_m": float(sigma)}
    except ValueError:
        raise OsimcalError(f"--marker-prior {item!r}: the sigma must be a number of metres") from None


def _cmd_calibrate(args) -> int:
    from pathlib import Path

    from .calibration.setup import check_setup, template
    from .output_folder import claim_output_folder

    if args.print_setup:
        print(template())
        return 0
    setup, default_job = _calibration_setup(args)
    check_setup(setup, source=args.setup)
    setup = _with_weights(setup, args.weight)
    outdir = Path(setup.results_directory)
    display = _display(args)
    if default_job:
        print(f"osimcal calibrate: no model given, running the default job: {setup.model_file.name} on "
              f"{len(setup.trial_files)} synthetic throws (the shipped sample), height {setup.height:.3f} m, "
              f"Z-up lab, {setup.filter_cutoff:g} Hz filter, {setup.options.bootstrap} bootstrap resamples")
    inputs = [setup.model_file, setup.marker_set_file, setup.static_file, *setup.trial_files, args.setup]
    try:
        with claim_output_folder(outdir, overwrite=args.overwrite, inputs=inputs) as staging:
            if args.cross:
                from .report.cross import run_cross

                written = run_cross(setup, staging, progress=display)
            else:
                from .calibration.run import run_setup

                result, written = run_setup(setup, staging, progress=display, claimed=True)
    finally:
        if display is not None:
            display.close()
    poor = _poor_verdicts(outdir)
    for name, health in poor.items():
        print("\n".join(_verdict_lines(health, name if args.cross else None)))
    if args.cross:
        print(f"cross-trial calibration of {len(setup.trial_files)} trials: {len(written)} files in {outdir.resolve()}")
    else:
        _print_calibration(result, written, outdir, default_job)
    status = _cmd_report(argparse.Namespace(outdir=outdir, compare=None, reference=_default_references(default_job),
                                            show_verdict=False))  # the verdict is printed above
    return status or _health_exit(args, next(iter(poor.values()), None))


def _poor_verdicts(outdir) -> dict:
    """{calibration folder name: health verdict} of the calibrations in `outdir` (itself and, after
    --cross, its sub-folders) that calibration.json says are not trustworthy."""
    import json

    summaries = sorted(outdir.glob("calibration.json")) + sorted(outdir.glob("*/calibration.json"))
    verdicts = {p.parent.name: json.loads(p.read_text()).get("health") for p in summaries}
    return {name: h for name, h in verdicts.items() if h and not h.get("trustworthy", True)}


def _default_references(default_job: bool) -> list:
    """The default job's report compares with the sample's true subject."""
    if not default_job:
        return []
    from .calibration.default_job import models_folder

    return [f"truth={models_folder() / 'sample' / 'truth_subject.osim'}"]


def _print_calibration(result, written, outdir, default_job: bool) -> None:
    from pathlib import Path

    from .calibration.report_text import print_result

    truth = None
    if default_job:
        from .calibration.default_job import truth_lengths

        truth = truth_lengths(result.generic)
    print_result(result, None, truth)
    print(f"outputs in {outdir.resolve()}:")
    meshes = [p for p in written if Path(p).parent.name == "Geometry"]
    for path in written:
        if path not in meshes:
            print(f"  {Path(path).name}")
    if meshes:
        print(f"  Geometry/ ({len(meshes)} meshes the calibrated model uses)")


def _parse_uncertain(item: str):
    name, _, axes = item.partition(":")
    return name, (axes or "xyz").lower()


def _add_calibrate(sub) -> None:
    p = _parser(sub, "calibrate", "calibrate segment lengths and marker placements (the paper's method)",
                "osimcal calibrate wholebody.osim trial.c3d --height 1.78 --mass 80 --rotate zup --bootstrap 20 -o out"
                "\n  osimcal calibrate      (no model: the default job, the shipped model on the shipped sample)",
                description="Calibrate a generic model's segment lengths and uncertain marker placements on motion "
                            "trials (Muller et al. 2015), run IK of every frame with the result, and write the calibrated "
                            ".osim, the IK motions and marker errors, calibration.json, setup_calibrate.xml (paths relative "
                            "to it: rerun with --setup) and the report into the output folder. The folder must be empty "
                            "or new, unless --overwrite replaces the previous run in it. See docs/setup.md for the setup "
                            "file's elements.")
    p.add_argument("model", nargs="?", help="generic OpenSim model (.osim); none: the shipped default job")
    p.add_argument("trials", nargs="*", help="motion trials (.trc or .c3d)")
    p.add_argument("--setup", help="osimcal calibration setup .xml (see --print-setup and docs/setup.md)")
    p.add_argument("--print-setup", action="store_true", help="print a commented setup template and exit")
    p.add_argument("--static", help="static trial (.trc or .c3d)")
    p.add_argument("--static-range", nargs=2, type=float, metavar=("START", "END"), help="time range of the static trial (s)")
    p.add_argument("--markers", help="OpenSim MarkerSet .xml to attach to the model")
    p.add_argument("--height", type=float, help="subject height (m): cross-checks the starting scale, conditions the length prior")
    p.add_argument("--model-height", type=float, metavar="M", help="the generic model's height (m), instead of measuring it")
    p.add_argument("--geometry", action="append", metavar="DIR", help="folder of the model's meshes, to measure its height (repeat)")
    p.add_argument("--marker-prior", action="append", metavar="MARKER=CLASS[:SIGMA_M]",
                   help="a marker's prior class (landmark, tracking, unclassified) and/or SD in m (repeat)")
    p.add_argument("--anthropometry", choices=["off", "weak", "full"], help="prior on segment lengths given the height (default weak)")
    p.add_argument("--sex", choices=["male", "female"], help="subject sex, for the length prior (default: both)")
    p.add_argument("--mass", type=float, help="subject mass (kg)")
    p.add_argument("--frames", type=int, help="frames per geometric stage (default 30)")
    p.add_argument("--subset", choices=["random", "even", "diverse"], help="frame choice (default random)")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--bootstrap", type=int, help="bootstrap resamples for the uncertainty (default 0)")
    p.add_argument("--symmetric", action="store_true", help="left and right segments share a factor")
    p.add_argument("--per-axis", action="store_true", help="one factor per body axis instead of one per segment")
    p.add_argument("--uncertain", action="append", metavar="MARKER[:AXES]", help="an uncertain marker and its free axes (repeat)")
    p.add_argument("--weight", action="append", metavar="MARKER=W",
                   help="weight of one marker in the IK and the geometric stage (repeat); the others keep theirs "
                        "(the setup's IKTaskSet, else 1); W=0 leaves the marker out")
    p.add_argument("--rotate", help=ROTATE_HELP)
    p.add_argument("--filter", type=float, metavar="HZ", help="low-pass the markers (4th-order zero-lag Butterworth)")
    p.add_argument("-o", "--output", help="output folder (default: the setup's results_directory, else calibration_out)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the previous run in a non-empty output folder (as a whole, once the new run has finished)")
    p.add_argument("--cross", action="store_true",
                   help="calibrate on each trial in turn (OUTDIR/<trial>/), reconstruct every other trial with each "
                        "calibrated model (OUTDIR/<trial>/cross/), then report")
    p.add_argument("--accept-poor", action="store_true", help="exit 0 even when the result is flagged as not trustworthy")
    p.set_defaults(func=_cmd_calibrate)


def _cmd_convert(args) -> int:
    """Dispatch `osimcal convert` on the input suffix: motion capture -> .trc, models -> models."""
    from pathlib import Path

    from .output_folder import check_new_files

    suffix = Path(args.input).suffix.lower()
    check_new_files([args.output], overwrite=args.overwrite, inputs=[args.input, args.motion, args.markers, args.marker_set])
    if suffix in (".c3d", ".trc"):
        from .mocap.convert import convert_trial

        done = convert_trial(args.input, args.output, rotate=args.rotate, filter_hz=args.filter, fill_gaps=args.fill_gaps,
                             mapping=args.mapping, keep_unlabelled=args.keep_unlabelled, strip_prefix=not args.keep_prefix)
        extra = f", {done.filter_hz:g} Hz low-pass" if done.filter_hz else ""
        extra += f", {done.gaps_filled} gap samples filled" if done.gaps_filled else ""
        extra += f", {len(done.dropped)} unlabelled points left out (--keep-unlabelled keeps them)" if done.dropped else ""
        print(f"wrote {done.output}: {done.n_frames} frames, {done.n_markers} markers{extra}")
        return 0
    if suffix == ".osim":
        from .mesh.export import convert_model, export_scene

        out_suffix = Path(args.output).suffix.lower()
        if out_suffix in (".glb", ".gltf"):
            path = export_scene(args.input, args.output, motion=args.motion, frame=args.frame, trial=args.markers,
                                marker_set=args.marker_set, geometry=args.geometry, allow_missing=args.allow_missing_meshes,
                                rotate=args.rotate)
            what = "an animation of " + Path(args.motion).name if args.motion and args.frame is None else "a posed scene"
            print(f"wrote {path or args.output}: {what}")
            return 0
        if out_suffix == ".osim":
            path = convert_model(args.input, args.output, bake=args.bake_meshes, geometry=args.geometry,
                                 allow_missing=args.allow_missing_meshes)
            print(f"wrote {path or args.output}" + (f" (meshes baked into {Path(args.output).parent / 'Geometry'})" if args.bake_meshes else ""))
            return 0
        raise OsimcalError(f"{args.output}: a model converts to .glb/.gltf (scene) or .osim (4.x format), not '{out_suffix}'")
    raise OsimcalError(f"{args.input}: cannot convert files of type '{suffix}'")


def _add_convert(sub) -> None:
    p = _parser(sub, "convert", "convert a trial (.c3d/.trc -> .trc) or a model (.osim -> .glb/.gltf scene, 3.x .osim -> 4.x .osim)",
                "osimcal convert trial.c3d -o trial.trc --rotate zup --filter 6")
    p.add_argument("input", help="input file (.c3d, .trc or .osim)")
    p.add_argument("-o", "--output", required=True, help="output file (.trc; for a model .glb/.gltf or .osim)")
    p.add_argument("--rotate", default=None, help=ROTATE_HELP)
    p.add_argument("--filter", type=float, default=None, metavar="HZ",
                   help="zero-lag 4th-order Butterworth low-pass cut-off (Hz)")
    p.add_argument("--fill-gaps", type=int, default=0, metavar="FRAMES",
                   help="fill gaps up to this many frames by cubic interpolation")
    p.add_argument("--mapping", default=None, help="TOML file mapping lab labels to model marker names")
    p.add_argument("--keep-unlabelled", action="store_true",
                   help="keep a .c3d's unlabelled points (Vicon's *49, ...), left out by default")
    p.add_argument("--keep-prefix", action="store_true", help=KEEP_PREFIX_HELP)
    m = p.add_argument_group("models (.osim input)")
    m.add_argument("--motion", default=None, help="(.glb) coordinates (.mot/.sto) to pose the model; without --frame, an animation")
    m.add_argument("--frame", type=int, default=None, metavar="K", help="(.glb) row K (0-based) of --motion, or frame K of --markers")
    m.add_argument("--markers", default=None, metavar="TRIAL", help="(.glb) show a trial's markers (.trc/.c3d; --rotate applies)")
    m.add_argument("--marker-set", default=None, metavar="XML", help="(.glb) OpenSim MarkerSet .xml to attach to the model")
    m.add_argument("--geometry", action="append", default=[], metavar="DIR",
                   help="extra folder to search for mesh files (repeatable; after the model's folder and its Geometry/)")
    m.add_argument("--allow-missing-meshes", action="store_true", help="warn about mesh files not found and leave them out, instead of failing")
    m.add_argument("--bake-meshes", choices=("vtp", "stl", "obj"), default=None,
                   help="(.osim) write meshes scaled by their scale_factors into Geometry/ beside the output (scale_factors become 1 1 1)")
    _add_overwrite(p)
    p.set_defaults(func=_cmd_convert)


def _cmd_scale(args) -> int:
    """`osimcal scale`: uniform (--height) or OpenSim ScaleTool setup (--setup) scaling."""
    from pathlib import Path

    from .model import load_model
    from .model.write import write_model
    from .output_folder import check_new_files
    from .scaling import run_scale_setup, uniform_scale
    from .scaling.rules import check_mass
    from .scaling.tool import output_files
    from .scaling.uniform import check_height, measure_height

    if args.setup:
        if args.height is not None or args.model_height is not None or args.geometry:
            raise OsimcalError("scale --setup scales by the setup's measurements and manual scales: drop --height / "
                               "--model-height / --geometry (they are for uniform scaling)")
        setup = _scale_setup(args)
        check_new_files(output_files(setup, args.output), overwrite=args.overwrite, inputs=setup.input_files)
        run = run_scale_setup(setup, output_dir=args.output, set_defaults=args.set_defaults)
        print(run.summary())
        return 0
    if not args.model or args.height is None or not args.output:
        raise OsimcalError("scale needs MODEL --height H -o SCALED.osim, or --setup Setup_Scale.xml")
    check_new_files([args.output], overwrite=args.overwrite, inputs=[args.model, args.markers])
    check_height(args.height)
    if args.model_height is not None:
        check_height(args.model_height, "model height")
    check_mass(args.mass)
    model = load_model(args.model, markers=args.markers)
    measured, what = (args.model_height, "") if args.model_height is not None else \
        measure_height(model, search_paths=args.geometry or (), subject_height=args.height)
    reference = args.model_height if args.model_height is not None else measured
    scaled = uniform_scale(model, args.height, args.mass, model_height_m=reference)
    path = write_model(scaled, args.output, inputs=[p for p in (args.markers,) if p])
    print(f"model height {reference:.4f} m ({'given' if args.model_height is not None else 'from ' + what}); "
          f"subject {args.height:.4f} m; factor {args.height / reference:.6f} on {len(model.bodies)} bodies"
          + (f"; mass {args.mass:g} kg" if args.mass is not None else ""))
    print(f"wrote {Path(path)}")
    return 0


def _scale_setup(args):
    """The ScaleTool setup of --setup, with MODEL and --markers, when given, in place of its
    GenericModelMaker's <model_file> and <marker_set_file> (as ik's do with an IK setup; a
    Pose2Sim setup leaves them Unassigned)."""
    import dataclasses
    from pathlib import Path

    from .scaling.setup import read_scale_setup

    setup = read_scale_setup(args.setup)
    given = {"model_file": args.model, "marker_set_file": args.markers}
    for path in filter(None, given.values()):
        if not Path(path).is_file():
            raise FileNotFoundError(2, "No such file", path)
    return dataclasses.replace(setup, **{tag: Path(p) for tag, p in given.items() if p})


def _add_scale(sub) -> None:
    p = _parser(sub, "scale", "scale a model as OpenSim's ScaleTool does (uniform by height, or a Scale setup)",
                "osimcal scale gait2392_simbody.osim --markers gait2392_Scale_MarkerSet.xml --height 1.80 --mass 75 -o scaled.osim   "
                "(or: osimcal scale --setup Setup_Scale.xml)")
    p.add_argument("model", nargs="?", help="OpenSim model (.osim) to scale; with --setup, in place of the setup's "
                                            "<model_file> (needed when that is Unassigned, as in Pose2Sim's setups)")
    p.add_argument("--height", type=float, help="subject height (m): factor = height / model height")
    p.add_argument("--mass", type=float, help="subject mass (kg): body masses and inertias scaled to it")
    p.add_argument("-o", "--output", help="scaled .osim (uniform), or output folder for --setup (default: beside the setup)")
    p.add_argument("--markers", help="OpenSim MarkerSet .xml to attach to the model (with --setup: in place of its <marker_set_file>)")
    p.add_argument("--model-height", type=float, help="the model's height (m) instead of measuring it")
    p.add_argument("--geometry", action="append", metavar="DIR", help="mesh folder for measuring the model height (repeat)")
    p.add_argument("--setup", help="OpenSim ScaleTool setup .xml: measurements, manual scales, marker placement")
    p.add_argument("--set-defaults", action="store_true", help="write the static pose as the placed model's default coordinates")
    _add_overwrite(p)
    p.set_defaults(func=_cmd_scale)


def _cmd_report(args) -> int:
    """`osimcal report OUTDIR`: the report of the calibrations in OUTDIR, from its files (OsimcalError,
    exit 2, writing nothing, when there is none); exit 3 when one of them is not trustworthy, unless
    --accept-poor."""
    from pathlib import Path

    from .report import write_report

    report = write_report(args.outdir, compare=args.compare, references=_parse_references(args.reference),
                          recorded=not getattr(args, "fresh", False))
    if report.reused:
        print(f"report: as the previous report of {args.outdir} (report_inputs.json; --fresh: without): {', '.join(report.reused)}")
    if report.verdict and not report.verdict["trustworthy"] and getattr(args, "show_verdict", True):
        print("report: NOT TRUSTWORTHY:\n" + "\n".join(f"  - {line}" for line in report.verdict["lines"]), file=sys.stderr)
    for problem in report.problems:
        print(f"report: {problem}", file=sys.stderr)
    print(f"report: {Path(args.outdir).resolve() / 'report.html'} (and report.md, report_*.csv, report_*.png)")
    return _health_exit(args, report.verdict) if getattr(args, "show_verdict", True) else 0  # calibrate: its own exit


def _parse_references(items) -> dict:
    """{label: path} from --reference LABEL=MODEL.osim items (a bare path is labelled by its stem);
    ConfigError for a label given twice."""
    from pathlib import Path

    from .errors import ConfigError

    out = {}
    for item in items or ():
        label, sep, path = item.partition("=")
        if not sep:
            label, path = Path(item).stem, item
        if label in out:
            raise ConfigError(f"--reference {item!r}: the label '{label}' is already {out[label]}; give each model "
                              "its own label (--reference LABEL=MODEL.osim)")
        out[label] = Path(path)
    return out


def _add_report(sub) -> None:
    p = _parser(sub, "report", "write report.html/.md, CSV tables and plots of the calibrations in an output folder",
                "osimcal report out --reference opensim=subject01_scaled.osim --compare opensim_lengths.csv")
    p.add_argument("outdir", help="output folder of 'osimcal calibrate' (with or without --cross)")
    p.add_argument("--compare", metavar="CSV", help="reference lengths of a second method for epsilon_n: rows name,length "
                                                    "in m (mm when the header says so, e.g. 'name,length_mm'; 1 mm to 3 m), "
                                                    "or another run's report_lengths.csv (its calibrated column, or mean_mm "
                                                    "over several calibrations)")
    p.add_argument("--reference", action="append", metavar="[LABEL=]MODEL.osim",
                   help="a model to compare lengths with, side by side (OpenSim's scaled model, a true subject; repeat)")
    p.add_argument("--fresh", action="store_true",
                   help="leave out the reference models and comparison of the folder's previous report (report_inputs.json), "
                        "which a report run without --reference / --compare reuses")
    p.add_argument("--accept-poor", action="store_true",
                   help="exit 0 even when a calibration in the folder is flagged as not trustworthy (else exit 3)")
    p.set_defaults(func=_cmd_report)


_COMMANDS = {"info": _add_info, "fk": _add_fk, "ik": _add_ik, "calibrate": _add_calibrate, "convert": _add_convert,
             "scale": _add_scale, "report": _add_report}

_EPILOG = """commands, with an example each (osimcal COMMAND --help for the options):
  osimcal calibrate                                   the default job: the shipped model on the shipped sample
  osimcal calibrate MODEL.osim TRIAL.c3d --height 1.78 --mass 80 --rotate zup -o out
  osimcal ik --setup subject01_Setup_IK.xml           IK as OpenSim's tool runs a setup
  osimcal scale --setup subject01_Setup_Scale.xml     OpenSim's ScaleTool setups
  osimcal report out                                  report.html of an output folder
  osimcal convert TRIAL.c3d -o TRIAL.trc --rotate zup
  osimcal fk MODEL.osim MOTION.mot -o MARKERS.trc
  osimcal info MODEL.osim --json

exit status: 0 done, 2 bad input, 3 ran but the result is not trustworthy (--accept-poor: 0)"""


def _requested_command(argv) -> str | None:
    """The sub-command `argv` runs, when nothing before it but -q (no top-level --help or
    --version, which list every command) comes first; else None."""
    for arg in argv:
        if arg not in ("-q", "--quiet"):
            return arg if arg in _COMMANDS else None
    return None


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The command-line parser; given the arguments it will parse, with only the options of
    the sub-command they run (argparse builds every option's formatter: a tenth of a short IK's
    start-up for all commands)."""
    command = None if argv is None else _requested_command(argv)
    parser = argparse.ArgumentParser(
        prog="osimcal", formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_EPILOG,
        description="Fit a generic OpenSim model to one subject: scaling, calibration of segment lengths and marker "
                    "placements (Muller et al. 2015), inverse kinematics, and OpenSim-compatible outputs.")
    parser.add_argument("--version", action="version", version=f"osimcal {__version__}")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress display (also: osimcal COMMAND -q)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_CommandParser)
    for name, add in _COMMANDS.items():
        if command in (None, name):
            add(sub)
    return parser


def _run(args) -> int:
    try:
        return int(args.func(args) or 0)
    except OsimcalError as exc:
        print(f"osimcal: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except FileNotFoundError as exc:
        print(f"osimcal: error: {exc.filename}: no such file", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # unreadable input, a name too long, a full disk ...
        if exc.filename is None or isinstance(exc, BrokenPipeError):
            raise
        print(f"osimcal: error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _joined_rotation(argv) -> list:
    """`--rotate -1,0,...` as `--rotate=-1,0,...`: argparse takes a value that starts with '-' for an option."""
    argv = list(argv)
    for i in range(len(argv) - 1, 0, -1):
        if argv[i - 1] == "--rotate" and re.match(r"-[\d.]", argv[i]):
            argv[i - 1:i + 1] = [f"--rotate={argv[i]}"]
    return argv


def main(argv=None) -> int:
    argv = _joined_rotation(sys.argv[1:] if argv is None else argv)
    args = build_parser(argv).parse_args(argv)
    warnings.showwarning = _show_warning
    from .janitor import cleanup_on_death

    try:
        with cleanup_on_death():  # temporary files go even if the run is killed
            status = _run(args)
        sys.stdout.flush()
    except KeyboardInterrupt:  # Ctrl-C: the staging folder and temporary files are gone by now
        print("osimcal: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader went away (osimcal info --json | head): stop quietly, as a filter does
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    return status


if __name__ == "__main__":
    sys.exit(main())
