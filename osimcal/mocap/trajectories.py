"""Marker trajectories in memory: one read-only object per trial, always in metres.

Conventions
-----------
- ``positions`` has shape (N, M, 3): frame, marker, x/y/z, float64 **metres**.
- A missing sample is NaN in all three coordinates of that marker and frame.
- ``times`` has shape (N,) in seconds, strictly increasing; ``rate`` is in Hz.
- Rotations are 3x3 matrices ``R_model_lab``: ``p_model = R_model_lab @ p_lab``.
"""

from __future__ import annotations

import dataclasses
import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, MocapFormatError, OsimcalWarning
from ..validate import check_time_range

__all__ = ["MarkerTrajectories", "lab_rotation", "check_vertical", "strip_subject_prefix", "strip_prefixes"]

#: Z-up lab (X forward, Y left) to OpenSim's Y-up frame: (x, y, z) -> (x, z, -y).
R_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

_AXES = "XYZ"


def _readonly(array, dtype=np.float64) -> np.ndarray:
    """A read-only float64 view (no copy when the input already is float64)."""
    view = np.asarray(array, dtype=dtype).view()
    view.setflags(write=False)
    return view


def _freeze(obj, **attributes) -> None:
    """Set validated attributes on a frozen dataclass instance (from its __post_init__)."""
    for name, value in attributes.items():
        object.__setattr__(obj, name, value)


KEEP_PREFIX = "keep the prefixes with --keep-prefix (convert, ik; strip_prefix=False in Python)"


def strip_subject_prefix(name: str) -> tuple[str, str]:
    """Split a Vicon label ``'Subject:LASI'`` into (``'LASI'``, ``'Subject'``); no prefix -> ''."""
    prefix, sep, bare = name.rpartition(":")
    return (bare, prefix) if sep and bare else (name, "")


def strip_prefixes(names, path) -> tuple[list[str], list[str]]:
    """(names without ``Subject:`` prefixes, sorted distinct prefixes); MocapFormatError naming
    `path` when stripping would make two names equal."""
    split = [strip_subject_prefix(n) for n in names]
    bare = [b for b, _ in split]
    if len(set(bare)) != len(bare):
        dups = sorted({b for b in bare if bare.count(b) > 1})
        raise MocapFormatError(path, f"stripping subject prefixes makes labels equal ({', '.join(dups[:8])}): two "
                                     f"subjects or objects share them; {KEEP_PREFIX}")
    prefixes = sorted({p for _, p in split if p})
    if len(prefixes) > 1:
        warnings.warn(f"{path}: the markers of {len(prefixes)} subjects or objects ({', '.join(prefixes)}) are read as "
                      "one trial, their prefixes stripped", OsimcalWarning, stacklevel=3)
    return bare, prefixes


