"""TRC marker files (OpenSim's tab-separated layout): read, write, and stream in chunks.

Layout (OpenSim 4.x, `TRCFileAdapter`)::

    PathFileType  4  (X/Y/Z)  <file name>
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    <values of the line above>
    Frame#  Time  <name>  ''  ''  <name>  ''  ''  ...
    ''  ''  X1  Y1  Z1  X2  Y2  Z2  ...
    <blank line>
    1  0.000000  x  y  z  ...

Reading follows OpenSim 4.6's TRCFileAdapter, as tolerant and no more:

- lines 2-5 are the header: the eight keys above, in that order, and their values (runs of tabs
  count as one separator, cells may be padded with spaces); line 4 starts with exactly 'Frame#'
  and 'Time'; line 5 labels the columns X1 Y1 Z1 ... in order;
- lines that are blank or start with an empty cell before the first data row are skipped; the
  first blank line after it ends the data (the lines after it are ignored, with a warning);
- every data row has 2 + 3 x NumMarkers cells (one trailing tab allowed); LF or CRLF line ends;
- a blank cell and NaN in any case or spelling (nan, -nan(ind), NaNQ) are missing; a marker with
  any missing coordinate is missing in all three; an infinite cell is an error (OpenSim reads it
  as NaN);
- units mm, cm or m are converted to metres; the data rows are trusted over ``NumFrames`` (a
  mismatch is a warning); a file that is not valid UTF-8 is read as Latin-1.

Writing follows OpenSim's layout (trailing tab on each line, 1-based Frame#, missing markers
written ``nan``), which ``opensim.TRCFileAdapter`` reads back unchanged.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from ..errors import MocapFormatError, OsimcalWarning
from ..validate import bad_rate, implausible_position
from .trajectories import MarkerTrajectories

__all__ = ["TrcHeader", "read_trc", "read_trc_arrays", "read_trc_header", "iter_trc_chunks", "count_trc_frames",
           "TrcWriter", "write_trc", "UNIT_SCALE"]

#: metres per file unit.
UNIT_SCALE = {"mm": 1e-3, "millimeters": 1e-3, "cm": 1e-2, "centimeters": 1e-2, "m": 1.0, "meters": 1.0}
_DECIMALS = {1e-3: 6, 1e-2: 7, 1.0: 9}  # 1 nm resolution whatever the unit
_HEADER_LINES = 5
DEFAULT_CHUNK = 2_000
_WRITE_BLOCK = 500


@dataclass(frozen=True)
class TrcHeader:
    """What the five header lines of a .trc say. `data_line` is the 1-based line of the first row
    after the header (the axis-label line is skipped)."""

    path: str
    names: tuple
    rate: float
    units: str
    scale: float
    num_frames: int | None
    data_line: int
    metadata: dict = field(default_factory=dict)

    @property
    def width(self) -> int:
        return 2 + 3 * len(self.names)


_KEYS = ("DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate", "OrigDataStartFrame",
         "OrigNumFrames")


def _text(raw: str) -> str:
    """A line without its line end (LF or CRLF)."""
    return raw.rstrip("\n").removesuffix("\r")


def _cells(raw: str) -> list[str]:
    """Tab-separated cells of a line, stripped; one trailing tab ends the line, as in OpenSim."""
    cells = _text(raw).split("\t")
    if len(cells) > 1 and cells[-1] == "":
        cells.pop()
    return [c.strip() for c in cells]


def _tokens(raw: str) -> list[str]:
    """The non-empty cells of a header line (runs of tabs count as one separator)."""
    return [c for c in _cells(raw) if c]


def _header_lines(handle, path) -> list[str]:
    lines = list(itertools.islice(handle, _HEADER_LINES))
    if not lines or not lines[0].strip():
        raise MocapFormatError(path, "empty file (no TRC header)", 1)
    if re.split(r"[ \t\r\n]", lines[0], maxsplit=1)[0] != "PathFileType":
        raise MocapFormatError(path, f"not a TRC file: line 1 should start with 'PathFileType', got {lines[0][:40]!r}", 1)
    if len(lines) < _HEADER_LINES:
        raise MocapFormatError(path, f"file ends inside the TRC header (after line {len(lines)}; 5 lines expected)",
                               len(lines))
    return lines


def _header_values(lines, path) -> dict:
    """{key: text} of lines 2 and 3: OpenSim's eight keys, in its order, each with a value."""
    keys, values = _tokens(lines[1]), _tokens(lines[2])
    if tuple(keys) != _KEYS:
        raise MocapFormatError(path, f"line 2 should name the keys {' '.join(_KEYS)} (tab-separated), "
                                     f"got {' '.join(keys)[:120]!r}", 2)
    if len(values) != len(keys):
        raise MocapFormatError(path, f"line 3 has {len(values)} tab-separated values for the {len(keys)} keys "
                                     "of line 2", 3)
    return dict(zip(keys, values))


