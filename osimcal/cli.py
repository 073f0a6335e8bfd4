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


_COMMANDS = [_add_info, _add_convert]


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
