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


def _cmd_convert(args) -> int:
    """Dispatch `osimcal convert` on the input suffix: motion capture -> .trc, models -> models."""
    from pathlib import Path

    suffix = Path(args.input).suffix.lower()
    if suffix in (".c3d", ".trc"):
        from .mocap.convert import convert_trial

        convert_trial(
            args.input,
            args.output,
            rotate=args.rotate,
            filter_hz=args.filter,
            fill_gaps=args.fill_gaps,
            mapping=args.mapping,
        )
        return 0
    raise OsimcalError(f"{args.input}: cannot convert files of type '{suffix}'")


def _add_convert(sub) -> None:
    p = sub.add_parser("convert", help="convert a trial (.c3d/.trc -> .trc)")
    p.add_argument("input", help="input file (.c3d or .trc)")
    p.add_argument("-o", "--output", required=True, help="output file (.trc)")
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
    p.set_defaults(func=_cmd_convert)


_COMMANDS = [_add_info, _add_ik, _add_convert]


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
