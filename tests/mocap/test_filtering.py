import warnings

import numpy as np
import pytest
from scipy.signal import butter, filtfilt, sosfreqz

from osimcal.errors import ConfigError, OsimcalWarning
from osimcal.mocap.filtering import butterworth_sos, fill_gaps, lowpass, sampled_runs, valid_runs

RATE = 200.0
T = np.arange(2000) / RATE  # 10 s
INTERIOR = slice(200, -200)  # 1 s from each end


def _amplitude_phase(y, f):
    """Least-squares amplitude and phase of the f-Hz sinusoid in y over the interior."""
    basis = np.column_stack([np.sin(2 * np.pi * f * T[INTERIOR]), np.cos(2 * np.pi * f * T[INTERIOR])])
    s, c = np.linalg.lstsq(basis, y[INTERIOR], rcond=None)[0]
    return np.hypot(s, c), np.arctan2(c, s)


def test_sinusoid_well_below_cutoff_passes_without_lag():
    x = np.sin(2 * np.pi * 1.0 * T)
    y = lowpass(x, RATE, 6.0)
    amplitude, phase = _amplitude_phase(y, 1.0)
    assert abs(amplitude - 1) < 0.01
    assert abs(phase) < 1e-6  # zero lag (a one-pass 4th-order filter would lag ~0.4 rad here)
    assert np.max(np.abs(y - x)[INTERIOR]) < 0.01


@pytest.mark.parametrize("f", [6.0, 8.0, 12.0])
def test_attenuation_matches_forward_backward_gain(f):
    # Forward-backward => steady-state gain |H(f)|^2 of the *designed* 4th-order filter (so -6 dB,
    # gain 0.5, at the cut-off). Edge transients decay with the slowest pole's time constant,
    # 1 / (2 pi 6 Hz sin(pi/8)) ~ 0.07 s; 1 s from the ends they are below 1e-6 of the amplitude,
    # so a relative tolerance of 1e-4 on the gain is ample and still catches an order or cut-off error.
    y = lowpass(np.sin(2 * np.pi * f * T), RATE, 6.0)
    _, h = sosfreqz(butterworth_sos(RATE, 6.0, 4), worN=[f], fs=RATE)
    amplitude, phase = _amplitude_phase(y, f)
    assert amplitude == pytest.approx(abs(h[0]) ** 2, rel=1e-4)
    assert abs(phase) < 1e-5
    if f == 6.0:
        assert amplitude == pytest.approx(0.5, rel=1e-6)


def test_matches_matlab_filtfilt_as_used_by_custom():
    # CusToM: butter(4, fc/(fs/2)) + MATLAB filtfilt = scipy filtfilt(b, a, padtype='odd', padlen=12)
    x = np.cumsum(np.random.default_rng(0).normal(size=203))
    b, a = butter(4, 10.0 / (RATE / 2))
    expected = filtfilt(b, a, x, padtype="odd", padlen=3 * (max(len(a), len(b)) - 1))
    np.testing.assert_allclose(lowpass(x, RATE, 10.0, padlen=12), expected, rtol=0, atol=1e-9 * np.abs(x).max())


def test_default_padding_keeps_edges_accurate():
    x = np.sin(2 * np.pi * 2 * T[:800])
    edge = np.abs(lowpass(x, RATE, 6.0) - x)[-20:].max()
    matlab_edge = np.abs(lowpass(x, RATE, 6.0, padlen=12) - x)[-20:].max()
    assert edge < 0.005 < 0.1 < matlab_edge


