"""The `osimcal` command line: thin wrappers that parse options, call one library function, and
write outputs. Exit status 0 means the outputs were written; 2 means bad input (the message names
the file and what is wrong)."""

from __future__ import annotations

import argparse
import sys
import warnings

from .errors import OsimcalError, OsimcalWarning

__all__ = ["main"]


def _show_warning(message, category, filename, lineno, file=None, line=None):
    stream = file or sys.stderr
    if issubclass(category, OsimcalWarning):
        print(f"warning: {message}", file=stream)
    else:
        print(warnings.formatwarning(message, category, filename, lineno, line), end="", file=stream)


def _cmd_info(args) -> int:
    import json

    from .model import load_model
    from .model.summary import format_summary, model_summary

    summary = model_summary(load_model(args.model, markers=args.markers))
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def _add_info(sub) -> None:
    p = sub.add_parser("info", help="show a model's bodies, joints, coordinates and markers")
    p.add_argument("model", help="OpenSim model (.osim, 4.x or 3.x)")
    p.add_argument("--markers", default=None, help="OpenSim MarkerSet .xml to attach")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_info)


def _progress(args, label: str):
    """A one-line progress display on stderr (None when quiet or not a terminal)."""
    if getattr(args, "quiet", False) or not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        end = "\n" if done >= total else ""
        print(f"\r{label}: {done}/{total} frames", end=end, file=sys.stderr, flush=True)

    return show


def _parse_weights(items) -> dict | None:
    if not items:
        return None
    weights = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            weights[name] = float(value) if sep else 1.0
        except ValueError:
            raise OsimcalError(f"--weight {item!r}: expected NAME=WEIGHT with a number") from None
    return weights


def _cmd_fk(args) -> int:
    from .kinematics.motion import coordinates_from_motion
    from .mocap import MarkerTrajectories, read_motion, write_trc
    from .model import load_model

    model = load_model(args.model, markers=args.markers)
    if not model.markers:
        raise OsimcalError(f"{args.model}: the model has no markers (attach a marker set with --markers)")
    table = read_motion(args.motion)
    q = coordinates_from_motion(model, table)
    x = model.marker_positions(q)
    rate = (table.n_rows - 1) / float(table.times[-1] - table.times[0]) if table.n_rows > 1 else 0.0
    trajectories = MarkerTrajectories(table.times, tuple(model.marker_names), x, rate, str(args.motion), {"units": "m"})
    from .atomic import refuse_overwrite_input

    refuse_overwrite_input(args.output, [args.model, args.motion, args.markers])
    write_trc(args.output, trajectories, units="mm")
    print(f"wrote {args.output}: {len(model.markers)} markers, {table.n_rows} frames")
    return 0


def _add_fk(sub) -> None:
    p = sub.add_parser("fk", help="marker trajectories of a motion (.mot/.sto) -> .trc (mm)")
    p.add_argument("model", help="OpenSim model (.osim)")
    p.add_argument("motion", help="coordinates (.mot/.sto; degrees or radians as its header says)")
    p.add_argument("--markers", help="OpenSim MarkerSet .xml to attach")
    p.add_argument("-o", "--output", required=True, help="output .trc")
    p.set_defaults(func=_cmd_fk)


def _cmd_ik(args) -> int:
    from pathlib import Path

    from .ik import inverse_kinematics, read_ik_setup, write_ik_outputs
    from .ik.setup import setup_file
    from .model import load_model

    setup = read_ik_setup(args.setup) if args.setup else None
    model_path = args.model or (setup_file(setup, "model_file") if setup else None)
    trial_path = args.trial or (setup_file(setup, "marker_file") if setup else None)
    output = args.output or (setup.output_motion_file if setup else None)
    if model_path is None or trial_path is None or output is None:
        raise OsimcalError("ik needs a model, a trial and an output (-o), on the command line or in --setup")
    start, end = args.start, args.end
    if setup and setup.time_range and start is None and end is None:
        start, end = setup.time_range
    weights = _parse_weights(args.weight)
    if weights is None and setup is not None and setup.tasks.marker_weights:
        weights = setup.tasks.marker_weights
    tasks = setup.tasks.coordinate_tasks if setup else ()
    coordinate_file = setup_file(setup, "coordinate_file") if setup else None
    model = load_model(model_path, markers=args.markers)
    result = inverse_kinematics(model, trial_path, weights, start=start, end=end, coordinate_tasks=tasks,
                                coordinate_file=coordinate_file, rotate=args.rotate, progress=_progress(args, "IK"))
    inputs = [p for p in (model_path, trial_path, args.markers, args.setup) if p]
    written = write_ik_outputs(model, result, output, args.errors, inputs=inputs)
    print(result.summary())
    for path in written:
        print(f"wrote {Path(path)}")
    return 0


