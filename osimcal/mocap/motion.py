"""OpenSim motion and storage files (.mot, .sto): read any header form, write IK-style .mot.

Header forms read
-----------------
- ``version=1`` (IK, SIMM): a name line, ``nRows=``, ``nColumns=`` (time included),
  ``inDegrees=``, free text, ``endheader``.
- OpenSim 4.x ``STOFileAdapter``: no name line, ``inDegrees=``, ``DataType=double``,
  ``version=3``, ``OpenSimVersion=...``, ``endheader``.

Any ``key=value`` line before ``endheader`` lands in ``MotionTable.header``; other lines are
ignored. Column names are kept as written (bare ``hip_flexion_r`` or
``/jointset/hip_r/hip_flexion_r/value``); `coordinate_name` maps the latter.

Degrees or radians: as OpenSim 4.6's ``Storage`` (``Storage::parseHeaders`` and its constructor;
the GUI, AnalyzeTool and the IK coordinate file read motions with it). Its header key is the text
before the first space, tab or '='. ``inDegrees`` (case-sensitive) with ``yes`` or ``y`` (any case)
means degrees, any other value radians; without it a file is in radians, except that a ``.mot``
with no ``version`` line (or ``version=0``: SIMM) is in degrees. One deliberate difference: Storage
reads such a SIMM ``.mot`` as degrees even when its header says ``inDegrees=no``; here the header
is believed (as OpenSim's TimeSeriesTable tools do), with a warning. A file Storage cannot read (no
``version`` above 1 and no ``nRows``/``nColumns`` line) is read as TimeSeriesTable reads it: degrees
only for the exact line ``inDegrees=yes``. A warning also says when
OpenSim's TimeSeriesTable readers (degrees only for ``inDegrees=yes`` exactly) would disagree, when
a key of another case (``indegrees``) is ignored, and when a ``.mot`` without ``inDegrees`` is read
as radians.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..atomic import atomic_write
from ..errors import MocapFormatError, OsimcalWarning
from ..validate import first_nonincreasing, nonfinite
from .trajectories import _freeze, _readonly

__all__ = ["MotionTable", "read_motion", "write_motion", "coordinate_name"]

_IK_TEXT = (
    "Units are S.I. units (second, meters, Newtons, ...)\n"
    "If the header above contains a line with 'inDegrees', this indicates whether rotational values "
    "are in degrees (yes) or radians (no).\n"
)


def coordinate_name(column: str) -> str:
    """'/jointset/hip_r/hip_flexion_r/value' -> 'hip_flexion_r'; any other name unchanged."""
    parts = column.split("/")
    if column.startswith("/") and len(parts) >= 3 and parts[-1] == "value" and parts[-2]:
        return parts[-2]
    return column


@dataclass(frozen=True, eq=False)
class MotionTable:
    """A .mot/.sto table.

    Attributes
    ----------
    times : (N,) seconds.
    columns : C column names as written in the file (time excluded).
    values : (N, C) float64, in the file's units (degrees for rotations when `in_degrees`).
    in_degrees : rotations in degrees, as OpenSim 4.6's Storage reads the header (module docstring).
    name : the first header line ('' for 4.x STOFileAdapter files, which have none).
    header : every ``key=value`` header line, values as strings.
    source : the file read ('' when built in memory).
    column_line : line number of the column names in `source` (None when built in memory).
    """

    times: np.ndarray
    columns: tuple
    values: np.ndarray
    in_degrees: bool
    name: str = ""
    header: dict = field(default_factory=dict)
    source: str = ""
    column_line: int | None = None

    def __post_init__(self):
        times, values = _readonly(self.times), _readonly(self.values)
        columns = tuple(str(c) for c in self.columns)
        if times.ndim != 1 or values.shape != (times.shape[0], len(columns)):
            raise ValueError(f"values must have shape (N, C) = ({times.shape[0]}, {len(columns)}), got {values.shape}")
        _freeze(self, times=times, values=values, columns=columns, header=dict(self.header))

    @property
    def n_rows(self) -> int:
        return int(self.times.shape[0])

    def column(self, name: str) -> np.ndarray:
        """Values (N,) of the column `name`, given as written or as its coordinate name."""
        if name in self.columns:
            return self.values[:, self.columns.index(name)]
        bare = [coordinate_name(c) for c in self.columns]
        if name in bare:
            return self.values[:, bare.index(name)]
        raise KeyError(f"no column '{name}' (has {', '.join(self.columns[:10])}{', ...' if len(self.columns) > 10 else ''})")


def _split(line: str) -> list[str]:
    if "\t" in line:
        fields = [f.strip() for f in line.rstrip("\r\n").split("\t")]
        while fields and not fields[-1]:
            fields.pop()
        return fields
    return line.split()


def _storage_field(line: str) -> tuple[str, str]:
    """(key, rest) of a stripped header line, split as OpenSim's Storage::parseHeaders splits it."""
    key, rest = re.match(r"([^ \t=]*)[ \t=]*(.*)", line).groups()
    return key, rest


