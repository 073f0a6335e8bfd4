"""Where the report's time goes: CPU seconds of each figure of `write_report` on the gait2392 job's
output folder (the job `bench/calibrate.py` times the whole command of), fastest of three reports
after the command's own (which pays matplotlib's imports and font caches, once per command).
The whole command against OpenSim's Scale + IK is bench/calibrate.py's.
Run: python bench/report.py
"""

from __future__ import annotations

import contextlib
import functools
import io
import tempfile
import time
import warnings
from pathlib import Path

from _common import require_data

from osimcal.cli import main as cli
from osimcal.errors import OsimcalWarning
from osimcal.report import plots, write_report

FIGURES = ["lengths_plot", "trial_bars", "error_time", "convergence", "marker_bars", "cross_heatmap"]


def _timed(calls: list, name: str, fn):
    @functools.wraps(fn)
    def timed(*args, **kwargs):
        start = time.process_time()
        out = fn(*args, **kwargs)
        calls.append((name, time.process_time() - start))
        return out
    return timed


def _job(folder: Path) -> Path:
    data = require_data("gait2392")
    out = folder / "out"
    args = ["-q", "calibrate", str(data / "gait2392_simbody.osim"), str(data / "subject01_walk1.trc"), "--static",
            str(data / "subject01_static.trc"), "--static-range", "1.0", "2.0", "--markers",
            str(data / "gait2392_Scale_MarkerSet.xml"), "--mass", "72.6", "-o", str(out)]
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore", OsimcalWarning)
        cli(args)
    return out


def main(repeat: int = 3) -> None:
    calls = []
    for name in FIGURES:
        setattr(plots, name, _timed(calls, name, getattr(plots, name)))
    plots.JointAngles.png = _timed(calls, "joint angles", plots.JointAngles.png)
    plots.ErrorHeatmaps.png = _timed(calls, "marker-error heat map", plots.ErrorHeatmaps.png)
    with tempfile.TemporaryDirectory() as tmp:
        out = _job(Path(tmp))  # its own report is the first one of this process
        runs = []
        for _ in range(repeat):
            calls.clear()
            start = time.process_time()
            write_report(out)
            runs.append((time.process_time() - start, list(calls)))
    total, figures = min(runs, key=lambda r: r[0])
    print(f"gait2392 subject01 (walk + static): the report, fastest of {repeat} after the command's own: {total:.2f} s CPU")
    for name, seconds in figures:
        print(f"  {name:22s} {seconds:6.3f} s")
    print(f"  {'figures':22s} {sum(s for _, s in figures):6.3f} s; the rest (reading, tables, 3D view, HTML) "
          f"{total - sum(s for _, s in figures):.3f} s")


if __name__ == "__main__":
    main()