def _add_ik(sub) -> None:
    p = sub.add_parser("ik", help="inverse kinematics of a trial -> .mot (OpenSim IK format)")
    p.add_argument("model", nargs="?", help="OpenSim model (.osim); optional with --setup")
    p.add_argument("trial", nargs="?", help="marker trial (.trc or .c3d); optional with --setup")
    p.add_argument("-o", "--output", help="output .mot (degrees for rotational coordinates)")
    p.add_argument("--markers", help="OpenSim MarkerSet .xml to attach to the model")
    p.add_argument("--setup", help="OpenSim InverseKinematicsTool setup .xml (weights, tasks, time range, files)")
    p.add_argument("--start", type=float, help="first time (s)")
    p.add_argument("--end", type=float, help="last time (s)")
    p.add_argument("--errors", help="write per-frame and per-marker errors to this .sto")
    p.add_argument("--weight", action="append", metavar="MARKER=W", help="marker weight (repeat); only these markers are tracked")
    p.add_argument("--rotate", help="lab axes to OpenSim's: 'zup', 'none' or 9 numbers (see convert)")
    p.set_defaults(func=_cmd_ik)


def _cmd_calibrate(args) -> int:
    import dataclasses
    from pathlib import Path

    from .calibration.setup import CalibrationSetup, read_setup, template

    if args.print_setup:
        print(template())
        return 0
    default_job = args.setup is None and args.model is None
    if args.setup:
        setup = read_setup(args.setup)
    elif default_job:
        from .calibration.default_job import default_setup

        setup = default_setup()
        print(f"osimcal calibrate: no model given, running the default job: {setup.model_file.name} on "
              f"{len(setup.trial_files)} synthetic throws (models/sample), height {setup.height:.3f} m, Z-up lab, "
              f"{setup.filter_cutoff:g} Hz filter")
    else:
        setup = CalibrationSetup(model_file=Path(args.model), trial_files=tuple(Path(t) for t in args.trials))
    options = setup.options
    overrides = {k: v for k, v in (("frames", args.frames), ("subset", args.subset), ("seed", args.seed),
                                    ("bootstrap", args.bootstrap)) if v is not None}
    if args.symmetric:
        overrides["symmetric"] = True
    if args.per_axis:
        overrides["per_axis"] = True
    if args.uncertain:
        overrides["uncertain"] = dict(_parse_uncertain(u) for u in args.uncertain)
    if args.weight:
        overrides["weights"] = _parse_weights(args.weight)
    setup = dataclasses.replace(
        setup,
        options=dataclasses.replace(options, **overrides),
        marker_set_file=Path(args.markers) if args.markers else setup.marker_set_file,
        static_file=Path(args.static) if args.static else setup.static_file,
        static_time_range=tuple(args.static_range) if args.static_range else setup.static_time_range,
        height=args.height if args.height is not None else setup.height,
        mass=args.mass if args.mass is not None else setup.mass,
        lab_axes=args.rotate or setup.lab_axes,
        filter_cutoff=args.filter if args.filter is not None else setup.filter_cutoff,
        results_directory=Path(args.output) if args.output else setup.results_directory,
    )
    from .calibration.report_text import print_result
    from .calibration.run import run_setup

    say = None if args.quiet else (lambda message: print(message, file=sys.stderr, flush=True))
    if args.cross:
        from .report.cross import run_cross

        outdir = Path(setup.results_directory or "calibration_out")
        written = run_cross(setup, outdir, progress=say)
        print(f"cross-trial calibration of {len(setup.trial_files)} trials: {len(written)} files in {outdir.resolve()}")
        return _cmd_report(argparse.Namespace(outdir=outdir, compare=None))
    result, written = run_setup(setup, progress=say)
    truth = None
    if default_job:
        from .calibration.default_job import truth_lengths

        truth = truth_lengths(result.generic)
    print_result(result, setup, truth)
    print(f"outputs in {Path(setup.results_directory or 'calibration_out').resolve()}:")
    meshes = [p for p in written if Path(p).parent.name == "Geometry"]
    for path in written:
        if path not in meshes:
            print(f"  {Path(path).name}")
    if meshes:
        print(f"  Geometry/ ({len(meshes)} meshes the calibrated model uses)")
    _cmd_report(argparse.Namespace(outdir=Path(setup.results_directory or "calibration_out"), compare=None))
    return 0


def _parse_uncertain(item: str):
    name, _, axes = item.partition(":")
    return name, (axes or "xyz").lower()


