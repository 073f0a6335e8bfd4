"""Plausibility rules applied at the door by every command and reader: the one place that says
what a valid height, mass, number, time axis, name list, range or option value is.

The rules return a description of the problem (a string, or None when the value is fine), or
raise `ConfigError` for option and subject values (`MocapFormatError`, naming the trial, for
markers in the wrong units); readers wrap the descriptions in their own error type with the file
and line, frame and marker they know.
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

from .errors import ConfigError, MocapFormatError, OsimcalWarning
from .stats import median

__all__ = [
    "HEIGHT_RANGE_M",
    "MASS_RANGE_KG",
    "number",
    "check_height",
    "check_mass",
    "check_subject",
    "nonfinite",
    "number_problems",
    "check_model_size",
    "implausible_position",
    "first_nonincreasing",
    "bad_rate",
    "duplicates",
    "check_trial_names",
    "check_distinct_files",
    "bad_range",
    "marker_cloud_ratio",
    "marker_units_problem",
    "check_trial_size",
    "check_options",
    "CALIBRATION_OPTION_RULES",
]

HEIGHT_RANGE_M = (0.5, 2.5)
"""A subject's standing height (m): a child of 0.5 m to a very tall adult."""
MASS_RANGE_KG = (2.0, 400.0)
"""A subject's mass (kg)."""
UNIT_RATIO_LIMIT = 20.0
"""A marker cloud this many times larger (or smaller) than the model's is in the wrong units."""
SIZE_RATIO_WARN = 1.6
"""A marker cloud this many times larger (or smaller) than the model's deserves a warning."""
MAX_POSITION_M = 1e4
"""The largest marker coordinate (m) a lab can record; beyond it the file is damaged."""
MAX_RATE_HZ = 1e6
"""The highest sampling rate a trial may declare."""


def _fmt(value) -> str:
    return repr(value) if isinstance(value, str) else f"{value:g}" if isinstance(value, (int, float)) else repr(value)


def number(value, what: str, *, lo=None, hi=None, integer: bool = False, unit: str = "",
           allow_inf: bool = False, open_lo: bool = False):
    """`value` as a float (int with `integer`) in [lo, hi] (lo excluded with `open_lo`); ConfigError
    naming `what`, the value and the allowed range otherwise. NaN is never allowed; inf only with
    `allow_inf`."""
    unit = f" {unit}" if unit else ""
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{what} must be a number{unit}, got {value!r}") from None
    if np.isnan(x) or (np.isinf(x) and not allow_inf):
        raise ConfigError(f"{what} must be a finite number{unit}, got {_fmt(value)}")
    if integer:
        if not np.isfinite(x) or x != int(x):
            raise ConfigError(f"{what} must be a whole number, got {_fmt(value)}")
        x = int(x)
    low = lo is not None and (x <= lo if open_lo else x < lo)
    if low or (hi is not None and x > hi):
        left = "(" if open_lo else "["
        raise ConfigError(f"{what} must be in {left}{'-inf' if lo is None else _fmt(lo)}, "
                          f"{'inf' if hi is None else _fmt(hi)}]{unit}, got {_fmt(value)}")
    return x


def check_height(height, what: str = "subject height") -> float:
    """The subject's height in metres, checked to lie in `HEIGHT_RANGE_M` (mm and cm are named)."""
    h = number(height, what, unit="m", open_lo=True, lo=0.0)
    lo, hi = HEIGHT_RANGE_M
    if not lo <= h <= hi:
        hint = " (it looks like cm: 180 cm is 1.80)" if 50 <= h <= 250 else \
            " (it looks like mm: 1800 mm is 1.80)" if 500 <= h <= 2500 else ""
        raise ConfigError(f"{what} {h:g} m is not plausible: give it in metres, between {lo:g} and {hi:g}{hint}")
    return h


def check_mass(mass, what: str = "subject mass") -> float | None:
    """The subject's mass in kg (None stays None), checked to lie in `MASS_RANGE_KG`."""
    if mass is None:
        return None
    m = number(mass, what, unit="kg", open_lo=True, lo=0.0)
    lo, hi = MASS_RANGE_KG
    if not lo <= m <= hi:
        hint = " (it looks like grams)" if m > 1000 else " (it looks like pounds? give kg)" if hi < m <= 900 else ""
        raise ConfigError(f"{what} {m:g} kg is not plausible: give it in kg, between {lo:g} and {hi:g}{hint}")
    return m