def _marker_names(lines, n_markers: int, path) -> tuple:
    """Marker names of line 4 (after 'Frame#' and 'Time'), checked against line 5's X1 Y1 Z1 ... labels."""
    cols = _tokens(lines[3])
    if cols[:2] != ["Frame#", "Time"]:
        raise MocapFormatError(path, f"line 4 should start with 'Frame#' and 'Time', got {cols[:2]}", 4)
    names = tuple(cols[2:])
    if len(names) != n_markers:
        raise MocapFormatError(path, f"the header says NumMarkers={n_markers} but line 4 names {len(names)} markers", 4)
    if len(set(names)) != len(names):
        dups = sorted({n for n in names if names.count(n) > 1})
        raise MocapFormatError(path, f"duplicate marker names on line 4: {', '.join(dups)}", 4)
    axes = _tokens(lines[4])[:3 * n_markers]
    expected = [f"{a}{i}" for i in range(1, n_markers + 1) for a in "XYZ"]
    if axes != expected:
        wrong = next((k for k, (a, b) in enumerate(zip(axes, expected)) if a != b), len(axes))
        got = repr(axes[wrong]) if wrong < len(axes) else "nothing"
        raise MocapFormatError(path, f"line 5 should label the columns X1 Y1 Z1 X2 ...; label {wrong + 1} should be "
                                     f"{expected[wrong]!r}, got {got}", 5)
    return names


def _parse_header(lines, path) -> TrcHeader:
    info = _header_values(lines, path)
    try:
        n_markers = int(float(info["NumMarkers"]))
    except (ValueError, OverflowError):
        raise MocapFormatError(path, f"header NumMarkers={info['NumMarkers']!r} is not a number", 3) from None
    try:
        rate = float(info["DataRate"])
    except ValueError:
        rate = np.nan
    if bad_rate(rate):
        rate = np.nan  # OpenSim reads the file (its IK goes by the Time column): the rate comes from the times
    units = info["Units"]
    if units.lower() not in UNIT_SCALE:
        raise MocapFormatError(path, f"unknown Units '{units}' (expected mm, cm or m)", 3)
    try:
        num_frames = int(float(info["NumFrames"]))
    except (ValueError, OverflowError):
        num_frames = None
    names = _marker_names(lines, n_markers, path)
    meta = {"units": units, "num_frames_header": num_frames, "data_rate": info["DataRate"], "camera_rate": info["CameraRate"],
            "orig_data_rate": info["OrigDataRate"], "orig_data_start_frame": info["OrigDataStartFrame"],
            "orig_num_frames": info["OrigNumFrames"]}
    return TrcHeader(str(path), names, rate, units, UNIT_SCALE[units.lower()], num_frames, _HEADER_LINES + 1, meta)


def read_trc_header(path) -> TrcHeader:
    """Parse only the header of a .trc file (names, rate, units; MocapFormatError if malformed)."""
    handle, header, _ = _open_data(path)
    handle.close()
    return header


def _open_text(path):
    """The file as text: UTF-8, or Latin-1 when its header (where the names are) is not valid UTF-8
    (OpenSim reads bytes)."""
    with open(path, "rb") as raw:
        head = b"".join(itertools.islice(raw, _HEADER_LINES))
    try:
        head.decode("utf-8")
        encoding = "utf-8"
    except UnicodeDecodeError:
        encoding = "latin-1"
    return open(path, encoding=encoding, errors="replace", newline="")