def _add_calibrate(sub) -> None:
    p = sub.add_parser("calibrate", help="calibrate segment lengths and marker placements (the paper's method)")
    p.add_argument("model", nargs="?", help="generic OpenSim model (.osim); none: the shipped default job")
    p.add_argument("trials", nargs="*", help="motion trials (.trc or .c3d)")
    p.add_argument("--setup", help="osimcal calibration setup .xml (see --print-setup)")
    p.add_argument("--print-setup", action="store_true", help="print a commented setup template and exit")
    p.add_argument("--static", help="static trial (.trc or .c3d)")
    p.add_argument("--static-range", nargs=2, type=float, metavar=("START", "END"), help="time range of the static trial (s)")
    p.add_argument("--markers", help="OpenSim MarkerSet .xml to attach to the model")
    p.add_argument("--height", type=float, help="subject height (m): the initial uniform scale")
    p.add_argument("--mass", type=float, help="subject mass (kg)")
    p.add_argument("--frames", type=int, help="frames per geometric stage (default 30)")
    p.add_argument("--subset", choices=["random", "even", "diverse"], help="frame choice (default random)")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--bootstrap", type=int, help="bootstrap resamples for the uncertainty (default 0)")
    p.add_argument("--symmetric", action="store_true", help="left and right segments share a factor")
    p.add_argument("--per-axis", action="store_true", help="one factor per body axis instead of one per segment")
    p.add_argument("--uncertain", action="append", metavar="MARKER[:AXES]", help="an uncertain marker and its free axes (repeat)")
    p.add_argument("--weight", action="append", metavar="MARKER=W", help="marker weight (repeat)")
    p.add_argument("--rotate", help="lab axes to OpenSim's: 'zup', 'none' or 9 numbers")
    p.add_argument("--filter", type=float, metavar="HZ", help="low-pass the markers (4th-order zero-lag Butterworth)")
    p.add_argument("-o", "--output", help="output folder")
    p.add_argument("--cross", action="store_true",
                   help="calibrate on each trial in turn (OUTDIR/<trial>/), reconstruct every other trial with each "
                        "calibrated model (OUTDIR/<trial>/cross/), then report")
    p.set_defaults(func=_cmd_calibrate)


def _cmd_convert(args) -> int:
    """Dispatch `osimcal convert` on the input suffix: motion capture -> .trc, models -> models."""
    from pathlib import Path

    suffix = Path(args.input).suffix.lower()
    if suffix in (".c3d", ".trc"):
        from .mocap.convert import convert_trial

        done = convert_trial(
            args.input,
            args.output,
            rotate=args.rotate,
            filter_hz=args.filter,
            fill_gaps=args.fill_gaps,
            mapping=args.mapping,
        )
        extra = f", {done.filter_hz:g} Hz low-pass" if done.filter_hz else ""
        print(f"wrote {done.output}: {done.n_frames} frames, {done.n_markers} markers{extra}"
              + (f", {done.gaps_filled} gap samples filled" if done.gaps_filled else ""))
        return 0
    if suffix == ".osim":
        from .mesh.export import convert_model, export_scene

        out_suffix = Path(args.output).suffix.lower()
        if out_suffix in (".glb", ".gltf"):
            export_scene(args.input, args.output, motion=args.motion, frame=args.frame, trial=args.markers,
                         marker_set=args.marker_set, geometry=args.geometry, allow_missing=args.allow_missing_meshes,
                         rotate=args.rotate)
            return 0
        if out_suffix == ".osim":
            convert_model(args.input, args.output, bake=args.bake_meshes, geometry=args.geometry,
                          allow_missing=args.allow_missing_meshes)
            return 0
        raise OsimcalError(f"{args.output}: a model converts to .glb/.gltf (scene) or .osim (4.x format), not '{out_suffix}'")
    raise OsimcalError(f"{args.input}: cannot convert files of type '{suffix}'")


def _add_convert(sub) -> None:
    p = sub.add_parser("convert", help="convert a trial (.c3d/.trc -> .trc) or a model (.osim -> .glb/.gltf scene, 3.x .osim -> 4.x .osim)")
    p.add_argument("input", help="input file (.c3d, .trc or .osim)")
    p.add_argument("-o", "--output", required=True, help="output file (.trc; for a model .glb/.gltf or .osim)")
    p.add_argument(
        "--rotate",
        default=None,
        help="lab axes to OpenSim's Y-up frame: 'zup' ((x,y,z)->(x,z,-y)), 'none', "
        "or nine comma-separated numbers of a row-major rotation matrix",
    )
    p.add_argument("--filter", type=float, default=None, metavar="HZ",
                   help="zero-lag 4th-order Butterworth low-pass cut-off (Hz)")
    p.add_argument("--fill-gaps", type=int, default=0, metavar="FRAMES",
                   help="fill gaps up to this many frames by cubic interpolation")
    p.add_argument("--mapping", default=None, help="TOML file mapping lab labels to model marker names")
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
    p.set_defaults(func=_cmd_convert)


