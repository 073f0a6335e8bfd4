"""C3D marker data via ezc3d: the one place where C3D's (4, M, N) point layout is transposed.

What `read_c3d` does
--------------------
- Labels: ``POINT:LABELS`` + ``LABELS2`` + ``LABELS3`` ... concatenated up to the point count
  (ezc3d keeps them as separate parameters when a file has more than 255 points).
- Vendor-computed outputs stored as POINTs (labels listed in ``POINT:ANGLES``, ``FORCES``,
  ``MOMENTS``, ``POWERS``, ``SCALARS``, ``REACTIONS``) are not markers and are left out; their
  labels are recorded in ``metadata['computed_points']``.
- Units from ``POINT:UNITS`` (mm, cm, m) converted to metres; a file without it is taken as mm
  (with a warning).
- Missing samples: NaN from ezc3d, or a negative residual, give NaN in all three coordinates.
- Unlabelled points (Vicon's ``*49``...) are kept, listed in ``metadata['unlabelled']``.
- ``Subject:`` prefixes are stripped (``strip_prefix=True``) and listed in ``metadata['prefixes']``.
- Time origin: **times start at 0** (``i / rate``), as OpenSim's C3DFileAdapter, pyomeca,
  kineticstoolkit and CusToM do. The 1-based C3D frame number of the first sample is
  ``metadata['first_frame']`` (the header value; ezc3d reports it 0-based, minus one), so the
  absolute time of frame i is ``(metadata['first_frame'] - 1 + i) / rate``.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import MocapFormatError, OsimcalWarning
from .trajectories import MarkerTrajectories, strip_prefixes
from .trc import UNIT_SCALE

__all__ = ["read_c3d", "COMPUTED_POINT_GROUPS"]

#: POINT parameters that list labels of computed (non-marker) points.
COMPUTED_POINT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")


def _value(group: dict, key: str, default=None):
    entry = group.get(key)
    return default if entry is None else entry.get("value", default)


def _labels(point: dict, n_points: int, path) -> list[str]:
    """LABELS + LABELS2 + LABELS3 ... up to the number of points."""
    labels = [str(v).strip() for v in _value(point, "LABELS", [])]
    k = 2
    while len(labels) < n_points and f"LABELS{k}" in point:
        labels += [str(v).strip() for v in _value(point, f"LABELS{k}", [])]
        k += 1
    if len(labels) < n_points:
        raise MocapFormatError(path, f"POINT:LABELS{'' if k == 2 else '..LABELS' + str(k - 1)} hold "
                                     f"{len(labels)} labels for {n_points} points")
    return labels[:n_points]


def _declared_frames(path) -> int | None:
    """Frame count the raw C3D header declares (ezc3d silently shortens a truncated file and
    rewrites its header to match); None when the 16-bit header cannot tell (>= 65535 frames)."""
    with open(path, "rb") as handle:
        head = handle.read(512)
        if len(head) < 12:
            return None
        handle.seek(max(head[0] - 1, 0) * 512 + 3)
        processor = handle.read(1)
    order = ">" if processor == b"\x56" else "<"  # 86 = MIPS (big-endian); Intel, DEC little-endian
    first, last = np.frombuffer(head[6:10], dtype=f"{order}u2")
    if last >= 65535 or last < first:
        return None
    return int(last) - int(first) + 1


def _load(path):
    import ezc3d  # noqa: PLC0415  (heavy import, only when reading c3d)

    with open(path, "rb"):  # FileNotFoundError / PermissionError as usual, before ezc3d
        pass
    try:
        return ezc3d.c3d(str(path))
    except (OSError, RuntimeError, ValueError, IndexError) as exc:
        raise MocapFormatError(path, f"not a readable C3D file ({exc})") from None


def read_c3d(path, *, strip_prefix: bool = True) -> MarkerTrajectories:
    """Read the markers of a .c3d file.

    Parameters
    ----------
    path : .c3d file.
    strip_prefix : drop ``Subject:`` label prefixes (an error if that makes two labels equal).

    Returns
    -------
    MarkerTrajectories: times (N,) s from 0, positions (N, M, 3) metres, NaN where missing.
    """
    c = _load(path)
    point = c["parameters"].get("POINT", {})
    data = c["data"]["points"]
    n_points, n_frames = data.shape[1], data.shape[2]
    header = c["header"]["points"]
    declared = _declared_frames(path)
    if n_points and declared is not None and n_frames < declared:
        raise MocapFormatError(path, f"the header declares {declared} frames but the file holds {n_frames}: "
                                     "truncated file?")
    rate = float(np.ravel(_value(point, "RATE", [header["frame_rate"]]))[0])
    if not rate > 0:
        raise MocapFormatError(path, f"POINT:RATE is {rate}; cannot build a time axis")
    units_list = _value(point, "UNITS", [])
    units = str(units_list[0]).strip() if len(units_list) else ""
    if not units:
        warnings.warn(f"{path}: no POINT:UNITS, assuming mm", OsimcalWarning, stacklevel=2)
        units = "mm"
    if units.lower() not in UNIT_SCALE:
        raise MocapFormatError(path, f"unknown POINT:UNITS '{units}' (expected mm, cm or m)")
    labels = _labels(point, n_points, path)

    computed = {}
    for group in COMPUTED_POINT_GROUPS:
        listed = [str(v).strip() for v in _value(point, group, [])]
        present = [lab for lab in listed if lab in labels]
        if present:
            computed[group] = present
    excluded = {lab for labs in computed.values() for lab in labs}
    keep = [i for i, lab in enumerate(labels) if lab not in excluded]
    if not keep:
        raise MocapFormatError(path, "no marker points (empty trial)" if not n_points else
                               f"all {n_points} points are computed outputs ({', '.join(computed)}), no markers")
    if n_frames == 0:
        raise MocapFormatError(path, "no frames (empty trial)")

    names = [labels[i] for i in keep]
    prefixes = []
    if strip_prefix:
        names, prefixes = strip_prefixes(names, path)
    if len(set(names)) != len(names):
        dups = sorted({n for n in names if names.count(n) > 1})
        raise MocapFormatError(path, f"duplicate point labels: {', '.join(dups[:8])}")

    # (4, M, N) -> (N, M, 3); this is the only transpose of the C3D layout in osimcal.
    positions = np.ascontiguousarray(np.transpose(data[:3, keep, :], (2, 1, 0)), dtype=np.float64)
    positions *= UNIT_SCALE[units.lower()]
    missing = np.isnan(positions).any(axis=2)
    residuals = c["data"].get("meta_points", {}).get("residuals")
    if residuals is not None and residuals.shape[1:] == (n_points, n_frames):
        missing |= (residuals[0][keep, :] < 0).T
    positions[missing] = np.nan

    first_frame = int(header["first_frame"]) + 1
    meta = {
        "units": units,
        "first_frame": first_frame,
        "prefixes": prefixes,
        "unlabelled": [n for n in names if n.startswith("*")],
        "computed_points": computed,
        "n_points_in_file": n_points,
    }
    times = np.arange(n_frames) / rate
    return MarkerTrajectories(times, tuple(names), positions, rate, str(path), meta)