def check_subject(height=None, mass=None, filter_hz=None) -> None:
    """The subject and trial values every command takes: height (m) and mass (kg) when given, a
    low-pass cut-off (Hz) > 0 when given (its upper limit, Nyquist, is checked with the trial)."""
    if height is not None:
        check_height(height)
    check_mass(mass)
    if filter_hz is not None:
        number(filter_hz, "filter cut-off", lo=0.0, open_lo=True, unit="Hz")


def nonfinite(values, *, allow_nan: bool = False, allow_inf: bool = False):
    """Index (a tuple) of the first value that is NaN or inf (unless allowed), or None."""
    values = np.asarray(values, dtype=float)
    bad = np.zeros(values.shape, dtype=bool)
    if not allow_nan:
        bad |= np.isnan(values)
    if not allow_inf:
        bad |= np.isinf(values)
    if not bad.any():
        return None
    return tuple(int(i) for i in np.unravel_index(int(np.flatnonzero(bad)[0]), values.shape))


INF_ALLOWED_TAGS = frozenset({"max_control", "min_control", "constraint_weight", "time_range", "static_time_range"})
"""OpenSim XML elements where inf (not NaN) is a meaningful value (no limit, a strict constraint)."""
MAX_NUMBER = 1e12
"""The largest magnitude of any number in an OpenSim document (stiffnesses reach 1e8)."""
MAX_MODEL_LENGTH_M = 1e3
"""The largest length (m) in a model: a location, translation, radius or size beyond it is damaged."""
LENGTH_TAGS = frozenset({"location", "translation", "mass_center", "radius", "radii", "dimensions", "length",
                         "location_in_parent", "inner_radius", "outer_radius"})


def _numeric_elements(tree):
    """(element, values: list of float) for each element of an lxml tree whose text is a list
    of numbers (text that is not all numbers, such as names and descriptions, is skipped).
    Plain Python floats: most elements hold one to three numbers, too few for numpy to pay."""
    from lxml import etree  # noqa: PLC0415 (this module also checks marker data, read without lxml)

    for element in tree.iter(etree.Element):  # elements only: no comments or processing instructions
        text = element.text
        if not text:
            continue
        try:
            values = [float(v) for v in text.split()]
        except ValueError:
            continue
        if values:
            yield element, values


def number_problems(tree):
    """(implausible, nonfinite) of an lxml tree's numeric elements, in one pass.

    implausible : (element, what is wrong) for the first element with a magnitude above
        `MAX_NUMBER`, or a length above `MAX_MODEL_LENGTH_M` in a `LENGTH_TAGS` element; or None.
    nonfinite : the elements holding NaN, or inf outside `INF_ALLOWED_TAGS`. OpenSim reads them,
        so a document is not refused for them: the elements osimcal reads refuse a non-finite
        value themselves (`xmlutil.floats_of`), the others are the user's to know about."""
    implausible, nonfinite = None, []
    for element, values in _numeric_elements(tree):
        if all(map(math.isfinite, values)):
            largest = max(map(abs, values))
        else:
            allow_inf = element.tag in INF_ALLOWED_TAGS
            if any(math.isnan(v) or (not allow_inf and math.isinf(v)) for v in values):
                nonfinite.append(element)
            largest = max((abs(v) for v in values if math.isfinite(v)), default=0.0)
        limit = MAX_MODEL_LENGTH_M if element.tag in LENGTH_TAGS else MAX_NUMBER
        if implausible is None and largest > limit:
            implausible = element, f"holds {largest:g}, beyond any plausible value (at most {limit:g}{' m' if limit == MAX_MODEL_LENGTH_M else ''})"
    return implausible, nonfinite


def check_model_size(model) -> None:
    """OsimParseError when a body origin or a marker of the model, in its default pose, lies
    beyond `MAX_MODEL_LENGTH_M` from the ground (a joint function or a default value damaged)."""
    from .errors import OsimParseError  # noqa: PLC0415
    from .kinematics.forward import kinematic_state, marker_arrays, markers_from_state  # noqa: PLC0415

    state = kinematic_state(model, np.array([model.default_q]))
    points = np.concatenate([markers_from_state(state, *marker_arrays(model)).reshape(-1, 3), state.p.reshape(-1, 3)])
    bad = nonfinite(points)
    if bad is not None or np.abs(points).max() > MAX_MODEL_LENGTH_M:
        raise OsimParseError(model.path, f"the model spans {np.nanmax(np.abs(points)):g} m in its default pose (at most "
                                         f"{MAX_MODEL_LENGTH_M:g} m): a joint function, offset or default value is damaged")