def _version(rest: str) -> int:
    """C atoi of `rest`, as Storage reads ``version=``: leading digits, 0 without any."""
    digits = re.match(r"[+-]?\d+", rest.strip())
    return int(digits.group()) if digits else 0


def _degree_lines(lines, path):
    """(version, inDegrees value or None, its line, (line, text) of a key of another case or None,
    True when an exact ``inDegrees=yes`` line is there, True when a row or column count is given)
    of header `lines`, read as Storage reads them."""
    version, flag, where, ignored, exact, counted = 0, None, None, None, False, False
    for n, line in lines:
        key, rest = _storage_field(line)
        if key == "version":
            version = _version(rest)
        elif key in ("nr", "nRows", "datarows", "nc", "nColumns", "datacolumns"):
            counted = counted or _version(rest) >= 1
        elif key == "inDegrees":
            flag, where = rest, n
            if flag.lower() not in ("yes", "y", "no", "n", "true", "false", "1", "0"):
                raise MocapFormatError(path, f"inDegrees={flag!r}: expected yes or no (OpenSim would read radians)", n)
        elif key == "Angles" and version == 0 and line in ("Angles are in degrees.", "Angles are in radians."):
            flag, where = ("yes" if line.endswith("degrees.") else "no"), n
        elif key.lower() == "indegrees":
            ignored = (n, line)
        raw_key, sep, value = line.partition("=")
        if sep and raw_key == "inDegrees":
            exact = value.strip() == "yes"  # what STOFileAdapter + TimeSeriesTable tools take as degrees
    return version, flag, where, ignored, exact, counted


def _in_degrees(lines, path) -> bool:
    """The degrees flag of header `lines` [(line number, stripped text)] (see the module docstring);
    warns where OpenSim's readers disagree or ignore a line."""
    version, flag, where, ignored, exact, counted = _degree_lines(lines, path)
    mot = ".mot" in os.path.basename(str(path)).lower()
    said = flag is not None and flag.lower() in ("yes", "y")
    notes = [] if ignored is None else [f"line {ignored[0]} {ignored[1]!r} is ignored, as OpenSim ignores it (its "
                                        "key is 'inDegrees', case-sensitive)"]
    if version <= 1 and not counted:  # Storage refuses it ('Failed to parse headers'): as TimeSeriesTable reads it
        if notes or (flag is None and mot) or (flag is not None and (flag not in ("yes", "no") or said != exact)):
            notes.append(f"no nRows/nColumns line and no version line above 1, so OpenSim's Storage cannot read it: "
                         f"{'degrees' if exact else 'radians'}, as OpenSim's TimeSeriesTable reads it (degrees only "
                         "for the exact line inDegrees=yes)")
        _warn_degrees(path, notes)
        return exact
    simm = version < 1 and mot
    degrees = said if flag is not None else simm
    if flag is None and simm:
        notes.append("no inDegrees line: degrees, as OpenSim's Storage reads a .mot without a version line (SIMM); "
                     "OpenSim's TimeSeriesTable tools (TableProcessor, Moco) would read radians")
    elif flag is None and mot:
        notes.append("no inDegrees line: radians, as OpenSim reads a .mot with a version line")
    elif said and not exact:
        notes.append(f"line {where}: degrees, as OpenSim's Storage reads it; OpenSim's TimeSeriesTable tools "
                     "(TableProcessor, Moco) would read radians: they need the exact line inDegrees=yes")
    elif flag is not None and not said:
        if flag not in ("no", "yes"):
            notes.append(f"line {where} inDegrees={flag}: radians, as OpenSim reads any value but yes or y")
        if simm:
            notes.append(f"line {where} says radians, as read here and by OpenSim's TimeSeriesTable tools, but "
                         "OpenSim's Storage (GUI, AnalyzeTool, IK coordinate file) reads a .mot without a version "
                         "line as degrees whatever it says: add version=1 to the header")
    _warn_degrees(path, notes)
    return degrees


