"""Helpers of the report tests: independent readers of the output files (plain text parsing,
not osimcal's readers), trial splitting, and fast calibrations for the CLI."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

import osimcal.calibration.run as run_module
import osimcal.report.cross as cross_module
from osimcal.mocap import read_markers, write_trc

FIXED = ("time", "total_squared_error", "marker_error_RMS", "marker_error_max", "failed")


def read_sto(path) -> tuple[list, np.ndarray]:
    """(column names, (N, C) values) of a .sto/.mot, parsed as text."""
    lines = Path(path).read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
    names = lines[end + 1].split("\t")
    return names, np.array([[float(v) for v in line.split()] for line in lines[end + 2:] if line.strip()])


def sto_samples(path) -> dict:
    """Every marker distance (m) of the frames not failed, pooled and per marker."""
    names, data = read_sto(path)
    keep = data[:, names.index("failed")] < 0.5
    markers = {n: data[keep, i] for i, n in enumerate(names) if n not in FIXED}
    pooled = np.concatenate(list(markers.values()))
    return {"all": pooled[np.isfinite(pooled)], "frames": len(data), "failed": int((~keep).sum()),
            "markers": {n: v[np.isfinite(v)] for n, v in markers.items()}}


def read_csv(path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def hip_width(osim) -> float:
    """Distance (m) between the hip_r and hip_l centres, from the .osim's parent offset frames."""
    root = etree.parse(str(osim)).getroot()

    def centre(joint):
        j = root.find(f".//*[@name='{joint}']")
        frame = j.find(f"frames/PhysicalOffsetFrame[@name='{j.findtext('socket_parent_frame')}']")
        return np.array(frame.findtext("translation").split(), dtype=float)

    return float(np.linalg.norm(centre("hip_r") - centre("hip_l")))


def split_trial(source, folder: Path, parts: int, stem: str = "part") -> list[Path]:
    """Cut a trial into `parts` consecutive pieces of equal duration, written as .trc (lab axes kept)."""
    trial = read_markers(source)
    edges = np.linspace(trial.times[0], trial.times[-1], parts + 1)
    step = float(np.median(np.diff(trial.times)))
    paths = []
    for i in range(parts):
        path = folder / f"{stem}{i + 1}.trc"
        write_trc(path, trial.between(edges[i], edges[i + 1] - (0.5 * step if i < parts - 1 else 0.0)))
        paths.append(path)
    return paths


@contextlib.contextmanager
def fast_calibrations(**options):
    """Make the CLI's calibrations fast (2 iterations, no polish by default): the report's
    numbers are recomputed from the files, whatever the calibration found."""
    options = {"max_iterations": 2, "polish_frames": 0, **options}
    real = run_module.run_setup

    def fast(setup, outdir=None, progress=None, **kw):
        return real(dataclasses.replace(setup, options=dataclasses.replace(setup.options, **options)), outdir, progress, **kw)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(run_module, "run_setup", fast)
        patch.setattr(cross_module, "run_setup", fast)
        yield