def test_gaps_stay_gaps_and_do_not_spread():
    rng = np.random.default_rng(2)
    x = np.sin(2 * np.pi * 2 * T)[:, None] + 0.01 * rng.normal(size=(len(T), 3))
    x[800:850, 1] = np.nan
    x[1990:, 2] = np.nan
    y = lowpass(x, RATE, 6.0)
    np.testing.assert_array_equal(np.isnan(y), np.isnan(x))
    # each run is filtered on its own: changing samples after the gap leaves the run before it alone
    x2 = x.copy()
    x2[850:, 1] += 100.0
    y2 = lowpass(x2, RATE, 6.0)
    np.testing.assert_array_equal(y2[:800, 1], y[:800, 1])
    # and the samples next to the gap are as good as elsewhere (no pull towards NaN/zero)
    assert np.max(np.abs(y[780:800, 1] - np.sin(2 * np.pi * 2 * T[780:800]))) < 0.02
    np.testing.assert_allclose(y[:, 0], lowpass(x[:, 0], RATE, 6.0))  # batched == one by one


def test_short_runs_and_shapes():
    x = np.full(40, np.nan)
    x[3:8] = [1.0, 2.0, 1.5, 2.5, 2.0]  # 5 samples: shorter than the 30-sample padding
    x[20:22] = [4.0, 5.0]  # 2 samples: left as they are
    y = lowpass(x, 100.0, 10.0)
    np.testing.assert_array_equal(np.isnan(y), np.isnan(x))
    np.testing.assert_array_equal(y[20:22], [4.0, 5.0])
    assert np.all(np.isfinite(y[3:8])) and np.ptp(y[3:8]) < np.ptp(x[3:8])
    markers = np.random.default_rng(3).normal(size=(100, 4, 3))
    out = lowpass(markers, 100.0, 10.0)
    assert out.shape == (100, 4, 3)
    np.testing.assert_allclose(out[:, 2, 1], lowpass(markers[:, 2, 1], 100.0, 10.0))


def test_cutoff_is_validated():
    with pytest.raises(ConfigError, match="Nyquist frequency 50 Hz"):
        lowpass(np.zeros(100), 100.0, 60.0)
    with pytest.raises(ConfigError, match="cut-off"):
        lowpass(np.zeros(100), 100.0, 0.0)
    with pytest.raises(ConfigError, match=r"^walk.trc \(100 Hz\): filter cut-off 60 Hz must be between .* Nyquist frequency 50 Hz"):
        lowpass(np.zeros(100), 100.0, 60.0, source="walk.trc")


def test_fill_gaps_recovers_a_smooth_signal_and_keeps_long_and_edge_gaps():
    t = np.arange(500) / 100.0
    truth = np.column_stack([np.sin(2 * np.pi * 0.5 * t), np.cos(2 * np.pi * 0.3 * t)])
    x = truth.copy()
    x[100:108, 0] = np.nan  # 8 frames: filled
    x[300:330, 0] = np.nan  # 30 frames: too long, stays
    x[:5, 1] = np.nan  # leading: stays
    x[495:, 1] = np.nan  # trailing: stays
    y = fill_gaps(x, t, max_gap_frames=10)
    np.testing.assert_allclose(y[100:108, 0], truth[100:108, 0], atol=1e-5)
    assert np.isnan(y[300:330, 0]).all() and np.isnan(y[:5, 1]).all() and np.isnan(y[495:, 1]).all()
    np.testing.assert_array_equal(y[~np.isnan(x)], x[~np.isnan(x)])
    np.testing.assert_array_equal(fill_gaps(x, t, 0), x)
    assert np.isnan(fill_gaps(x, t, 30)[300:330, 0]).sum() == 0


def test_valid_runs():
    assert valid_runs(np.array([1, 1, 0, 1, 0, 0, 1], dtype=bool)) == [(0, 2), (3, 4), (6, 7)]
    assert valid_runs(np.zeros(3, dtype=bool)) == []