def _warn_degrees(path, notes: list) -> None:
    """One warning of `notes` about a file's degrees flag (none when empty)."""
    if notes:
        warnings.warn(f"{path}: {'; '.join(notes)}. Write inDegrees=yes or inDegrees=no (after version=1) for "
                      "every reader to agree", OsimcalWarning, stacklevel=4)


def _read_header(handle, path):
    """(name, {key: value}, {key: line number}, [(line number, stripped line)], line number of 'endheader')."""
    name, header, where, lines = "", {}, {}, []
    for lineno, raw in enumerate(handle, start=1):
        line = raw.strip()
        if line.lower() == "endheader":
            return name, header, where, lines, lineno
        if line:
            lines.append((lineno, line))
        if "\x00" in raw:
            raise MocapFormatError(path, "binary content: not a .mot/.sto text file", lineno)
        key, sep, value = line.partition("=")
        if sep and key.strip() and " " not in key.strip():
            header[key.strip()] = value.strip()
            where[key.strip()] = lineno
        elif lineno == 1:
            name = line
    raise MocapFormatError(path, "no 'endheader' line: not an OpenSim .mot/.sto file (or truncated header)")


def read_motion(path) -> MotionTable:
    """Read a .mot or .sto file (tab- or whitespace-separated). MocapFormatError names file and line."""
    with open(path, encoding="utf-8", errors="replace") as handle:
        name, header, where, lines, end = _read_header(handle, path)
        lineno, columns = end, None
        for lineno, raw in enumerate(handle, start=end + 1):
            if raw.strip():
                columns = _split(raw)
                break
        if columns is None:
            raise MocapFormatError(path, "no column-name line after 'endheader'", end)
        if columns[0].lower() != "time":
            raise MocapFormatError(path, f"the first column should be 'time', got {columns[0]!r}", lineno)
        columns_line = lineno
        width = len(columns)
        rows, numbers = [], []
        for lineno, raw in enumerate(handle, start=columns_line + 1):
            fields = raw.split()
            if not fields:
                continue
            if len(fields) != width:
                raise MocapFormatError(path, _row_width_problem(raw, fields, columns), lineno)
            rows.append(fields)
            numbers.append(lineno)
    if not rows:
        raise MocapFormatError(path, "no data rows after the column names (empty table)", columns_line)
    try:
        data = np.array(rows, dtype=np.float64)
    except ValueError:
        for fields, n in zip(rows, numbers):
            for j, value in enumerate(fields):
                try:
                    float(value)
                except ValueError:
                    raise MocapFormatError(path, f"column '{columns[j]}' value {value[:30]!r} is not a number",
                                           n) from None
        raise
    n_columns = header.get("nColumns")
    if n_columns is not None and n_columns.strip().isdigit() and int(n_columns) != width:
        warnings.warn(f"{path}:{where['nColumns']}: the header says nColumns={n_columns} but the column line has "
                      f"{width} names; using the column line, as OpenSim's STOFileAdapter does", OsimcalWarning,
                      stacklevel=2)
    n_rows = header.get("nRows")
    if n_rows is not None and n_rows.strip().isdigit() and int(n_rows) != len(rows):
        warnings.warn(f"{path}:{where['nRows']}: the header says nRows={n_rows} but the file has {len(rows)} "
                      "data rows (truncated?); using the data rows", OsimcalWarning, stacklevel=2)
    in_degrees = _in_degrees(lines, path)
    _check_numbers(data, columns, numbers, path)
    return MotionTable(data[:, 0], tuple(columns[1:]), data[:, 1:], in_degrees, name, header, str(path), columns_line)