@dataclass(frozen=True, eq=False)
class MarkerTrajectories:
    """Positions of M markers over N frames.

    Attributes
    ----------
    times : (N,) float64, seconds.
    names : tuple of M marker names, unique.
    positions : (N, M, 3) float64, metres, NaN where the marker is missing.
    rate : sampling rate in Hz.
    source : the file the data came from ('' when built in memory).
    metadata : what the reader knew: original ``units``, ``first_frame``, c3d ``prefixes``,
        ``lab_rotation`` applied (3x3 nested list), ``empty_frames`` (start, end) left out by
        `without_empty_ends`, ...
    """

    times: np.ndarray
    names: tuple
    positions: np.ndarray
    rate: float
    source: str = ""
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        times = _readonly(self.times)
        positions = _readonly(self.positions)
        names = tuple(str(n) for n in self.names)
        if times.ndim != 1:
            raise ValueError(f"times must have shape (N,), got {times.shape}")
        if positions.shape != (times.shape[0], len(names), 3):
            raise ValueError(
                f"positions must have shape (N, M, 3) = ({times.shape[0]}, {len(names)}, 3), got {positions.shape}"
            )
        if len(set(names)) != len(names):
            dups = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"duplicate marker names: {', '.join(dups)}")
        rate = float(self.rate)
        if not rate > 0:
            raise ValueError(f"rate must be > 0 Hz, got {self.rate}")
        _freeze(self, times=times, positions=positions, names=names, rate=rate, source=str(self.source),
                metadata=dict(self.metadata))

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    @property
    def n_markers(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Column of marker `name`; KeyError naming the trial when absent."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"{self.source or 'trajectories'}: no marker '{name}' "
                           f"(has {', '.join(self.names[:12])}{', ...' if self.n_markers > 12 else ''})") from None

    def select(self, names) -> MarkerTrajectories:
        """New trajectories holding only `names`, in the order given."""
        names = list(names)
        cols = [self.index(n) for n in names]
        return dataclasses.replace(self, names=tuple(names), positions=self.positions[:, cols, :])

    def between(self, start: float | None, end: float | None, names=("start", "end")) -> MarkerTrajectories:
        """Frames with start <= t <= end (inclusive, 1 microsecond tolerance); None = open end.
        ConfigError for a reversed range, naming start and end by `names` (`check_time_range`)."""
        check_time_range(start, end, names)
        lo = -np.inf if start is None else float(start) - 1e-6
        hi = np.inf if end is None else float(end) + 1e-6
        keep = (self.times >= lo) & (self.times <= hi)
        if not keep.any():
            span = f"{self.times[0]:.6g}-{self.times[-1]:.6g} s" if self.n_frames else "no frames"
            asked = f"{start:g}-{end:g} s" if start is not None and end is not None else (
                f"from {start:g} s" if start is not None else f"up to {end:g} s")
            raise ConfigError(f"{self.source or 'trajectories'}: no frame in the time range {asked} (the trial spans {span})")
        first = int(np.argmax(keep))
        meta = dict(self.metadata, first_frame=int(self.metadata.get("first_frame", 1)) + first)
        return dataclasses.replace(self, times=self.times[keep], positions=self.positions[keep], metadata=meta)

    def names_with_data(self) -> tuple[str, ...]:
        """The markers with data in some frame (a column blank in every frame is no data)."""
        blank = np.isnan(self.positions[..., 0]).all(axis=0)
        return tuple(n for n, b in zip(self.names, blank) if not b)

    def empty_ends(self) -> tuple[int, int]:
        """(start, end): how many frames at the start and at the end hold no marker at all."""
        present = np.flatnonzero(~np.isnan(self.positions[..., 0]).all(axis=1))
        if not present.size:
            return 0, 0  # nothing anywhere: not an edge of the trial, the whole of it
        return int(present[0]), int(self.n_frames - 1 - present[-1])

    def without_empty_ends(self) -> MarkerTrajectories:
        """The trial without its empty frames at the start and end (`empty_ends`), their counts
        added to ``metadata["empty_frames"]`` (start, end)."""
        lead, trail = self.empty_ends()
        if not lead and not trail:
            return self
        cut = self.between(self.times[lead], self.times[self.n_frames - 1 - trail])
        before = self.metadata.get("empty_frames", (0, 0))
        return dataclasses.replace(cut, metadata=dict(cut.metadata, empty_frames=(int(before[0]) + lead, int(before[1]) + trail)))

    def rotated(self, R) -> MarkerTrajectories:
        """Apply the rotation R (3x3, lab -> model) to every position; recorded in metadata."""
        R = np.asarray(R, dtype=np.float64)
        if R.shape != (3, 3):
            raise ValueError(f"rotation must have shape (3, 3), got {R.shape}")
        previous = np.asarray(self.metadata.get("lab_rotation", np.eye(3)), dtype=np.float64)
        meta = dict(self.metadata, lab_rotation=(R @ previous).tolist())
        return dataclasses.replace(self, positions=self.positions @ R.T, metadata=meta)