def implausible_position(positions):
    """Index of the first marker coordinate (m) that is inf or beyond `MAX_POSITION_M` (NaN, a
    missing marker, is fine), or None."""
    positions = np.asarray(positions, dtype=float)
    with np.errstate(invalid="ignore"):
        bad = np.abs(positions) > MAX_POSITION_M
    if not bad.any():
        return None
    return tuple(int(i) for i in np.unravel_index(int(np.flatnonzero(bad)[0]), positions.shape))


def first_nonincreasing(times) -> int | None:
    """Index i of the first time that is not after time i - 1 (or not finite), or None."""
    times = np.asarray(times, dtype=float)
    bad = np.flatnonzero(~np.isfinite(times))
    steps = np.flatnonzero(~(np.diff(times) > 0)) + 1
    found = np.concatenate([bad, steps])
    return int(found.min()) if found.size else None


def bad_rate(rate) -> str | None:
    """What is wrong with a sampling rate in Hz (not finite, <= 0, above `MAX_RATE_HZ`), or None."""
    if not 0 < rate <= MAX_RATE_HZ:
        return f"rate {rate:g} Hz is not a finite rate > 0 (at most {MAX_RATE_HZ:g} Hz)"
    return None


def duplicates(names) -> list[str]:
    """Names that occur more than once, sorted."""
    seen, dups = set(), set()
    for name in names:
        (dups if name in seen else seen).add(name)
    return sorted(dups)


def check_trial_names(names) -> None:
    """ConfigError naming the first trial name that cannot name files inside an output folder (its
    outputs are NAME_ik.mot ...): not a non-empty string, a path separator or control character in
    it, or only dots. A trial file's stem is never refused."""
    for name in names:
        bad = not isinstance(name, str) or not name.strip(".") or any(c in "/\\" or ord(c) < 32 for c in name)
        if bad:
            raise ConfigError(f"trial name {name!r} cannot name output files: a trial's name has no '/', '\\', "
                              "control character or only dots (its outputs are NAME_ik.mot ... inside the output folder)")


def check_distinct_files(paths, what: str = "trial") -> None:
    """ConfigError naming a file given twice among `paths` (the same file by another name too);
    None entries ignored."""
    seen = {}
    for path in paths:
        if path is None:
            continue
        key = os.path.normcase(os.path.realpath(os.fspath(path)))
        if key in seen:
            same = "" if str(seen[key]) == str(path) else f" (as {seen[key]})"
            raise ConfigError(f"{what} file {path} is given twice{same}: each {what} is one file")
        seen[key] = path


def check_time_range(start, end, names=("start", "end")) -> None:
    """ConfigError when a time range (s) is reversed (`start` after `end`), naming both by `names`
    (the options or arguments they came from); None (an open end) is never reversed."""
    if start is not None and end is not None and float(start) > float(end):
        raise ConfigError(f"{names[0]} {float(start):g} is after {names[1]} {float(end):g}: the time range is reversed")


def bad_range(lo: float, hi: float) -> str | None:
    """What is wrong with a [lo, hi] range (NaN, or min > max), or None."""
    if np.isnan(lo) or np.isnan(hi):
        return f"range {lo:g} {hi:g} is not a number"
    if lo > hi:
        return f"range {lo:g} {hi:g} has its minimum above its maximum"
    return None


def _spread(points) -> float:
    """RMS distance (m) of points (K, 3) from their centroid."""
    return float(np.sqrt(((points - points.mean(axis=0)) ** 2).sum(axis=1).mean()))