def _row_width_problem(raw: str, fields: list, columns: list) -> str:
    """Why a data row has not one value per column: an empty tab-separated cell (named), or a count."""
    cells = [cell.strip() for cell in raw.rstrip("\r\n").split("\t")]
    if not any(cells[len(columns):]):  # trailing tabs
        cells = cells[:len(columns)]
    empty = [j for j, cell in enumerate(cells) if not cell]
    if "\t" in raw and len(cells) == len(columns) and empty:
        named = ", ".join(f"{j + 1} ('{columns[j]}')" for j in empty[:3]) + (", ..." if len(empty) > 3 else "")
        return f"empty cell in column {named} (time being 1): write a number, or nan for a missing value"
    cut = "" if raw.endswith("\n") else " (file ends inside the row: truncated?)"
    return f"data row has {len(fields)} values but there are {len(columns)} columns{cut}"


def _check_numbers(data, columns, lines, path) -> None:
    """Times finite and increasing, no infinite value (NaN is kept: a missing value)."""
    i = first_nonincreasing(data[:, 0])
    if i is not None:
        what = "is not finite" if not np.isfinite(data[i, 0]) else f"does not increase (after {data[i - 1, 0]:.9g} s)"
        raise MocapFormatError(path, f"time {data[i, 0]:.9g} s {what}: times must increase", lines[i])
    bad = nonfinite(data, allow_nan=True)
    if bad is not None:
        raise MocapFormatError(path, f"column '{columns[bad[1]]}' at {data[bad[0], 0]:.9g} s is {data[bad]:g}: not finite",
                               lines[bad[0]])


def write_motion(path, times, columns, values, *, in_degrees: bool, name: str = "Coordinates",
                 extra_header: dict | None = None) -> None:
    """Write an OpenSim IK-style .mot (atomically), values exactly as given.

    Parameters
    ----------
    times : (N,) seconds, increasing.
    columns : C column names (without 'time'), bare or full paths.
    values : (N, C), already in the units the file declares: the caller converts rotational
        coordinates to degrees when `in_degrees` (nothing is converted here).
    in_degrees : written as ``inDegrees=yes/no``.
    name : first header line.
    extra_header : more ``key=value`` lines, written after ``inDegrees``.

    Layout: name, ``version=1``, ``nRows``, ``nColumns`` (time included), ``inDegrees``, the
    extra lines, OpenSim's units text, ``endheader``, tab-separated names, rows in ``%16.10f``
    (0.1 nm, 1e-10 degree: OpenSim reads back the pose to 1e-10).
    """
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    columns = [str(c) for c in columns]
    if times.ndim != 1 or values.shape != (times.shape[0], len(columns)):
        raise ValueError(f"values must have shape (N, C) = ({times.shape[0]}, {len(columns)}), got {values.shape}")
    for text in [name, *columns]:
        if any(c in text for c in "\t\r\n") or not text.strip():
            raise ValueError(f"{path}: name {text!r} cannot be written to a .mot (empty or holds tab/newline)")
    if "time" in (c.lower() for c in columns):
        raise ValueError(f"{path}: 'time' is written automatically; remove it from columns")
    if times.size > 1 and not np.all(np.diff(times) > 0):
        raise ValueError(f"{path}: times must increase")
    if "=" in name:
        raise ValueError(f"{path}: the name line {name!r} cannot contain '='")
    lines = [name, "version=1", f"nRows={len(times)}", f"nColumns={len(columns) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}"]
    for key, value in (extra_header or {}).items():
        key, value = str(key).strip(), str(value)
        if not key or any(c in key for c in "= \t\r\n") or any(c in value for c in "\r\n"):
            raise ValueError(f"{path}: header line {key}={value} is not a key=value line")
        lines.append(f"{key}={value}")
    row = "\t".join(["%16.10f"] * (len(columns) + 1)) + "\n"
    table = np.column_stack([times, values]).tolist()
    with atomic_write(path) as handle:
        handle.write("\n".join(lines) + "\n\n" + _IK_TEXT + "\nendheader\n")
        handle.write("\t".join(["time", *columns]) + "\n")
        handle.write("".join([row % tuple(r) for r in table]))
