"""Small readers of OpenSim XML values (lxml elements): numbers, booleans, names.

OpenSim writes values as whitespace-separated text that may be padded (``<location> 1 0 0 </location>``)
and interleaves comments with elements; these helpers skip comments and name the file and line in
every error.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..errors import OsimcalWarning, OsimParseError, did_you_mean
from ..validate import bad_range

__all__ = ["elements", "child", "text_of", "floats_of", "float_of", "range_of", "bool_of", "describe", "check_known"]


def elements(parent):
    """Child elements of `parent`, skipping comments and processing instructions."""
    if parent is None:
        return []
    return [c for c in parent if isinstance(c.tag, str)]


def child(parent, tag: str):
    """First child element with this tag, or None."""
    if parent is None:
        return None
    return next(parent.iterchildren(tag), None)


def describe(element) -> str:
    """`<Tag name="...">` for error messages."""
    name = element.get("name")
    return f"<{element.tag} name=\"{name}\">" if name is not None else f"<{element.tag}>"


def check_known(parent, known, path, *, retired=(), where: str | None = None) -> None:
    """OsimParseError naming the line of the first child element of `parent` whose tag is not in
    `known` (the closest known name suggested): a misspelt setting would otherwise be ignored.
    retired : tags older versions wrote, read with a warning and ignored; where : where the
    elements are listed (default: the list itself)."""
    for el in elements(parent):
        if el.tag in known:
            continue
        if el.tag in retired:
            warnings.warn(f"{path}:{el.sourceline}: <{el.tag}> is no longer used, ignored", OsimcalWarning, stacklevel=3)
            continue
        listed = where or f"known: {', '.join(sorted(known))}"
        raise OsimParseError(path, f"unknown element <{el.tag}> in {describe(parent)}{did_you_mean(el.tag, known)}; {listed}",
                             el.sourceline)


def text_of(parent, tag: str, default: str | None = None) -> str | None:
    """Stripped text of the child `tag`, or `default` when absent or empty."""
    c = child(parent, tag)
    if c is None or c.text is None or not c.text.strip():
        return default
    return c.text.strip()


def floats_of(parent, tag: str, n: int | None, default, path, *, allow_inf: bool = False) -> np.ndarray:
    """The child `tag` as a float array (of length n when n is given), or `default`; NaN (and inf,
    unless `allow_inf`) is an error naming the element."""
    c = child(parent, tag)
    if c is None or c.text is None or not c.text.strip():
        if default is None:
            raise OsimParseError(path, f"{describe(parent)} has no <{tag}>", parent.sourceline)
        return np.array(default, dtype=float)
    try:
        values = [float(v) for v in c.text.split()]
    except ValueError:
        raise OsimParseError(path, f"{describe(parent)} <{tag}> is not numeric: '{c.text.strip()}'", c.sourceline) from None
    if n is not None and len(values) != n:
        raise OsimParseError(path, f"{describe(parent)} <{tag}> needs {n} numbers, has {len(values)}", c.sourceline)
    if not all(map(math.isfinite, values)) and (not allow_inf or any(map(math.isnan, values))):
        raise OsimParseError(path, f"{describe(parent)} <{tag}> is not finite: '{c.text.strip()[:60]}'", c.sourceline)
    return np.array(values, dtype=float)


def float_of(parent, tag: str, default: float | None, path, *, allow_inf: bool = False) -> float:
    """The child `tag` as one float, or `default`."""
    return float(floats_of(parent, tag, 1, None if default is None else [default], path, allow_inf=allow_inf)[0])


def range_of(parent, tag: str, path) -> tuple | None:
    """The child `tag` as a (start, end) pair with start <= end (-inf/inf allowed), or None when absent."""
    if text_of(parent, tag) is None:
        return None
    values = floats_of(parent, tag, 2, None, path, allow_inf=True)
    problem = bad_range(values[0], values[1])
    if problem:
        raise OsimParseError(path, f"{describe(parent)} <{tag}>: {problem}", child(parent, tag).sourceline)
    return float(values[0]), float(values[1])


def bool_of(parent, tag: str, default: bool, path) -> bool:
    """The child `tag` as a boolean ('true'/'false', case-insensitive)."""
    value = text_of(parent, tag)
    if value is None:
        return default
    low = value.lower()
    if low in ("true", "1"):
        return True
    if low in ("false", "0"):
        return False
    raise OsimParseError(path, f"{describe(parent)} <{tag}> is not a boolean: '{value}'", child(parent, tag).sourceline)