def marker_cloud_ratio(model, trial) -> tuple[float, int] | None:
    """Median over frames of the trial's marker-cloud spread, divided by the same markers' spread
    on the model in its default pose; and the number of markers compared. None when fewer than
    three markers are shared."""
    shared = [n for n in model.marker_names if n in trial.names]
    if len(shared) < 3:
        return None
    model_x = model.marker_positions(np.array([model.default_q]))[0][[model.marker_index(n) for n in shared]]
    x = trial.positions[:: max(1, trial.n_frames // 200), [trial.names.index(n) for n in shared]]
    present = ~np.isnan(x).any(axis=2)  # (F, K)
    count = present.sum(axis=1)
    x, present, count = x[count >= 3], present[count >= 3], count[count >= 3]
    x = np.where(present[..., None], x, 0.0)
    offset = x - (x.sum(axis=1) / count[:, None])[:, None]
    spreads = np.sqrt(np.where(present, (offset**2).sum(axis=2), 0.0).sum(axis=1) / count)
    reference = _spread(model_x)
    if not spreads.size or reference <= 0:
        return None
    return median(spreads) / reference, len(shared)


def marker_units_problem(model, trial) -> tuple[str | None, str | None]:
    """(error, warning) about the size of the trial's marker cloud against the model's: a factor of
    ~10, 100 or 1000 is a unit mistake (the file's units header is wrong); a factor beyond
    `SIZE_RATIO_WARN` is a warning (wrong model, or a very different subject)."""
    found = marker_cloud_ratio(model, trial)
    if found is None:
        return None, None
    ratio, n = found
    units = trial.metadata.get("units", "?")
    where = f"the markers ({n} shared with model '{model.name}') spread {ratio:.4g} times as far as the model's"
    if ratio > UNIT_RATIO_LIMIT or ratio < 1 / UNIT_RATIO_LIMIT:
        power = int(np.round(np.log10(ratio)))
        guess = {3: "the values look 1000x too large: the file may be in mm while it says m",
                 -3: "the values look 1000x too small: the file may be in metres while it says mm",
                 1: "the values look 10x too large (cm read as mm?)", -1: "the values look 10x too small (mm vs cm?)",
                 2: "the values look 100x too large (m vs cm?)", -2: "the values look 100x too small (cm vs m?)"}
        hint = guess.get(power, "the model and the trial cannot describe the same subject")
        return f"{where}: wrong units (the file says Units={units}; {hint})", None
    if ratio > SIZE_RATIO_WARN or ratio < 1 / SIZE_RATIO_WARN:
        return None, f"{where}: check that the model fits this subject and the units ({units})"
    return None, None


def check_trial_size(model, trial) -> None:
    """MocapFormatError when the trial's markers are in the wrong units for the model (see
    `marker_units_problem`); a warning when their size is merely unusual."""
    error, warning = marker_units_problem(model, trial)
    if error:
        raise MocapFormatError(trial.source, error)
    if warning:
        warnings.warn(f"{trial.source}: {warning}", OsimcalWarning, stacklevel=3)


CALIBRATION_OPTION_RULES = {
    # option: (integer?, lowest, highest, lowest excluded?)
    "frames": (True, 1, 100_000, False),
    "seed": (True, 0, 2**32 - 1, False),
    "bootstrap": (True, 0, 10_000, False),
    "max_displacement": (False, 0.0, 1.0, False),
    "isotropy": (False, 0.0, 1.0, False),
    "tolerance": (False, 0.0, 1.0, True),
    "max_iterations": (True, 1, 1000, False),
    "static_frames": (True, 0, 100_000, False),
    "polish_frames": (True, 0, 100_000, False),
}
"""Allowed values of the numeric calibration options (options a version lacks are skipped)."""


def check_options(options, rules: dict = CALIBRATION_OPTION_RULES) -> None:
    """ConfigError naming the first option of `options` (a dataclass) outside its rule, a single
    bootstrap resample, a factor bound pair that is not 0 < low <= 1 <= high <= 10, a marker weight
    that is not finite >= 0, or
    a marker-class prior SD that is not a positive number of metres for a known class."""
    for name, (integer, lo, hi, open_lo) in rules.items():
        if hasattr(options, name):
            number(getattr(options, name), f"option {name}", lo=lo, hi=hi, integer=integer, open_lo=open_lo)
    if getattr(options, "bootstrap", 0) == 1:
        raise ConfigError("option bootstrap: 1 resample has no spread to give an interval; use 0 (none) or at least 2 "
                          "(20 or more for usable intervals)")
    bounds = getattr(options, "factor_bounds", None)
    if bounds is not None:
        try:
            low, high = (number(b, "option factor_bounds") for b in bounds)
        except (TypeError, ValueError):
            raise ConfigError(f"option factor_bounds must be two numbers, got {bounds!r}") from None
        if not 0 < low <= 1 <= high <= 10:
            raise ConfigError(f"option factor_bounds ({low:g}, {high:g}) must satisfy 0 < low <= 1 <= high <= 10 "
                              "(factors relative to the uniformly scaled model)")
    for marker, weight in (getattr(options, "weights", None) or {}).items():
        number(weight, f"weight of marker {marker}", lo=0.0, hi=1e12)
    _check_class_sigma(getattr(options, "class_sigma", None))


def _check_class_sigma(table) -> None:
    """ConfigError for a marker-class prior SD (`CalibrationOptions.class_sigma`) of an unknown
    class or that is not a plausible SD in metres (`osimcal.calibration.priors.check_sigma`)."""
    if not table:
        return
    from .calibration.priors import CLASSES, check_sigma  # noqa: PLC0415  (calibration imports this module)

    for cls, sigma in table.items():
        if cls not in CLASSES:
            raise ConfigError(f"option class_sigma: '{cls}={sigma}': classes are {', '.join(CLASSES)}, each SD a positive number of metres")
        check_sigma(sigma, f"option class_sigma: '{cls}={sigma}'", f"class {cls}")
