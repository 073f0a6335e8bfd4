"""An output folder that holds one run: a run never writes into a non-empty folder unless told
to replace it (``--overwrite``), and then the previous run is replaced as a whole, only once the
new one has finished. Commands that write files rather than a folder follow the same rule
(`check_new_files`): an existing output is replaced only with ``--overwrite``.

`claim_output_folder` yields a staging folder beside the target (same parent, so paths relative
to it are those of the target). When the block succeeds the staging folder takes the target's
place and the previous run is deleted; when it fails the staging folder is deleted and the
target is left as it was.
"""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path

from . import janitor
from .atomic import refuse_overwrite_input
from .errors import ConfigError

__all__ = ["claim_output_folder", "check_new_files", "RUN_MARKERS"]

#: files that show a folder holds an osimcal run (itself or one level down, as --cross writes)
RUN_MARKERS = ("calibration.json", "setup_calibrate.xml", "calibration_failed.txt", "report.md")


def _is_run(folder: Path) -> bool:
    places = [folder, *(p for p in folder.iterdir() if p.is_dir())]
    return any((place / name).is_file() for place in places for name in RUN_MARKERS)


def _inside(path, folder: Path) -> bool:
    try:
        Path(path).resolve().relative_to(folder)
    except ValueError:
        return False
    return True


def check_output_folder(folder, *, overwrite: bool = False, inputs=()) -> None:
    """Raise ConfigError unless `folder` may receive a new run (see the module docstring)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"output folder {folder} is a file")
    if not folder.is_dir() or not any(folder.iterdir()):
        return
    if not overwrite:
        raise ConfigError(f"output folder {folder} is not empty (a previous run?): choose another folder with -o, "
                          "or pass --overwrite to replace the whole previous run")
    if not _is_run(folder):
        raise ConfigError(f"output folder {folder} is not empty and holds no osimcal run (no {' / '.join(RUN_MARKERS)}): "
                          "--overwrite replaces only a previous run; choose another folder with -o")
    resolved = folder.resolve()
    inside = [str(p) for p in inputs if p is not None and _inside(p, resolved)]
    if inside:
        raise ConfigError(f"--overwrite would delete inputs of this run inside {folder}: {', '.join(inside)}; "
                          "move them out first or choose another folder with -o")


def check_new_files(paths, *, overwrite: bool = False, inputs=()) -> None:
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
        raise ConfigError(f"output {existing[0]}{more} exists already: choose another name, or pass --overwrite to replace it")


@contextlib.contextmanager
def claim_output_folder(folder, *, overwrite: bool = False, inputs=()):
    """Context manager: a staging folder for a new run of `folder` (checked by `check_output_folder`),
    put in `folder`'s place when the block succeeds. `inputs` (paths read by the run) must not
    lie inside a folder being replaced. Setup files read from the old folder are inputs too: read
    them before (they are in memory when the old folder goes)."""
    folder = Path(folder)
    check_output_folder(folder, overwrite=overwrite, inputs=inputs)
    parent = folder.parent if str(folder.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ConfigError(f"output folder {folder}: {parent} cannot be a folder (a file of that name is on the way)") from None
    staging = Path(janitor.create_temporary(parent, f".{folder.name}.", ".new", folder=True)[1])  # removed even if killed
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        janitor.release(staging)
        raise
    old = None
    if folder.exists():
        old = Path(janitor.create_temporary(parent, f".{folder.name}.", ".old", folder=True)[1])
        janitor.register_restore(old / folder.name, folder)  # put back if killed before the swap ends
        folder.replace(old / folder.name)
    staging.replace(folder)
    janitor.release(staging)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
        janitor.release(old / folder.name)
        janitor.release(old)