class _DataLines:
    """Iterator of (line number, raw line) over the data rows, read as OpenSim reads them.

    Blank lines and lines with an empty first cell before the first row are skipped; the first
    blank line after it ends the data. `ignored` counts the non-blank lines after that end,
    `skipped` the skipped lines with more than tabs and spaces in them (first at `skipped_line`)."""

    def __init__(self, handle, first: int):
        self.lines = enumerate(handle, start=first)
        self.ignored, self.end_line, self.started = 0, None, False
        self.skipped, self.skipped_line = 0, None

    def __iter__(self):
        return self

    def __next__(self):
        for lineno, raw in self.lines:
            text = _text(raw)
            if not self.started:
                if text.split("\t", 1)[0] == "":
                    if text.strip():
                        self.skipped += 1
                        self.skipped_line = self.skipped_line or lineno
                    continue
                self.started = True
            if not text:
                self.end_line = lineno
                self.ignored = sum(1 for _, rest in self.lines if rest.strip())
                break
            return lineno, raw
        raise StopIteration


def _open_data(path):
    """(open handle, header, _DataLines over the data rows)."""
    handle = _open_text(path)
    try:
        lines = _header_lines(handle, path)
        header = _parse_header(lines, path)
    except BaseException:
        handle.close()
        raise
    return handle, header, _DataLines(handle, _HEADER_LINES + 1)


def count_trc_frames(path) -> int:
    """Number of data rows: what the reader will return."""
    handle, _, lines = _open_data(path)
    with handle:
        return sum(1 for _ in lines)


_BLANK = re.compile(r"(^|\t) *(?=\t|$)")  # an empty or space-only cell


def _normalise(raw: str, lineno: int, header: TrcHeader) -> str:
    """One data line as exactly `width` tab-separated cells ('nan' for blank ones)."""
    text = _text(raw)
    text = text[:-1] if text.endswith("\t") else text  # one trailing tab ends the line
    n = text.count("\t") + 1
    if n != header.width:
        if n < header.width and not raw.endswith("\n"):
            raise MocapFormatError(header.path, f"file ends inside a data row ({n} of {header.width} "
                                                "columns): truncated file?", lineno)
        raise MocapFormatError(header.path, f"data row has {n} columns but the header names "
                                            f"{len(header.names)} markers ({header.width} columns: Frame#, Time, "
                                            "x/y/z each)", lineno)
    if "\t\t" in text or "\t " in text or text[:1] in ("\t", " ") or text.endswith("\t"):
        text = _BLANK.sub(r"\1nan", text)  # (the regex is slow: only where a cell may be blank)
    return text


_NAN = re.compile(r"[+-]?nan(\(\w*\)|[qs])?", re.IGNORECASE)  # nan, NaN, -nan(ind), NaNQ


def _cell_value(value: str) -> float:
    """One cell as a float: a number, or NaN for the spellings of NaN; ValueError otherwise."""
    value = value.strip()
    return np.nan if _NAN.fullmatch(value) else float(value)


def _slow_parse(rows, header: TrcHeader) -> np.ndarray:
    """Cell-by-cell parse of normalised rows: reads the rarer NaN spellings, and finds the cell
    that is not a number."""
    out = np.empty((len(rows), header.width))
    for i, (lineno, text) in enumerate(rows):
        for j, value in enumerate(text.split("\t")):
            try:
                out[i, j] = _cell_value(value)
            except ValueError:
                col = "Frame#" if j == 0 else "Time" if j == 1 else \
                    f"{header.names[(j - 2) // 3]} {'XYZ'[(j - 2) % 3]}"
                raise MocapFormatError(header.path, f"column {j + 1} ({col}) is not a number: {value.strip()[:30]!r}",
                                       lineno) from None
    return out