def lab_rotation(spec) -> np.ndarray:
    """3x3 rotation matrix from a lab axes specification.

    Parameters
    ----------
    spec : None, 'none' / 'yup' / 'y' (identity), 'zup' / 'z' (Z-up lab with X forward:
        (x, y, z) -> (x, z, -y)), nine numbers (row-major, separated by commas or spaces), or a 3x3 array.
        A matrix must be a proper rotation (orthonormal, determinant +1, to 1e-6).

    Returns
    -------
    (3, 3) float64 array R with p_model = R @ p_lab.
    """
    if spec is None:
        return np.eye(3)
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key in ("none", "yup", "y", "y-up", "identity"):
            return np.eye(3)
        if key in ("zup", "z", "z-up"):
            return R_ZUP.copy()
        try:
            numbers = [float(v) for v in re.split(r"[\s,;]+", key.strip(" ,;"))]
        except ValueError:
            raise ConfigError(f"--rotate {spec!r}: expected 'zup', 'none' or the nine numbers of a row-major "
                              "rotation matrix, separated by commas or spaces") from None
        if len(numbers) != 9:
            raise ConfigError(f"--rotate {spec!r}: a matrix needs 9 numbers, got {len(numbers)}")
        R = np.array(numbers).reshape(3, 3)
    else:
        R = np.asarray(spec, dtype=np.float64)
        if R.shape != (3, 3):
            raise ConfigError(f"rotation must be 3x3, got shape {R.shape}")
    if not np.isfinite(R).all():
        raise ConfigError(f"--rotate {spec!r}: the matrix has numbers that are not finite")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or not np.isclose(np.linalg.det(R), 1.0, atol=1e-6):
        raise ConfigError(f"--rotate {spec!r} is not a proper rotation (R R^T = I and det R = +1 required; "
                          f"det = {np.linalg.det(R):.6g})")
    return R


FLOOR_BAND_M = (-0.1, 0.3)
"""Where the lowest markers (1st percentile) of a trial lie along a vertical axis whose origin is
on the floor: feet markers are 2-10 cm above it."""


