"""osimcal.mocap: motion-capture input and output.

Marker trials (.trc, .c3d) are read into `MarkerTrajectories` (times (N,) s, positions
(N, M, 3) metres, NaN where missing); OpenSim motion files (.mot, .sto) into `MotionTable`.
Also: lab-axis rotation, NaN-aware zero-lag filtering and gap filling, marker-name matching,
and trial conversion to .trc.
"""

from __future__ import annotations

import dataclasses
import importlib
from pathlib import Path

from ..errors import MocapFormatError
from .motion import MotionTable, coordinate_name, read_motion, write_motion
from .trajectories import MarkerTrajectories, check_vertical, lab_rotation, strip_prefixes
from .trc import iter_trc_chunks, read_trc, write_trc

_ON_USE = {"read_c3d": "c3d", "convert_trial": "convert", "fill_gaps": "filtering", "lowpass": "filtering",
           "sampled_runs": "filtering", "MarkerMatch": "matching", "apply_match": "matching", "match_markers": "matching", "read_mapping": "matching"}
"""Imported on first use: the C3D reader's sandbox (multiprocessing) and the rest are not needed
to read a .trc, and a short IK run should not pay for them."""


def __getattr__(name):
    if name in _ON_USE:
        return getattr(importlib.import_module(f".{_ON_USE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "MarkerTrajectories",
    "read_markers",
    "read_trc",
    "write_trc",
    "iter_trc_chunks",
    "read_c3d",
    "MotionTable",
    "read_motion",
    "write_motion",
    "coordinate_name",
    "lowpass",
    "sampled_runs",
    "fill_gaps",
    "match_markers",
    "apply_match",
    "read_mapping",
    "MarkerMatch",
    "lab_rotation",
    "check_vertical",
    "convert_trial",
]

_READERS = {".trc": "trc", ".c3d": "c3d"}


def read_markers(path, *, rotate=None, strip_prefix: bool = True) -> MarkerTrajectories:
    """Read a marker trial (.trc or .c3d) in metres, optionally rotated lab -> model.

    Parameters
    ----------
    path : .trc or .c3d file (dispatch on the suffix, case-insensitive).
    rotate : None (no rotation) or a `lab_rotation` spec ('zup', 'none', 9 numbers, 3x3).
    strip_prefix : strip ``Subject:`` label prefixes (c3d labels and .trc names alike).
    """
    suffix = Path(path).suffix.lower()
    if suffix not in _READERS:
        raise MocapFormatError(path, f"unknown marker file type '{suffix or Path(path).name}' "
                                     f"(supported: {', '.join(_READERS)})")
    if suffix == ".c3d":
        from .c3d import read_c3d

        traj = read_c3d(path, strip_prefix=strip_prefix)
    else:
        traj = read_trc(path)
        if strip_prefix and any(":" in n for n in traj.names):
            names, prefixes = strip_prefixes(traj.names, path)
            traj = dataclasses.replace(traj, names=tuple(names), metadata=dict(traj.metadata, prefixes=prefixes))
    return traj if rotate is None else traj.rotated(lab_rotation(rotate))