def _cmd_scale(args) -> int:
    """`osimcal scale`: uniform (--height) or OpenSim ScaleTool setup (--setup) scaling."""
    from pathlib import Path

    from .model import load_model
    from .model.write import write_model
    from .scaling import run_scale_setup, uniform_scale
    from .scaling.rules import check_mass
    from .scaling.uniform import check_height, measure_height

    if args.setup:
        if args.model or args.height is not None:
            raise OsimcalError("scale --setup takes the model and subject from the setup file: drop MODEL / --height")
        run = run_scale_setup(args.setup, output_dir=args.output, set_defaults=args.set_defaults)
        print(run.summary())
        return 0
    if not args.model or args.height is None or not args.output:
        raise OsimcalError("scale needs MODEL --height H -o SCALED.osim, or --setup Setup_Scale.xml")
    check_height(args.height)
    check_mass(args.mass)
    model = load_model(args.model, markers=args.markers)
    measured, what = measure_height(model, search_paths=args.geometry or ()) if args.model_height is None else (args.model_height, "")
    reference = args.model_height if args.model_height is not None else measured
    scaled = uniform_scale(model, args.height, args.mass, model_height_m=reference)
    path = write_model(scaled, args.output, inputs=[p for p in (args.markers,) if p])
    print(f"model height {reference:.4f} m ({'given' if args.model_height is not None else 'from ' + what}); "
          f"subject {args.height:.4f} m; factor {args.height / reference:.6f} on {len(model.bodies)} bodies"
          + (f"; mass {args.mass:g} kg" if args.mass is not None else ""))
    print(f"wrote {Path(path)}")
    return 0


def _add_scale(sub) -> None:
    p = sub.add_parser("scale", help="scale a model as OpenSim's ScaleTool does (uniform by height, or a Scale setup)")
    p.add_argument("model", nargs="?", help="OpenSim model (.osim) to scale uniformly (not with --setup)")
    p.add_argument("--height", type=float, help="subject height (m): factor = height / model height")
    p.add_argument("--mass", type=float, help="subject mass (kg): body masses and inertias scaled to it")
    p.add_argument("-o", "--output", help="scaled .osim (uniform), or output folder for --setup (default: beside the setup)")
    p.add_argument("--markers", help="OpenSim MarkerSet .xml to attach to the model (uniform)")
    p.add_argument("--model-height", type=float, help="the model's height (m) instead of measuring it")
    p.add_argument("--geometry", action="append", metavar="DIR", help="mesh folder for measuring the model height (repeat)")
    p.add_argument("--setup", help="OpenSim ScaleTool setup .xml: measurements, manual scales, marker placement")
    p.add_argument("--set-defaults", action="store_true", help="write the static pose as the placed model's default coordinates")
    p.set_defaults(func=_cmd_scale)


def _cmd_report(args) -> int:
    """`osimcal report OUTDIR`: the report of the calibrations in OUTDIR, from its files; 2 when there is none."""
    from pathlib import Path

    from .report import write_report

    report = write_report(args.outdir, compare=args.compare)
    for problem in report.problems:
        print(f"report: {problem}", file=sys.stderr)
    print(f"report: {Path(args.outdir).resolve() / 'report.html'} (and report.md, report_*.csv, report_*.png)")
    if report.empty:
        print(f"osimcal: error: {args.outdir}: no calibration results to report (the report says so)", file=sys.stderr)
        return 2
    return 0


def _add_report(sub) -> None:
    p = sub.add_parser("report", help="write report.md/.html, CSV tables and plots of the calibrations in an output folder")
    p.add_argument("outdir", help="output folder of 'osimcal calibrate' (with or without --cross)")
    p.add_argument("--compare", metavar="CSV", help="reference lengths of a second method (rows name,length in m; "
                                                    "mm when the header says so) for epsilon_n")
    p.set_defaults(func=_cmd_report)


_COMMANDS = [_add_info, _add_fk, _add_ik, _add_calibrate, _add_convert, _add_scale, _add_report]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="osimcal", description=__doc__.split("\n")[0])
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    warnings.showwarning = _show_warning
    try:
        return int(args.func(args) or 0)
    except OsimcalError as exc:
        print(f"osimcal: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"osimcal: error: {exc.filename}: no such file", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
