"""The per-trial figures drawn on one reused figure (JointAngles, ErrorHeatmaps) give the image a
new figure gives for that trial: nothing of the trial before is left in it. Synthetic motions on
the shipped whole-body model; no ../shared needed."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from osimcal.model import load_model
from osimcal.report import plots
from osimcal.report.results import TrialErrors

from ..conftest import REPO

pytest.importorskip("matplotlib")

DPI = plots._DPI


def _pixels(png: bytes) -> np.ndarray:
    from matplotlib.image import imread

    assert png.startswith(b"\x89PNG")
    return imread(io.BytesIO(png), format="png")


def _same_image(a: bytes, b: bytes) -> bool:
    x, y = _pixels(a), _pixels(b)
    return x.shape == y.shape and float(np.abs(x - y).max()) < 1e-6


def _motion(model, frames: int, seed: int):
    """(times (N,) s, q (N, C)): smooth coordinates within ±0.5 rad / ±0.05 m of the default pose."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.2, 0.2 + frames / 100, frames)
    phase = rng.uniform(0, 2 * np.pi, len(model.coordinates))
    return t, np.asarray(model.default_q) + 0.5 * np.sin(2 * np.pi * t[:, None] + phase) * rng.uniform(0.1, 1, len(phase))


@pytest.fixture(scope="module")
def model():
    return load_model(REPO / "models" / "osim" / "wholebody.osim")


def test_joint_angles_redrawn_for_a_trial_match_a_new_figure(model):
    first, second = _motion(model, 300, 1), _motion(model, 120, 2)
    reused = plots.JointAngles(model)
    a = reused.png(*first, "joint angles: a")
    b = reused.png(*second, "joint angles: b")
    fresh = plots.JointAngles(model).png(*second, "joint angles: b")
    assert _same_image(b, fresh), "the redrawn figure differs from a new one of the same trial"
    assert not _same_image(a, b)
    rows = -(-len(plots._joint_panels(model)) // 4)
    assert _pixels(b).shape[:2] == (round(DPI * (0.7 + 1.45 * rows)), round(DPI * (plots._WIDTH + 2)))
    assert plots.JointAngles(model).png(np.zeros(0), np.zeros((0, len(model.coordinates))), "empty") is None


def _errors(names, frames: int, seed: int, top: float = 0.03) -> TrialErrors:
    rng = np.random.default_rng(seed)
    errors = rng.uniform(0.001, top, (frames, len(names)))
    errors[frames // 3, 0] = np.nan  # a missing marker
    failed = np.zeros(frames, bool)
    failed[-2] = True
    return TrialErrors("t", Path("t_marker_errors.sto"), np.arange(frames) / 60.0, tuple(names), errors, failed)


def test_error_heatmaps_redrawn_for_a_trial_match_a_new_figure():
    names = [f"M{i}" for i in range(12)]
    heatmaps = plots.ErrorHeatmaps()
    a = heatmaps.png(_errors(names, 200, 1), "marker error over time: a")
    b = heatmaps.png(_errors(names, 80, 2, top=0.06), "marker error over time: b")  # another colour scale
    assert _same_image(b, plots.ErrorHeatmaps().png(_errors(names, 80, 2, top=0.06), "marker error over time: b"))
    assert not _same_image(a, b)
    fewer = heatmaps.png(_errors(names[:5], 80, 3), "marker error over time: c")  # other rows: a figure of its own
    assert _same_image(fewer, plots.ErrorHeatmaps().png(_errors(names[:5], 80, 3), "marker error over time: c"))
    for png, k in ((b, 12), (fewer, 5)):
        assert _pixels(png).shape[:2] == (round(DPI * (1.0 + 0.13 * k)), round(DPI * plots._WIDTH))
    assert heatmaps.png(None, "none") is None


def test_every_figure_of_a_report_is_a_picture_of_its_size(gait_outdir, tmp_path):
    """Each report_*.png of a gait2392 report decodes as a PNG at 100 dpi, as wide as its figure
    (900 px; 1100 px for the lengths and joint angles), and is not blank."""
    import shutil

    from PIL import Image

    from osimcal.report import write_report

    out = tmp_path / "out"
    shutil.copytree(gait_outdir, out)
    write_report(out)
    pictures = sorted(out.glob("report_*.png"))
    assert len(pictures) >= 5 + 2 * 3, [p.name for p in pictures]  # plots, then angles and heat map of each trial
    for path in pictures:
        with Image.open(path) as image:
            assert image.format == "PNG" and image.info["dpi"] == pytest.approx((DPI, DPI), abs=0.1), path.name
            wide = path.name.startswith(("report_lengths", "report_angles_"))
            assert image.width == round(DPI * (plots._WIDTH + 2 if wide else plots._WIDTH)) and image.height > 2 * DPI, path.name
        pixels = _pixels(path.read_bytes())
        assert float(pixels[..., :3].std()) > 0.05, f"{path.name} is blank"


def test_a_long_trial_draws_each_pixel_columns_lowest_and_highest_sample(model, monkeypatch):
    """A 20000-frame trial: each line keeps a fraction of its samples, exactly samples of the
    motion, with its lowest and highest and its first and last; the image is the one all the
    samples give to within 1 % of its pixels."""
    t, q = _motion(model, 20000, 3)
    q = q + 0.02 * np.random.default_rng(4).standard_normal(q.shape)  # a jagged line: extremes in every pixel column
    angles = plots.JointAngles(model)
    png = angles.png(t, q, "joint angles: long")
    for line, i, to_unit in angles._figure[1]:
        x, y = line.get_data()
        values = to_unit(q[:, i])
        rows = np.searchsorted(t, x)
        assert len(x) < len(t) / 4 and np.array_equal(t[rows], x) and np.array_equal(values[rows], y)
        assert rows[0] == 0 and rows[-1] == len(t) - 1 and y.min() == values.min() and y.max() == values.max()
    monkeypatch.setattr(plots, "_envelope", lambda values, columns: np.arange(len(values)))
    every = plots.JointAngles(model).png(t, q, "joint angles: long")
    differ = np.abs(_pixels(png) - _pixels(every)).max(axis=2) > 0.25
    assert differ.mean() < 0.01, f"{100 * differ.mean():.2f} % of the pixels differ"
