"""Coordinates between OpenSim motion files and SI arrays.

OpenSim writes rotational coordinates in degrees when ``inDegrees=yes`` and everything else
(translational and coupled coordinates) as is; inside osimcal they are radians and metres.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..atomic import refuse_overwrite_input
from ..errors import ConfigError, MocapFormatError, OsimcalWarning
from ..mocap.motion import MotionTable, coordinate_name, write_motion
from ..validate import nonfinite

__all__ = ["coordinates_from_motion", "held_at_locks", "write_coordinates"]


def coordinates_from_motion(model, table: MotionTable) -> np.ndarray:
    """Coordinates (N, n_coordinates) in rad / m from a .mot/.sto table.

    Columns are matched by coordinate name (bare, or as ``/jointset/<joint>/<coord>/value``).
    Coordinates the file lacks take their default value (warned); coupled coordinates are then
    recomputed from their constraints by the kinematics. A file with none of them (a motion of
    another model) is a `ConfigError`: it would give a motionless pose.
    """
    bare = [coordinate_name(c) for c in table.columns]
    _check_no_twice(model, table, bare)
    q = np.tile(np.array([c.default_value for c in model.coordinates], dtype=float), (table.n_rows, 1))
    missing = []
    for i, c in enumerate(model.coordinates):
        if c.name in bare:
            values = table.values[:, bare.index(c.name)]
            bad = nonfinite(values)
            if bad is not None:
                raise MocapFormatError(table.source or "motion", f"coordinate '{c.name}' is {values[bad]} at "
                                                                 f"{table.times[bad[0]]:.9g} s: a motion needs every value")
            q[:, i] = np.radians(values) if (table.in_degrees and c.motion_type == "rotational") else values
        else:
            missing.append(c.name)
    _check_angles(model, table, q)
    dependent = {model.coordinates[c.dependent].name for c in model.couplers}
    missing = [m for m in missing if m not in dependent]
    independent = [c.name for c in model.coordinates if c.name not in dependent]
    if independent and len(missing) == len(independent):
        raise ConfigError(_none_shared(model, table, independent))
    if missing:
        warnings.warn(f"motion file lacks coordinates {', '.join(missing)}: default values used", OsimcalWarning, stacklevel=2)
    names = set(model.coordinate_names)
    unknown = [c for c, b in zip(table.columns, bare) if b not in names and not c.endswith("/speed")]
    if unknown:
        shown = ", ".join(unknown[:8]) + (", ..." if len(unknown) > 8 else "")
        warnings.warn(f"motion file columns not in the model are ignored: {shown}", OsimcalWarning, stacklevel=2)
    return q


def held_at_locks(model, q: np.ndarray, source=None) -> np.ndarray:
    """q (N, n) with the locked coordinates at their locked (default) value, as OpenSim poses a
    model (its Coordinate.setValue refuses a locked one): warns naming those q moved (`source`
    the motion it came from). Reading a motion keeps its values; posing the model holds them."""
    q = np.array(q, dtype=float)
    moved = []
    for i, c in enumerate(model.coordinates):
        off = float(np.abs(q[:, i] - c.default_value).max(initial=0.0)) if c.locked else 0.0
        if off > 1e-9:
            unit = {"rotational": " rad", "translational": " m"}.get(c.motion_type, "")
            moved.append(f"{c.name} (up to {off:.4g}{unit} away)")
            q[:, i] = c.default_value
    if moved:
        warnings.warn(f"{source or 'motion'}: sets locked coordinates {', '.join(moved)}: held at their locked values, "
                      "as OpenSim does (unlock them in the model to move them)", OsimcalWarning, stacklevel=2)
    return q


ANGLE_RANGE_WIDTHS = 3.0
"""A rotational value more than this many range widths outside its coordinate's range (and beyond
one turn) is no angle: degrees read as radians put walking angles 20-60 widths outside."""
UNBOUNDED_LIMIT_RAD = 4 * np.pi
"""The limit (rad) of a coordinate whose range spans a turn or more (OpenSim's default -10..10)."""


def _check_angles(model, table: MotionTable, q: np.ndarray) -> None:
    """MocapFormatError naming the file, coordinate, value, time and range when a rotational value
    (q in rad, (N, n_coordinates)) lies far outside its coordinate's range (`ANGLE_RANGE_WIDTHS`,
    `UNBOUNDED_LIMIT_RAD`): degrees labelled inDegrees=no, most often, which poses markers km away."""
    worst, flagged = None, 0
    for i, c in enumerate(model.coordinates):
        if c.motion_type != "rotational" or not np.isfinite(q[:, i]).any():
            continue
        lo, hi = (float(v) for v in c.range)
        width = hi - lo
        if np.isfinite(width) and width < 2 * np.pi:
            excess = np.maximum(lo - q[:, i], q[:, i] - hi) / max(width, 1e-9)
            bad = (excess > ANGLE_RANGE_WIDTHS) & (np.abs(q[:, i]) > 2 * np.pi)
        else:
            excess = np.abs(q[:, i]) / UNBOUNDED_LIMIT_RAD
            bad = excess > 1.0
        if bad.any():
            flagged += 1
            k = int(np.argmax(np.where(bad, excess, -np.inf)))
            if worst is None or excess[k] > worst[0]:
                worst = (float(excess[k]), c, k)
    if worst is None:
        return
    _, c, k = worst
    value = float(q[k, model.coordinate_names.index(c.name)])
    others = f" (and {flagged - 1} other coordinate(s))" if flagged > 1 else ""
    label = ("labelled inDegrees=no" if "inDegrees" in table.header
             else "in a header without an inDegrees line (which OpenSim reads as radians)")
    hint = (f"are the values degrees {label}? Write inDegrees=yes in the header" if not table.in_degrees
            else "no angle reaches that")
    raise MocapFormatError(table.source or "motion",
                           f"coordinate '{c.name}' reaches {value:.4g} rad ({np.degrees(value):.4g} deg) at "
                           f"{table.times[k]:.9g} s, far outside its range [{c.range[0]:.4g}, {c.range[1]:.4g}] rad"
                           f"{others}: {hint}")


def _check_no_twice(model, table: MotionTable, bare: list) -> None:
    """MocapFormatError naming the file, its column line and both columns (1-based, time is 1) when
    two columns set one coordinate of the model. OpenSim 4.6 (TimeSeriesTable and Storage alike)
    keeps both and uses the first without a word; a twin column is a copy-paste or renaming slip."""
    for c in model.coordinates:
        where = [j for j, b in enumerate(bare) if b == c.name]
        if len(where) > 1:
            a, b = where[:2]
            names = f"'{table.columns[a]}'" + ("" if table.columns[a] == table.columns[b] else f" and '{table.columns[b]}'")
            raise MocapFormatError(table.source or "motion",
                                   f"coordinate '{c.name}' has two columns, {names} (columns {a + 2} and {b + 2}, "
                                   "time being 1): OpenSim would use the first and ignore the other; rename or remove one",
                                   table.column_line)


def _none_shared(model, table: MotionTable, coordinates: list) -> str:
    """The error for a motion sharing none of `coordinates` (the model's independent ones)."""
    def few(names):
        return ", ".join(names[:5]) + (", ..." if len(names) > 5 else "") if names else "none"

    columns = [c for c in table.columns if not c.endswith("/speed")]
    where = model.path if model.path is not None else f"'{model.name}'"
    return (f"{table.source or 'the motion'} has none of the model's coordinates: nothing to pose the model with "
            f"(model {where}: {len(coordinates)} coordinates, {few(coordinates)}; motion: {len(columns)} columns, "
            f"{few(columns)}): is it a motion of this model?")


def write_coordinates(path, model, times, q, *, inputs=(), name: str = "Coordinates") -> None:
    """Write coordinates (N, n_coordinates) as OpenSim's IK tool does: rotational in degrees."""
    values = np.array(q, dtype=float)
    bad = nonfinite(values)
    if bad is not None:
        raise MocapFormatError(path, f"coordinate '{model.coordinate_names[bad[1]]}' at {times[bad[0]]:.9g} s is "
                                     f"{values[bad]}: not written (a motion needs every value)")
    rotational = model.rotational
    values[:, rotational] = np.degrees(values[:, rotational])
    refuse_overwrite_input(path, inputs)
    write_motion(path, times, model.coordinate_names, values, in_degrees=True, name=name)
