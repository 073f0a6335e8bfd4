"""Shared bits of the benchmark scripts: where the shared data is, timing, printing ratios."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("OSIMCAL_SHARED_DATA", REPO.parent / "shared" / "data"))
sys.path.insert(0, str(REPO))

from tests.truth.opensim_io import opensim as quiet_opensim  # noqa: E402 (the opensim module, quiet)
from tests.truth.opensim_io import quiet_stdout as silenced_stdout  # noqa: E402 (C-level stdout silenced: OpenSim prints there)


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


def report(label: str, n: int, ours_s: float, theirs_s: float, unit: str = "frames") -> None:
    print(f"{label}: osimcal {n / ours_s:12.0f} {unit}/s ({ours_s * 1e3:8.1f} ms) | "
          f"OpenSim {n / theirs_s:10.0f} {unit}/s ({theirs_s * 1e3:8.1f} ms) | ratio {theirs_s / ours_s:6.1f}x")