def _parse_rows(rows, header: TrcHeader) -> np.ndarray:
    """(n, width) float64 array from [(line number, raw line)] (fast C parser, slow fallback)."""
    texts = [_normalise(raw, lineno, header) for lineno, raw in rows]
    try:
        values = np.loadtxt(texts, delimiter="\t", dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        values = _slow_parse(list(zip((n for n, _ in rows), texts)), header)
    return values


def _chunk_trajectories(values, rows, header: TrcHeader, last_time: float) -> MarkerTrajectories:
    times = values[:, 1]
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        raise MocapFormatError(header.path, "the Time column is missing or not finite", rows[bad[0]][0])
    steps = np.diff(np.concatenate([[last_time], times]))
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        raise MocapFormatError(header.path, f"time does not increase ({times[bad[0]]:.6g} s after "
                                            f"{(times[bad[0] - 1] if bad[0] else last_time):.6g} s)", rows[bad[0]][0])
    pos = values[:, 2:].reshape(len(values), len(header.names), 3) * header.scale
    bad = implausible_position(pos)
    if bad is not None:
        raise MocapFormatError(header.path, f"marker {header.names[bad[1]]} at {times[bad[0]]:.6g} s: "
                                            f"{'XYZ'[bad[2]]} = {pos[bad]:g} m is not a finite lab position", rows[bad[0]][0])
    pos[np.isnan(pos).any(axis=2)] = np.nan
    meta = dict(header.metadata, first_frame=_first_frame(header, values[0, 0]))
    return MarkerTrajectories(times, header.names, pos, header.rate, header.path, meta)


def _times_rate(times) -> float:
    """The rate (Hz) of the Time column: 1 / the mean step, over the steps within half to 1.5 times
    the median one (rounded times, such as 0.017 s steps at 60 Hz, average out; gaps are left out).
    NaN without two increasing times."""
    steps = np.diff(times)
    steps = steps[np.isfinite(steps) & (steps > 0)]
    if not steps.size:
        return np.nan
    median = np.median(steps)
    return 1.0 / float(steps[(steps > 0.5 * median) & (steps < 1.5 * median)].mean())


RATE_TOLERANCE = 0.01
"""Relative difference of the header's DataRate from the Time column's rate that is reported."""


def _rate_from_times(header: TrcHeader, times) -> TrcHeader:
    """The header with the rate (Hz) of the first rows' median time step, and a warning saying so,
    when its DataRate is not a rate (0, negative, not a number) or disagrees with the times by more
    than RATE_TOLERANCE: OpenSim's IK and filters (Storage) go by the Time column."""
    rate = _times_rate(times)
    given = header.metadata["data_rate"]
    if not np.isfinite(header.rate):
        if bad_rate(rate):
            raise MocapFormatError(header.path, f"header DataRate={given} is not a rate, and the "
                                                "Time column cannot give one (fewer than two increasing times)", 3)
        why = "is not a rate (> 0 Hz)"
    elif bad_rate(rate) or abs(rate - header.rate) <= RATE_TOLERANCE * rate:
        return header
    elif abs(rate * 1000 - header.rate) <= RATE_TOLERANCE * header.rate:
        raise MocapFormatError(header.path, f"the Time column steps by {1 / rate:.6g}, 1000 times the period of the "
                                            f"header's DataRate={given} Hz: the times look like milliseconds; write "
                                            "them in seconds (OpenSim would take a 1000 times slower motion)", 3)
    else:
        why = f"disagrees with the Time column (mean step {1 / rate:.6g} s, {rate:.6g} Hz)"
    warnings.warn(f"{header.path}:3: header DataRate={given} {why}; using {rate:.6g} Hz, the Time column's "
                  "rate, as OpenSim goes by the times (filters and outputs use it)", OsimcalWarning, stacklevel=4)
    return dataclasses.replace(header, rate=rate)


def _first_frame(header: TrcHeader, frame_number: float) -> int:
    """Frame number of a row in the original recording: OrigDataStartFrame (when >= 1) + Frame# - 1."""
    try:
        start = int(float(header.metadata.get("orig_data_start_frame") or 1))
    except (ValueError, OverflowError):  # not a number, or inf: the rows' own numbers
        start = 1
    row = int(frame_number) if np.isfinite(frame_number) else 1
    return max(start, 1) + row - 1


def iter_trc_chunks(path, chunk_frames: int = DEFAULT_CHUNK):
    """Yield the trial as MarkerTrajectories of at most `chunk_frames` frames each (metres).

    Memory stays bounded by the chunk size. Raises MocapFormatError naming the file and line for
    malformed rows, and for a trial without data rows.
    """
    handle, header, lines = _open_data(path)
    with handle:
        last_time, total = -np.inf, 0
        while True:
            rows = list(itertools.islice(lines, chunk_frames))
            if not rows:
                break
            values = _parse_rows(rows, header)
            if total == 0:
                header = _rate_from_times(header, values[:, 1])
            chunk = _chunk_trajectories(values, rows, header, last_time)
            last_time = float(chunk.times[-1])
            total += chunk.n_frames
            yield chunk
    if total == 0 and lines.skipped:
        raise MocapFormatError(path, f"the {lines.skipped} lines after the header start with an empty Frame# cell: "
                                     "no data row found (OpenSim skips such lines; is the Frame# column missing?)",
                               lines.skipped_line)
    if total == 0:
        raise MocapFormatError(path, "no data rows after the header (empty trial)", header.data_line)
    if lines.skipped:
        warnings.warn(f"{path}:{lines.skipped_line}: {lines.skipped} line(s) before the first data row start with an "
                      "empty Frame# cell and are skipped, as OpenSim skips them", OsimcalWarning, stacklevel=2)
    if lines.ignored:
        warnings.warn(f"{path}:{lines.end_line}: a blank line ends the data, as in OpenSim; the {lines.ignored} "
                      "lines after it are ignored", OsimcalWarning, stacklevel=2)
    if header.num_frames is not None and header.num_frames != total:
        warnings.warn(f"{path}: the header says NumFrames={header.num_frames} but the file has {total} data rows; "
                      "using the data rows", OsimcalWarning, stacklevel=2)


def read_trc(path) -> MarkerTrajectories:
    """Read a .trc file. Returns MarkerTrajectories: times (N,) s, positions (N, M, 3) m, NaN = missing.

    `metadata` holds the original ``units``, ``first_frame`` (frame number of the first row in
    the original recording: OrigDataStartFrame when >= 1, plus its Frame# - 1),
    ``num_frames_header`` and the other header values.
    """
    times, positions, first = read_trc_arrays(path)
    return MarkerTrajectories(times, first.names, positions, first.rate, first.source, first.metadata)


def read_trc_arrays(path, chunk_frames: int = DEFAULT_CHUNK):
    """(times (N,), writable positions (N, M, 3) metres, first chunk) filled in place chunk by chunk:
    the peak memory is the result plus one chunk. The first chunk carries names, rate, metadata."""
    n_frames = count_trc_frames(path)  # one cheap pass, so the result is filled in place
    header = read_trc_header(path)
    times, positions = np.empty(n_frames), np.empty((n_frames, len(header.names), 3))
    start, first = 0, None
    for chunk in iter_trc_chunks(path, chunk_frames):
        first = first or chunk
        stop = start + chunk.n_frames
        times[start:stop], positions[start:stop] = chunk.times, chunk.positions
        start = stop
    _warn_zero_samples(positions, first)
    return times, positions, first


def _warn_zero_samples(positions, trial) -> None:
    """Warn, naming the markers and their frames (rows from 0), where a marker sits exactly at
    (0, 0, 0) but elsewhere not: missing samples some exporters write as zeros, which OpenSim (and
    so osimcal) reads as data at the lab origin."""
    from ..health import frame_runs, runs_text

    zero = (positions == 0.0).all(axis=2)
    odd = [k for k in np.flatnonzero(zero.any(axis=0)) if not zero[:, k].all()]
    if not odd:
        return
    shown = "; ".join(f"{trial.names[k]} in frames {runs_text(frame_runs(zero[:, k]), 3)}" for k in odd[:3])
    more = f" (and {len(odd) - 3} other markers)" if len(odd) > 3 else ""
    warnings.warn(f"{trial.source}: markers exactly at (0, 0, 0): {shown}{more}: missing samples written as zeros? "
                  "They are read as data at the lab origin, as OpenSim reads them; leave the cells empty to mark "
                  "them missing", OsimcalWarning, stacklevel=3)


def _format_number(value: float) -> str:
    return f"{value:.10g}"


class TrcWriter:
    """Write a .trc in OpenSim's layout, chunk by chunk, to an open text handle.

    Parameters
    ----------
    handle : text file opened for writing (e.g. from ``osimcal.atomic.atomic_write``).
    names : M marker names.
    rate : Hz.
    n_frames : number of frames that will be written (the header needs it; `close` checks it).
    units : 'mm' (default), 'cm' or 'm' for the file; positions passed to `write` are metres.
    first_frame : written as OrigDataStartFrame.
    """

    def __init__(self, handle, names, rate, n_frames, *, units="mm", first_frame=1, file_name=""):
        if units not in ("mm", "cm", "m"):
            raise ValueError(f"units must be 'mm', 'cm' or 'm', got {units!r}")
        for name in names:
            if not name or any(c in name for c in "\t\r\n"):
                raise ValueError(f"marker name {name!r} cannot be written to a .trc (empty or holds tab/newline)")
        self.handle, self.names, self.n_frames = handle, tuple(names), int(n_frames)
        self.scale = 1.0 / UNIT_SCALE[units]
        self.written = 0
        m = len(self.names)
        decimals = _DECIMALS[UNIT_SCALE[units]]
        self._row = "%d\t%.8f\t" + "\t".join([f"%.{decimals}f"] * (3 * m)) + "\t\n"
        r = _format_number(rate)
        handle.write(f"PathFileType\t4\t(X/Y/Z)\t{file_name}\t\n")
        handle.write("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\t\n")
        handle.write(f"{r}\t{r}\t{self.n_frames}\t{m}\t{units}\t{r}\t{int(first_frame)}\t{self.n_frames}\t\n")
        handle.write("Frame#\tTime\t" + "".join(f"{n}\t\t\t" for n in self.names) + "\n")
        handle.write("\t\t" + "".join(f"X{i}\tY{i}\tZ{i}\t" for i in range(1, m + 1)) + "\n\n")

    def write(self, times, positions) -> None:
        """Append frames: times (n,) s, positions (n, M, 3) metres (NaN written as 'nan')."""
        times = np.asarray(times, dtype=np.float64)
        positions = np.asarray(positions, dtype=np.float64)
        n = times.shape[0]
        if positions.shape != (n, len(self.names), 3):
            raise ValueError(f"positions must have shape ({n}, {len(self.names)}, 3), got {positions.shape}")
        if self.written + n > self.n_frames:
            raise ValueError(f"writing {self.written + n} frames into a .trc declared with {self.n_frames}")
        row = self._row
        for a in range(0, n, _WRITE_BLOCK):  # format a few rows at a time: bounded text in memory
            b = min(n, a + _WRITE_BLOCK)
            block = np.empty((b - a, 2 + 3 * len(self.names)))
            block[:, 0] = np.arange(self.written + a + 1, self.written + b + 1)
            block[:, 1] = times[a:b]
            block[:, 2:] = positions[a:b].reshape(b - a, -1) * self.scale
            self.handle.write("".join([row % tuple(r) for r in block.tolist()]))
        self.written += n

    def close(self) -> None:
        """Check that the declared number of frames was written."""
        if self.written != self.n_frames:
            raise ValueError(f"the .trc header declares {self.n_frames} frames but {self.written} were written")


def write_trc(path, traj: MarkerTrajectories, units: str = "mm", *, chunk_frames: int = DEFAULT_CHUNK) -> None:
    """Write `traj` (metres) to `path` as a .trc in `units`, atomically; refuses to overwrite its source."""
    if traj.n_frames == 0:
        raise ValueError(f"{path}: nothing to write (no frames)")
    inputs = [traj.source] if traj.source else []
    with atomic_write(path, inputs=inputs) as handle:
        writer = TrcWriter(handle, traj.names, traj.rate, traj.n_frames, units=units,
                           first_frame=traj.metadata.get("first_frame", 1), file_name=Path(path).name)
        for start in range(0, traj.n_frames, chunk_frames):
            stop = start + chunk_frames
            writer.write(traj.times[start:stop], traj.positions[start:stop])
        writer.close()
