"""An output folder that holds one run: a run never writes into a non-empty folder unless told
to replace it (``--overwrite``), and then the previous run is replaced, only once the new one has
finished. Replacing removes only what the previous run wrote (the folder's `MANIFEST`, or for a
run without one its files by name, `RUN_PATTERNS`); anything else (a lab's notes beside the
results) is kept in the new run's folder and named in a warning.

`claim_output_folder` takes the folder when the run starts (a lock file made with O_EXCL, so
that of two runs started together into one folder the second is refused) and yields a staging
folder beside it (same parent, so paths relative to it are those of the target). When the block
succeeds the staging folder takes the target's place and the previous run is deleted; when it
fails the staging folder is deleted and the target is left as it was. Commands that write files
rather than a folder follow the same rule (`check_new_files`): an existing output is replaced only
with ``--overwrite``.
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import os
import shutil
import warnings
from pathlib import Path

from . import janitor
from .atomic import refuse_overwrite_input
from .errors import ConfigError, OsimcalWarning

__all__ = ["claim_output_folder", "check_new_files", "RUN_MARKERS", "MANIFEST", "LOCK", "CLI", "API"]

#: files that show a folder holds an osimcal run (itself or one level down, as --cross writes)
RUN_MARKERS = ("calibration.json", "setup_calibrate.xml", "calibration_failed.txt", "report.md")
#: the list of the entries (files and folders at the top) a run wrote, written last into its folder
MANIFEST = "osimcal_run.json"
#: made when a run takes a folder, removed when it ends
LOCK = ".osimcal_run.lock"
#: names a run wrote, for a folder without a MANIFEST (a run of an older version)
RUN_PATTERNS = (*RUN_MARKERS, "report*", "*_ik.mot", "*_marker_errors.sto", "*_calibrated.osim", "Geometry", MANIFEST)


def _is_run(folder: Path) -> bool:
    places = [folder, *(p for p in folder.iterdir() if p.is_dir())]
    return any((place / name).is_file() for place in places for name in RUN_MARKERS)


def _inside(path, folder: Path) -> bool:
    try:
        Path(path).resolve().relative_to(folder)
    except ValueError:
        return False
    return True


CLI = ("choose another folder with -o", "--overwrite")
"""How a refusal tells the user out: the command line's words (`API`: the Python API's)."""
API = ("choose another folder", "overwrite=True")


def check_output_folder(folder, *, overwrite: bool = False, inputs=(), words=CLI) -> None:
    """Raise ConfigError unless `folder` may receive a new run (see the module docstring); `words`:
    the way out the messages name (`CLI` or `API`)."""
    another, flag = words
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"output folder {folder} is a file")
    if not folder.is_dir() or not any(folder.iterdir()):
        return
    if (folder / LOCK).exists():
        raise _taken(folder)
    if not overwrite:
        raise ConfigError(f"output folder {folder} is not empty (a previous run?): {another}, "
                          f"or pass {flag} to replace the previous run (files it did not write are kept)")
    if not _is_run(folder):
        raise ConfigError(f"output folder {folder} is not empty and holds no osimcal run (no {' / '.join(RUN_MARKERS)}): "
                          f"{flag} replaces only a previous run; {another}")
    previous = [(folder / name).resolve() for name in _previous_run(folder)]
    inside = [str(p) for p in inputs if p is not None and any(_inside(p, entry) for entry in previous)]
    if inside:
        raise ConfigError(f"{flag} would delete or replace inputs of this run that the previous run wrote into {folder}: "
                          f"{', '.join(inside)}; an input is never overwritten: {another} for the new run "
                          "(a setup read from there keeps its paths, relative to its own folder), or move them out first")


def check_new_files(paths, *, overwrite: bool = False, inputs=(), words=CLI) -> None:
    """The same policy for a command that writes files (ik, fk, scale, convert): ConfigError
    naming the output files of `paths` (None entries ignored) that exist already, unless
    `overwrite`; an output that is one of `inputs` or a folder is refused even then. Call it
    before any work, so that a refusal touches nothing."""
    paths = [Path(p) for p in paths if p is not None]
    for path in paths:
        refuse_overwrite_input(path, inputs)
        if path.is_dir():
            raise ConfigError(f"output {path} is a folder: name a file")
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        more = f" (and {', '.join(existing[1:])})" if existing[1:] else ""
        raise ConfigError(f"output {existing[0]}{more} exists already: choose another name, or pass {words[1]} to replace it")


def _previous_run(folder: Path) -> set:
    """Names of the top-level entries of `folder` that its previous run wrote."""
    try:
        listed = set(json.loads((folder / MANIFEST).read_text(encoding="utf-8"))["entries"])
    except (OSError, ValueError, KeyError, TypeError):
        listed = set()  # a run of an older version: its files by name
    return listed | {p.name for p in folder.iterdir() if any(fnmatch.fnmatch(p.name, pat) for pat in RUN_PATTERNS)
                     or (p.is_dir() and any((p / m).is_file() for m in RUN_MARKERS))}  # with the report written after it


def _lock(folder: Path) -> tuple[Path, bool]:
    """Take `folder` for this run: (the lock file, whether the folder was made here); ConfigError
    when another run holds it."""
    made = False
    try:
        folder.mkdir()
        made = True
        janitor.register(folder)  # a run killed before its end leaves no folder it made
    except FileExistsError:
        pass
    except (FileNotFoundError, NotADirectoryError):
        raise ConfigError(f"output folder {folder}: {folder.parent} cannot be a folder (a file of that name is on the way)") from None
    lock = folder / LOCK
    janitor.register(lock)
    try:
        os.close(os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
    except FileExistsError:
        janitor.release(lock)
        if made:
            janitor.release(folder)
        raise _taken(folder) from None
    return lock, made


def _taken(folder: Path) -> ConfigError:
    return ConfigError(f"output folder {folder} is taken by another osimcal run (its {LOCK} exists): wait for it or "
                       f"choose another folder with -o (if no run is going on, remove {folder / LOCK})")


def _unlock(folder: Path, lock: Path, made: bool) -> None:
    """Undo `_lock` after a failed run: the lock goes, and the folder if it was made here and is empty."""
    with contextlib.suppress(OSError):
        lock.unlink()
    janitor.release(lock)
    if made:
        with contextlib.suppress(OSError):
            folder.rmdir()
        janitor.release(folder)


def _keep_others(folder: Path, staging: Path) -> list[str]:
    """Move what is in `folder` and was not written by its previous run (nor by this one) into
    `staging`; returns the names moved."""
    ours = _previous_run(folder) | {LOCK}
    kept = []
    for entry in sorted(folder.iterdir()):
        if entry.name not in ours and not (staging / entry.name).exists():
            entry.replace(staging / entry.name)
            kept.append(entry.name)
    return kept


@contextlib.contextmanager
def claim_output_folder(folder, *, overwrite: bool = False, inputs=(), words=CLI):
    """Context manager: a staging folder for a new run of `folder` (checked by `check_output_folder`),
    put in `folder`'s place when the block succeeds, with what the previous run did not write
    kept. `inputs` (paths read by the run, its setup file too) must not be entries of the previous
    run (they would be deleted or replaced); files the previous run did not write are kept."""
    folder = Path(folder)
    check_output_folder(folder, overwrite=overwrite, inputs=inputs, words=words)
    parent = folder.parent if str(folder.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ConfigError(f"output folder {folder}: {parent} cannot be a folder (a file of that name is on the way)") from None
    lock, made = _lock(folder)
    if not overwrite and any(p.name != LOCK for p in folder.iterdir()):  # filled since the check: another run's
        _unlock(folder, lock, made)
        check_output_folder(folder, overwrite=overwrite, inputs=inputs, words=words)
    try:
        staging = Path(janitor.create_temporary(parent, f".{folder.name}.", ".new", folder=True)[1])  # removed even if killed
    except BaseException:
        _unlock(folder, lock, made)
        raise
    try:
        yield staging
        entries = sorted(p.name for p in staging.iterdir())
        with open(staging / MANIFEST, "w", encoding="utf-8") as handle:
            json.dump({"entries": entries}, handle, indent=1)
        kept = _keep_others(folder, staging)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        janitor.release(staging)
        _unlock(folder, lock, made)
        raise
    old = Path(janitor.create_temporary(parent, f".{folder.name}.", ".old", folder=True)[1])
    janitor.register_restore(old / folder.name, folder)  # put back if killed before the swap ends
    folder.replace(old / folder.name)
    staging.replace(folder)
    janitor.release(staging)
    shutil.rmtree(old, ignore_errors=True)
    for path in (old / folder.name, old, lock, folder):
        janitor.release(path)
    if kept:
        warnings.warn(f"kept in {folder} (not written by osimcal's previous run there): {', '.join(kept)}",
                      OsimcalWarning, stacklevel=3)
