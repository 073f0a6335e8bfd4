"""Zero-lag low-pass filtering and gap filling of marker (or any) signals, NaN-aware.

Arrays have time on axis 0: (N,), (N, K) or (N, M, 3); every other index is a separate signal.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import ConfigError, OsimcalWarning

__all__ = ["lowpass", "fill_gaps", "butterworth_sos", "valid_runs", "sampled_runs"]


MIN_RELATIVE_CUTOFF = 1e-3
"""Lowest cut-off as a fraction of the Nyquist frequency: below it the filter design is singular."""


HOLE_PERIODS = 1.5
"""A step of the time column longer than this many sample periods is a hole (rows missing): the
samples either side of it are two signals, not one evenly sampled signal."""


def butterworth_sos(rate: float, cutoff_hz: float, order: int = 4, source: str | None = None) -> np.ndarray:
    """Second-order sections of the designed Butterworth low-pass (`order` = designed order);
    errors start with `source` (the trial's file) when given."""
    where = f"{source} ({rate:g} Hz): " if source else ""
    if not rate > 0:
        raise ConfigError(f"{where}sampling rate must be > 0 Hz, got {rate}")
    nyquist = rate / 2.0
    if not MIN_RELATIVE_CUTOFF * nyquist <= cutoff_hz < nyquist:
        raise ConfigError(f"{where}filter cut-off {cutoff_hz:g} Hz must be between {MIN_RELATIVE_CUTOFF * nyquist:g} Hz and "
                          f"the Nyquist frequency {nyquist:g} Hz" + ("" if source else f" (sampling rate {rate:g} Hz)"))
    if int(order) != order or order < 1:
        raise ConfigError(f"filter order must be a positive integer, got {order}")
    from scipy.signal import butter  # imported on use: scipy.signal takes half a second to load

    return butter(int(order), cutoff_hz / nyquist, btype="low", output="sos")


def valid_runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """[(start, stop)] of the contiguous True runs of a 1-D boolean array (stop exclusive)."""
    edges = np.diff(np.concatenate([[0], valid.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def sampled_runs(times, rate: float, source: str | None = None, use: str = "filtered") -> list[tuple[int, int]]:
    """[(start, stop)] (stop exclusive) of the evenly sampled runs of `times` (N,) s at `rate` Hz:
    split at each step longer than `HOLE_PERIODS` periods, with a warning naming `source`, the
    times either side of each hole (at most 3 listed) and what is done to each run on its own (`use`)."""
    t = np.asarray(times, dtype=np.float64)
    holes = np.flatnonzero(np.diff(t) > HOLE_PERIODS / rate) + 1
    if holes.size:
        shown = ", ".join(f"{t[i - 1]:.6g} -> {t[i]:.6g} s ({round((t[i] - t[i - 1]) * rate) - 1} frames)"
                          for i in holes[:3]) + (", ..." if holes.size > 3 else "")
        warnings.warn(f"{source or 'trial'}: the time column jumps {shown} at {rate:g} Hz: rows are missing there, "
                      f"so each of the {holes.size + 1} evenly sampled runs is {use} on its own", OsimcalWarning,
                      stacklevel=2)
    edges = [0, *holes.tolist(), len(t)]
    return list(zip(edges[:-1], edges[1:]))


def lowpass(positions, rate: float, cutoff_hz: float, order: int = 4, *, padlen: int | None = None,
            source: str | None = None, runs=None) -> np.ndarray:
    """Zero-lag Butterworth low-pass along axis 0, each signal separately, gaps kept.

    Parameters
    ----------
    positions : (N, ...) array, any unit; NaN marks missing samples.
    rate : sampling rate, Hz.
    cutoff_hz : cut-off of the **designed** filter, Hz.
    order : **designed** order (default 4, as in the paper and CusToM). The filter runs forward
        and backward (`scipy.signal.sosfiltfilt`), so the magnitude response is |H|^2: an
        effective 8th-order roll-off, no phase lag, and -6 dB (not -3 dB) at `cutoff_hz`. The
        cut-off is **not** corrected for the double pass.
    padlen : samples of odd extension added at each end of a run. Default: 3 periods of the
        cut-off, ``ceil(3 * rate / cutoff_hz)``, which keeps edge errors small (on a 2 Hz sine
        at 200 Hz, 6 Hz cut-off: 0.2 % of the amplitude, against 18 % with 12 samples).
        ``padlen=3 * order`` reproduces MATLAB's ``filtfilt`` default, hence CusToM's filtering.
    source : the trial (file) the signals come from, named in the errors of a bad cut-off.
    runs : [(start, stop)] of the evenly sampled runs of the rows (`sampled_runs` of the trial's
        times), each filtered on its own; default: all rows are one run.

    Returns
    -------
    Filtered float64 array of the same shape; NaN exactly where the input is NaN.

    Notes
    -----
    Each contiguous run of valid samples is filtered on its own, so a gap neither spreads nor
    pulls its neighbours. A run not longer than `padlen` is filtered with the padding cut to its
    length - 1 (edges then less accurate); runs of 1 or 2 samples are returned unchanged.
    """
    x = np.asarray(positions, dtype=np.float64)
    sos = butterworth_sos(rate, cutoff_hz, order, source)
    padlen = int(np.ceil(3 * rate / cutoff_hz)) if padlen is None else int(padlen)
    flat = x.reshape(x.shape[0], -1)
    out = np.array(flat, dtype=np.float64, copy=True)
    for start, stop in runs or [(0, flat.shape[0])]:
        out[start:stop] = _filtered(flat[start:stop], sos, padlen)
    return out.reshape(x.shape)


def _filtered(flat, sos, padlen: int) -> np.ndarray:
    """`flat` (N, K) filtered forward and backward, each column's runs of valid samples on their own."""
    from scipy.signal import sosfiltfilt

    out = np.array(flat, dtype=np.float64, copy=True)
    nan = np.isnan(flat)
    complete = ~nan.any(axis=0)
    if complete.any() and flat.shape[0] > 2:
        out[:, complete] = sosfiltfilt(sos, flat[:, complete], axis=0, padtype="odd",
                                       padlen=min(padlen, flat.shape[0] - 1))
    for k in np.flatnonzero(~complete):
        for start, stop in valid_runs(~nan[:, k]):
            n = stop - start
            if n > 2:
                out[start:stop, k] = sosfiltfilt(sos, flat[start:stop, k], padtype="odd", padlen=min(padlen, n - 1))
    return out


def fill_gaps(positions, times, max_gap_frames: int) -> np.ndarray:
    """Fill interior gaps of at most `max_gap_frames` samples by cubic-spline interpolation.

    Parameters
    ----------
    positions : (N, ...) array with NaN gaps; each index beyond axis 0 is a separate signal.
    times : (N,) seconds (the spline's abscissa, so uneven sampling is handled).
    max_gap_frames : longest gap (in samples) to fill; 0 fills nothing.

    Returns
    -------
    float64 array of the same shape. The spline (`scipy.interpolate.CubicSpline`, not-a-knot)
    runs through all valid samples of the signal; gaps at the start or end of the trial and gaps
    longer than `max_gap_frames` stay NaN. A signal with fewer than 4 valid samples is left as is.
    """
    x = np.asarray(positions, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if t.shape != (x.shape[0],):
        raise ValueError(f"times must have shape ({x.shape[0]},), got {t.shape}")
    if max_gap_frames < 0:
        raise ConfigError(f"max gap must be >= 0 frames, got {max_gap_frames}")
    flat = x.reshape(x.shape[0], -1)
    out = np.array(flat, dtype=np.float64, copy=True)
    if max_gap_frames == 0:
        return out.reshape(x.shape)
    from scipy.interpolate import CubicSpline

    nan = np.isnan(flat)
    for k in np.flatnonzero(nan.any(axis=0)):
        valid = ~nan[:, k]
        if valid.sum() < 4:
            continue
        fill = np.zeros(len(valid), dtype=bool)
        for start, stop in valid_runs(~valid):
            if start > 0 and stop < len(valid) and stop - start <= max_gap_frames:
                fill[start:stop] = True
        if fill.any():
            spline = CubicSpline(t[valid], flat[valid, k])
            out[fill, k] = spline(t[fill])
    return out.reshape(x.shape)
