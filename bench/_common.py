"""Shared bits of the benchmark scripts: where the shared data is, timing, printing ratios."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("OSIMCAL_SHARED_DATA", REPO.parent / "shared" / "data"))
sys.path.insert(0, str(REPO))


def require_data(*parts) -> Path:
    path = DATA.joinpath(*parts)
    if not path.exists():
        sys.exit(f"shared data not found: {path} (set OSIMCAL_SHARED_DATA)")
    return path


def best_of(fn, repeats: int = 3):
    """(best wall time in s, last result) over `repeats` runs."""
    best, result = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t)
    return best, result


class silenced_stdout:
    """Silence the C-level standard output (OpenSim's tools print model summaries there)."""

    def __enter__(self):
        sys.stdout.flush()
        self._saved = os.dup(1)
        self._null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(self._null, 1)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        os.dup2(self._saved, 1)
        os.close(self._saved)
        os.close(self._null)
        return False


def quiet_opensim():
    import opensim

    opensim.Logger.removeFileSink()
    opensim.Logger.setLevelString("error")
    return opensim


def report(label: str, n: int, ours_s: float, theirs_s: float, unit: str = "frames") -> None:
    print(f"{label}: osimcal {n / ours_s:12.0f} {unit}/s ({ours_s * 1e3:8.1f} ms) | "
          f"OpenSim {n / theirs_s:10.0f} {unit}/s ({theirs_s * 1e3:8.1f} ms) | ratio {theirs_s / ours_s:6.1f}x")