def _hole_trial(path):
    """A 60 Hz trial of 2 markers on 0.7 Hz sines (100 mm), rows 60-119 of 180 removed: the time
    column jumps 0.983 -> 2 s and the markers by ~150 mm (qa27 F11). Returns (path, times, truth in m)."""
    from tests.mocap.helpers import trc_text

    keep = np.r_[0:60, 120:180]
    t = np.arange(180)[keep] / 60.0
    wave = 100.0 * np.sin(2 * np.pi * 0.7 * t)
    truth = np.stack([np.column_stack([500 + wave, 1000 + 0.5 * wave, 200 - wave]),
                      np.column_stack([800 - wave, 900 + wave, 300 + 0.2 * wave])], axis=1)  # (N, 2, 3) mm
    rows = ["\t".join([str(i + 1), f"{ti:.6f}", *(f"{v:.6f}" for v in truth[i].ravel())]) for i, ti in enumerate(t)]
    path.write_text(trc_text(["A", "B"], rows, rate=60))
    return path, t, truth / 1000.0


def test_sampled_runs_split_at_a_hole_in_the_time_column_and_say_where():
    t = np.r_[np.arange(60), np.arange(120, 180)] / 60.0
    with pytest.warns(OsimcalWarning, match=r"walk.trc: the time column jumps 0.983333 -> 2 s \(60 frames\) at 60 Hz"):
        assert sampled_runs(t, 60.0, "walk.trc") == [(0, 60), (60, 120)]
    jittered = np.arange(100) / 60.0 + np.random.default_rng(1).uniform(-0.002, 0.002, 100)  # +-0.12 period
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert sampled_runs(jittered, 60.0) == [(0, 100)]


def test_filter_does_not_run_across_a_hole_in_the_time_column(tmp_path):
    """convert --filter and calibrate --filter (prepare_trial) filter each side of the hole on its own:
    the markers stay within 1 mm of their smooth truth (qa27 F11: moved up to 275 mm by the filter
    running across the hole as if it were one 1/60 s step)."""
    from osimcal.calibration.run import prepare_trial
    from osimcal.mocap import convert_trial, read_trc

    path, t, truth = _hole_trial(tmp_path / "hole.trc")
    with pytest.warns(OsimcalWarning, match=r"hole.trc: the time column jumps 0.983333 -> 2 s \(60 frames\)"):
        convert_trial(path, tmp_path / "f.trc", filter_hz=6.0)
    out = read_trc(tmp_path / "f.trc")
    np.testing.assert_allclose(out.times, t, atol=1e-6)
    assert np.abs(out.positions - truth).max() < 1e-3
    with pytest.warns(OsimcalWarning, match="each of the 2 evenly sampled runs is filtered on its own"):
        trial = prepare_trial(path, rotate=None, filter_hz=6.0)
    assert np.abs(trial.positions - truth).max() < 1e-3
    across = lowpass(truth, 60.0, 6.0)  # what both did before: the two sides smeared into each other
    assert np.abs(across - truth).max() > 0.02


def test_gap_filling_does_not_bridge_a_hole_in_the_time_column(tmp_path):
    """convert --fill-gaps: a marker missing in the 2 frames before the hole is not interpolated from
    the frames 1 s later (a gap at the edge of an evenly sampled run stays a gap); a gap inside a run
    is filled from its neighbours."""
    from osimcal.mocap import convert_trial, read_trc

    path, t, truth = _hole_trial(tmp_path / "hole.trc")
    text = path.read_text().splitlines()
    for i in (58, 59, 30):  # rows 58-59 end the first run; 30 is inside it
        cells = text[6 + i].split("\t")
        text[6 + i] = "\t".join(cells[:2] + [""] * 3 + cells[5:])
    path.write_text("\n".join(text) + "\n")
    with pytest.warns(OsimcalWarning, match="each of the 2 evenly sampled runs is gap-filled on its own"):
        summary = convert_trial(path, tmp_path / "g.trc", fill_gaps=5)
    out = read_trc(tmp_path / "g.trc").positions
    assert summary.gaps_filled == 1 and np.isnan(out[58:60, 0]).all()
    assert np.abs(out[30, 0] - truth[30, 0]).max() < 1e-4
