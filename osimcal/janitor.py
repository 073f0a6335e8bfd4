"""Temporary files removed on every exit path, even when the process is killed with SIGKILL.

A run that is killed cannot clean up after itself, so `cleanup_on_death` forks a small janitor
process first. The run tells it, through a pipe, each temporary path it creates (`register`) and
each it has renamed into place or removed (`release`). When the pipe closes (the run ended, however
it ended) the janitor removes what is still registered, and puts back what a run had moved aside
(`register_restore`: a previous output folder being replaced), then exits.

Temporary files and folders are made by `create_temporary`, which registers each name before it
exists: a kill between the creation and the registration would otherwise leave it behind.

Outside `cleanup_on_death` (the library called from Python) `register` and `release` do nothing:
temporary files are then removed by the ``finally`` blocks of the writers, as on any normal exit.
"""

from __future__ import annotations

import contextlib
import os
import signal

__all__ = ["cleanup_on_death", "create_temporary", "register", "register_restore", "release"]

_PIPE = None  # write end of the janitor's pipe, while cleanup_on_death is active


def _send(line: str) -> None:
    if _PIPE is not None:
        os.write(_PIPE, (line.replace("\n", " ") + "\n").encode("utf-8", "surrogateescape"))


def register(path) -> None:
    """`path` (a file or a folder) is temporary: remove it if the run ends before `release`."""
    _send(f"remove\t{os.path.abspath(path)}")


def register_restore(moved, original) -> None:
    """`moved` was `original`: if the run ends before `release(moved)` and `original` is missing,
    move it back; otherwise remove it."""
    _send(f"restore\t{os.path.abspath(moved)}\t{os.path.abspath(original)}")


def release(path) -> None:
    """`path` is no longer temporary (renamed into place, or removed)."""
    _send(f"release\t{os.path.abspath(path)}")


def create_temporary(directory, prefix: str, suffix: str, *, folder: bool = False):
    """A new file (open for writing: returns ``(fd, path)``) or folder (``folder=True``: returns
    ``(None, path)``) named `prefix` + random + `suffix` in `directory`, registered before it
    is created. OSError as from os.open / os.mkdir (a read-only folder, a name too long)."""
    directory = os.path.abspath(directory)
    while True:
        path = os.path.join(directory, f"{prefix}{os.urandom(8).hex()}{suffix}")
        register(path)
        try:
            if folder:
                os.mkdir(path, 0o700)
                return None, path
            flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0) | getattr(os, "O_NOFOLLOW", 0)
            return os.open(path, flags, 0o600), path  # the flags of tempfile.mkstemp
        except FileExistsError:  # another file took the name (64 random bits: never in practice)
            release(path)
        except BaseException:
            release(path)
            raise


def _remove(path: str) -> None:
    if os.path.isdir(path) and not os.path.islink(path):
        import shutil  # noqa: PLC0415 (on use: with bz2 and lzma, 5 ms of every command's start-up)

        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            os.unlink(path)


def _clean(pending: dict) -> None:
    """Restorations first (a moved folder may sit inside a temporary one), then removals."""
    for path, original in sorted(pending.items(), key=lambda item: item[1] is None):
        if original is not None and os.path.exists(path) and not os.path.exists(original):
            with contextlib.suppress(OSError):
                os.replace(path, original)
                continue
        _remove(path)


def _serve(read_fd: int) -> None:
    """The janitor: follow the run's messages until the pipe closes, then clean up."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGPIPE):
        signal.signal(sig, signal.SIG_IGN)  # outlive the run's terminal and its Ctrl-C
    pending, buffer = {}, b""
    while True:
        chunk = os.read(read_fd, 65536)
        if not chunk:
            break
        buffer += chunk
        *lines, buffer = buffer.split(b"\n")
        for line in lines:
            kind, *paths = line.decode("utf-8", "surrogateescape").split("\t")
            if kind == "remove":
                pending[paths[0]] = None
            elif kind == "restore":
                pending[paths[0]] = paths[1]
            else:
                pending.pop(paths[0], None)
    _clean(pending)


@contextlib.contextmanager
def cleanup_on_death():
    """Within the block, registered temporary paths are removed when the process ends, however
    it ends (POSIX; elsewhere the block only runs)."""
    global _PIPE  # noqa: PLW0603 (one janitor per process, for the command being run)
    if _PIPE is not None or not hasattr(os, "fork"):
        yield
        return
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the janitor
        os.close(write_fd)
        try:
            _serve(read_fd)
        finally:
            os._exit(0)
    os.close(read_fd)
    _PIPE = write_fd
    try:
        yield
    finally:
        _PIPE = None
        os.close(write_fd)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)
