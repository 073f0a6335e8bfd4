"""The inputs a report was given beyond the folder's own files (reference models, a comparison
CSV), recorded in the folder as report_inputs.json with paths relative to it, so that
`osimcal report OUTDIR` run again gives the same report (the default job's truth column too)."""

from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["INPUTS_FILE", "recorded_inputs", "inputs_text"]

INPUTS_FILE = "report_inputs.json"


def _relative(path, outdir: Path) -> str:
    """`path` relative to `outdir`, with '/' (absolute only when there is no relative path: another drive)."""
    try:
        return Path(os.path.relpath(Path(path).resolve(), outdir.resolve())).as_posix()
    except ValueError:
        return Path(path).resolve().as_posix()


def _within(outdir, recorded: str) -> Path:
    """A recorded path, relative to `outdir`, as a path from here ('..' folded)."""
    return Path(os.path.normpath(Path(outdir) / recorded))


def inputs_text(outdir: Path, references: dict, compare) -> str:
    """report_inputs.json's text: {"references": {label: path}, "compare": path or null}."""
    record = {"references": {label: _relative(p, outdir) for label, p in references.items()},
              "compare": _relative(compare, outdir) if compare else None}
    return json.dumps(record, indent=1) + "\n"


def recorded_inputs(outdir: Path, *, references: bool = True, compare: bool = True) -> tuple[dict, Path | None, list]:
    """({label: path}, compare path or None, problems) recorded by the folder's last report (only
    the kinds asked for); a recorded file that is gone, or an unreadable record, is a problem
    line and is left out."""
    path = Path(outdir) / INPUTS_FILE
    if not path.is_file() or not (references or compare):
        return {}, None, []
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        models = {str(k): _within(outdir, v) for k, v in record.get("references", {}).items()} if references else {}
        table = _within(outdir, record["compare"]) if compare and record.get("compare") else None
    except (ValueError, TypeError, AttributeError, OSError) as exc:
        return {}, None, [f"{path}: cannot read the inputs of the previous report ({exc}): reported without them"]
    recorded = [*((f"reference model '{label}'", "--reference", p) for label, p in models.items()),
                *([("comparison", "--compare", table)] if table else [])]
    problems = [f"{path}: the previous report's {what} {p} is gone: reported without it (give it again with {option})"
                for what, option, p in recorded if not p.is_file()]
    models = {label: p for label, p in models.items() if p.is_file()}
    return models, table if table is not None and table.is_file() else None, problems
