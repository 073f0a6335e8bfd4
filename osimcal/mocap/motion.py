"""OpenSim motion and storage files (.mot, .sto): read any header form, write IK-style .mot.

Header forms read
-----------------
- ``version=1`` (IK, SIMM): a name line, ``nRows=``, ``nColumns=`` (time included),
  ``inDegrees=``, free text, ``endheader``.
- OpenSim 4.x ``STOFileAdapter``: no name line, ``inDegrees=``, ``DataType=double``,
  ``version=3``, ``OpenSimVersion=...``, ``endheader``.

Any ``key=value`` line before ``endheader`` lands in ``MotionTable.header``; other lines are
ignored. Without an ``inDegrees`` line the values are taken to be in degrees, as OpenSim's
``Storage`` assumes ("assuming rotations in Degrees"). Column names are kept as written (bare
``hip_flexion_r`` or ``/jointset/hip_r/hip_flexion_r/value``); `coordinate_name` maps the latter.
"""

from __future__ import annotations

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
    in_degrees : the file's inDegrees flag.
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


def _parse_degrees(value: str | None, path, line) -> bool:
    if value is None:
        return True
    flag = value.strip().lower()
    if flag in ("yes", "true", "1"):
        return True
    if flag in ("no", "false", "0"):
        return False
    raise MocapFormatError(path, f"inDegrees={value!r}: expected yes or no", line)


def _read_header(handle, path):
    """(name, {key: value}, {key: line number}, line number of 'endheader')."""
    name, header, where = "", {}, {}
    for lineno, raw in enumerate(handle, start=1):
        line = raw.strip()
        if line.lower() == "endheader":
            return name, header, where, lineno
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
        name, header, where, end = _read_header(handle, path)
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
                cut = "" if raw.endswith("\n") else " (file ends inside the row: truncated?)"
                raise MocapFormatError(path, f"data row has {len(fields)} values but there are {width} columns{cut}",
                                       lineno)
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
    in_degrees = _parse_degrees(header.get("inDegrees"), path, where.get("inDegrees"))
    _check_numbers(data, columns, numbers, path)
    return MotionTable(data[:, 0], tuple(columns[1:]), data[:, 1:], in_degrees, name, header, str(path), columns_line)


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