def _floor_axes(pos, model_height_m: float) -> list[tuple[int, float]]:
    """(axis, sign) pairs along which the trial looks floor-up: the 1st percentile of the marker
    samples within FLOOR_BAND_M, under 2 % of them more than 5 cm below 0, and both the 99th
    percentile and each frame's range (lowest to highest marker, median over frames) above
    0.4 x the height (feet to head; across a body, or along a walkway, the range is smaller)."""
    samples = pos.reshape(-1, 3)
    samples = samples[~np.isnan(samples).any(axis=1)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        tall = np.nanmedian(np.nanmax(pos, axis=1) - np.nanmin(pos, axis=1), axis=0) > 0.4 * model_height_m
    out = []
    for sign in (1.0, -1.0):
        low, high = np.percentile(sign * samples, [1, 99], axis=0)
        below = (sign * samples < -0.05).mean(axis=0)
        out += [(a, sign) for a in range(3) if FLOOR_BAND_M[0] <= low[a] <= FLOOR_BAND_M[1] and below[a] < 0.02
                and high[a] > 0.4 * model_height_m and tall[a]]
    return out


def _rotation_spec(R) -> str:
    """The --rotate value of a rotation: 'zup', or its nine numbers."""
    if np.allclose(R, R_ZUP):
        return "zup"
    return ",".join(f"{v:g}" for v in np.round(R, 6).ravel() + 0.0)


def _up_rotation(axis: int, sign: float, up_axis: int) -> np.ndarray:
    """A rotation taking `sign` x the lab `axis` onto the model's `up_axis` (a right-handed frame)."""
    R = np.zeros((3, 3))
    R[up_axis, axis] = sign
    rest_model, rest_lab = [i for i in range(3) if i != up_axis], [i for i in range(3) if i != axis]
    R[rest_model[0], rest_lab[0]] = 1.0
    R[rest_model[1]] = np.cross(R[(rest_model[1] + 1) % 3], R[(rest_model[1] + 2) % 3])
    return R


def _vertical_advice(traj, axis: int, sign: float | None, up_axis: int) -> str:
    """What to pass to make `axis` (direction `sign`; None: not known) of the trial as given the
    model's up axis, saying so when a rotation was already given (and preferring, when the
    direction is not known, the one that was up before it)."""
    given = np.asarray(traj.metadata.get("lab_rotation", np.eye(3)), dtype=np.float64)
    if sign is None:
        sign = next((s for s in (1.0, -1.0) if np.allclose(_up_rotation(axis, s, up_axis) @ given, np.eye(3))), 1.0)
    total = _up_rotation(axis, sign, up_axis) @ given
    if np.allclose(given, np.eye(3)):
        return f"use --rotate {_rotation_spec(total)}"
    if np.allclose(total, np.eye(3)):
        return f"the data were already {_AXES[up_axis]} up before --rotate {_rotation_spec(given)}: drop it"
    lab = given.T[:, axis] * sign
    before = f"{'-' if lab[np.argmax(abs(lab))] < 0 else '+'}{_AXES[int(np.argmax(abs(lab)))]}"
    return f"before --rotate {_rotation_spec(given)} the data were {before} up: use --rotate {_rotation_spec(total)}"


def check_vertical(traj: MarkerTrajectories, model_height_m: float, up_axis: int = 1) -> list[str]:
    """Warn when the trial's vertical axis does not look like `up_axis` (1 = OpenSim's Y).

    Rule (needs at least 4 markers; judged on up to 200 evenly spaced frames). The *spread* of an
    axis is, per frame, the range between the 10th and 90th percentile of the markers' coordinates
    (robust to a few stray or unlabelled points), median over frames. A standing or walking body
    spreads about 0.8 x its height along the vertical and less than 0.4 x across. An axis is
    *floor-up* (`_floor_axes`) when the lowest markers lie near 0 along it, nearly none below, and
    the highest reach 0.4 x the height: a lab's floor is at 0 of its vertical.

    - another axis spreads more than 1.5 x the up axis and more than 0.4 x the model height, and
      the up axis is not floor-up: "axis A looks vertical" (typically a Z-up lab trial that was not
      rotated), A being the floor-up axis when there is one (a person and a box walking along X
      spread along X more than along the vertical), else the widest; the advice is the rotation
      that makes A the up axis, from the data as read (a rotation already given is said);
    - the up axis spreads more than 2 x the model height: implausible (wrong units?);
    - 90 % of the marker samples lie below 0 along the up axis: the data look upside down (a sign
      flip in the rotation; a lab origin at mid-height, as in some trials, does not trigger this).

    Returns the messages issued (each also raised as an OsimcalWarning); [] when nothing is wrong.
    """
    if traj.n_markers < 4 or traj.n_frames == 0:
        return []
    pos = traj.positions[:: max(1, traj.n_frames // 200)]
    pos = pos[(~np.isnan(pos[..., 0])).sum(axis=1) >= 4]
    if not len(pos):
        return []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = np.nanpercentile(pos, [10, 90], axis=1)
        spread = np.nanmedian(hi - lo, axis=0)
        top = float(np.nanpercentile(pos[..., up_axis], 90))
    where = traj.source or "trajectories"
    up, other = _AXES[up_axis], int(np.argmax(spread))
    messages = []
    if other != up_axis and spread[other] > 1.5 * spread[up_axis] and spread[other] > 0.4 * model_height_m:
        floor = _floor_axes(pos, model_height_m)
        if (up_axis, 1.0) not in floor:
            other, sign = max(floor, key=lambda f: spread[f[0]]) if floor else (other, None)
            messages.append(
                f"{where}: {_AXES[other]} looks vertical, not {up} as the model expects (the markers spread "
                f"{spread[other]:.2f} m along {_AXES[other]}, {spread[up_axis]:.2f} m along {up}"
                f"{'; the floor is at ' + _AXES[other] + ' = 0' if floor else ''}): "
                f"{_vertical_advice(traj, other, sign, up_axis)}")
    elif spread[up_axis] > 2.0 * model_height_m:
        messages.append(f"{where}: the markers spread {spread[up_axis]:.2f} m along the vertical {up}, "
                        f"implausible for a {model_height_m:.2f} m model (wrong units?)")
    elif top < 0:
        messages.append(f"{where}: 90% of the marker samples lie below 0 along the vertical {up} "
                        f"(90th percentile {top:.2f} m): the data look upside down (check the lab rotation's sign)")
    for message in messages:
        warnings.warn(message, OsimcalWarning, stacklevel=2)
    return messages
