"""Exceptions and warnings raised by osimcal.

Every error names the file, and where known the XML line, the component and the value that is
wrong, so that a user can find the problem without reading our code.
"""

from __future__ import annotations

__all__ = [
    "OsimcalError",
    "OsimParseError",
    "UnsupportedComponentError",
    "MocapFormatError",
    "ConfigError",
    "OsimcalWarning",
    "did_you_mean",
]


def did_you_mean(name: str, known) -> str:
    """" (did you mean 'X'?)" for the name of `known` closest to a misspelt `name`; "" when none is close."""
    import difflib

    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


class OsimcalError(Exception):
    """Base class of every error osimcal raises on purpose."""


def _locate(error: Exception, path, message: str, line: int | None) -> None:
    """Give a file error its path, line and message, and the text "PATH:LINE: message"."""
    error.path = str(path)
    error.line = line
    error.message = message
    where = f"{error.path}:{line}" if line else error.path
    Exception.__init__(error, f"{where}: {message}")


class OsimParseError(OsimcalError, ValueError):
    """A model, marker-set or setup file that cannot be read.

    Parameters
    ----------
    path : file the problem is in.
    message : what is wrong, naming the component.
    line : source line of the offending XML element, when known.
    """

    def __init__(self, path, message: str, line: int | None = None):
        _locate(self, path, message, line)


class UnsupportedComponentError(OsimParseError):
    """A component type osimcal does not model (for example a ScapulothoracicJoint)."""


class MocapFormatError(OsimcalError, ValueError):
    """A motion-capture or motion file (.trc, .c3d, .mot, .sto) that cannot be read."""

    def __init__(self, path, message: str, line: int | None = None):
        _locate(self, path, message, line)


class ConfigError(OsimcalError, ValueError):
    """A bad option value: names the option, the value and what is allowed."""


class OsimcalWarning(UserWarning):
    """A data problem osimcal works around (missing marker, missing mesh, unit guess...)."""
