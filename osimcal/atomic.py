"""Atomic file output: write to a temporary file beside the target, then rename.

An interrupted run never leaves a half-written file, and an input file is never overwritten.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from .errors import ConfigError

__all__ = ["atomic_write", "refuse_overwrite_input"]


def refuse_overwrite_input(output, inputs) -> None:
    """Raise ConfigError if `output` is the same file as any of `inputs` (None entries ignored)."""
    out = Path(output).resolve()
    for path in inputs:
        if path is None:
            continue
        p = Path(path)
        if p.resolve() == out or (p.exists() and out.exists() and os.path.samefile(p, out)):
            raise ConfigError(f"output {output} would overwrite the input {path}; choose another name")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(path, mode: str = "w", *, inputs=(), encoding: str | None = "utf-8", newline: str | None = None):
    """Open a temporary file for writing that replaces `path` only when the block succeeds.

    Parameters
    ----------
    path : target file.
    mode : "w" (text) or "wb" (binary).
    inputs : paths the caller read from; writing onto one of them is refused.
    """
    path = Path(path)
    refuse_overwrite_input(path, inputs)
    directory = path.parent if str(path.parent) else Path(".")
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        if "b" in mode:
            handle = os.fdopen(fd, mode)
        else:
            handle = os.fdopen(fd, mode, encoding=encoding, newline=newline)
        with handle:
            yield handle
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
