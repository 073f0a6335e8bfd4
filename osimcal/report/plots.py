"""The report's plots as PNG bytes (matplotlib's Agg canvas: no display, no pyplot state).

Each function returns None when there is nothing to draw. `available()` is False when
matplotlib is not installed (the report then has tables only).
"""

from __future__ import annotations

import io

import numpy as np

__all__ = ["available", "error_time", "marker_bars", "convergence", "lengths_plot", "cross_heatmap", "trial_bars", "JointAngles",
           "ErrorHeatmaps"]

_WIDTH = 9.0  # inches
_DPI = 100  # pixels per inch of every figure


def available() -> bool:
    try:
        import matplotlib  # noqa: F401, PLC0415
    except ImportError:
        return False
    return True


def _figure(height: float, panels: int = 1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    fig = Figure(figsize=(_WIDTH, height), dpi=_DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(panels, 1, squeeze=False)[:, 0]
    return fig, axes


def _png(fig, tight: bool = True) -> bytes:
    """The figure drawn once by Agg and written as PNG by Pillow (matplotlib's own PNG writer) at
    zlib level 1: the pixels savefig gives, ~15 % sooner, and files within a few % of level 6's."""
    from PIL import Image  # noqa: PLC0415 (matplotlib requires Pillow)

    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if not axis.label.get_text():
                axis.set_label_coords(0.5, 0.5)  # matplotlib measures every tick label to place an axis label, even none
    if tight:
        fig.tight_layout()
    fig.canvas.draw()
    out = io.BytesIO()
    Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).save(out, format="png", compress_level=1, dpi=(_DPI, _DPI))
    return out.getvalue()


def marker_bars(table) -> bytes | None:
    """Per-marker mean error, worst at the top: bar = mean over calibrations, dots = each calibration."""
    if not table.rows:
        return None
    rows = table.rows
    fig, (ax,) = _figure(1.0 + 0.18 * len(rows))
    y = np.arange(len(rows))[::-1]
    ax.barh(y, [r[-1] for r in rows], color="#8fb3d9", label="mean")
    if len(table.columns) > 3:
        for j, column in enumerate(table.columns[1:-1], start=1):
            ax.plot([r[j] if r[j] is not None else np.nan for r in rows], y, "o", ms=3, label=column.label)
    ax.set_yticks(y, [r[0] for r in rows], fontsize=7)
    ax.set_xlabel("mean marker error (mm)")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return _png(fig)


def convergence(results) -> bytes | None:
    """Mean error per iteration of each calibration (P: the final polish stage)."""
    series = [(c.name, c.summary.get("iterations") or []) for c in results.calibrations]
    series = [(n, h) for n, h in series if h]
    if not series:
        return None
    fig, (ax,) = _figure(3.2)
    for name, history in series:
        ax.plot(range(len(history)), [1000 * h["mean_error_m"] for h in history], "o-", label=name)
    longest = max(series, key=lambda s: len(s[1]))[1]
    ax.set_xticks(range(len(longest)), ["P" if h["iteration"] == "polish" else str(h["iteration"]) for h in longest])
    ax.set_xlabel("iteration")
    ax.set_ylabel("mean marker error (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _png(fig)


def cross_heatmap(table) -> bytes | None:
    """The cross-trial matrix (mm) as a heat map, values written in the cells."""
    if len(table.columns) < 2 or not table.rows:
        return None
    data = np.array([[np.nan if v is None else v for v in r[1:]] for r in table.rows], dtype=float)
    if not np.isfinite(data).any():
        return None
    n_rows, n_cols = data.shape
    fig, (ax,) = _figure(1.5 + 0.6 * n_rows)
    image = ax.imshow(data, cmap="viridis", aspect="auto")
    for i in range(n_rows):
        for j in range(n_cols):
            text = "n/a" if not np.isfinite(data[i, j]) else f"{data[i, j]:.1f}"
            ax.text(j, i, text, ha="center", va="center", color="white" if i != j else "#ffd54f", fontsize=9)
    ax.set_xticks(range(n_cols), [c.label for c in table.columns[1:]], fontsize=8)
    ax.set_yticks(range(n_rows), [r[0] for r in table.rows], fontsize=8)
    ax.set_xlabel("motion trial")
    ax.set_ylabel("calibrated on")
    fig.colorbar(image, ax=ax, label="mean marker error (mm)")
    return _png(fig)




def _figure_grid(width: float, height: float, rows: int, cols: int, **shared):
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    fig = Figure(figsize=(width, height), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=False, **shared)


def trial_bars(table) -> bytes | None:
    """Mean ± SD of the marker error per trial (Figure 3 form): a group per trial, a bar per
    calibrated model (hatched: the model's own calibration trial). The lower whisker stops at
    zero (a distance is never negative: mean − SD < 0 only says the errors are skewed)."""
    rows = [r for r in table.rows if r[5] is not None]
    if not rows:
        return None
    trials = list(dict.fromkeys(r[1] for r in rows))
    cals = list(dict.fromkeys(r[0] for r in rows))
    width = 0.8 / len(cals)
    fig, (ax,) = _figure(3.4)
    for i, cal in enumerate(cals):
        mine = {r[1]: r for r in rows if r[0] == cal}
        x = [trials.index(t) + (i - (len(cals) - 1) / 2) * width for t in mine]
        means = np.array([r[5] for r in mine.values()])
        sds = np.array([r[6] or 0.0 for r in mine.values()])
        bars = ax.bar(x, means, width * 0.95, yerr=[np.minimum(sds, means), sds], capsize=3,
                      color=f"C{i % 10}", label=f"model of {cal}" if len(cals) > 1 else None)
        for bar, r in zip(bars, mine.values()):
            if len(cals) > 1 and r[2] == "own":
                bar.set_hatch("//")
    ax.set_xticks(range(len(trials)), trials, fontsize=8)
    ax.set_xlabel("trial")
    ax.set_ylabel("marker error (mm), mean ± SD")
    ax.set_ylim(bottom=0)
    ax.grid(axis="y", alpha=0.3)
    if len(cals) > 1:
        ax.legend(fontsize=8, ncol=min(4, len(cals)))
    return _png(fig)


def error_time(results) -> bytes | None:
    """Per-frame mean marker error over time: one panel per trial, on its own time axis; a line
    per calibrated model that reconstructed it (solid: the trial it was calibrated on, dashed:
    cross-trial IK)."""
    trials = {}
    for cal in results.calibrations:
        for source, entries in (("own", cal.trials), ("cross", cal.cross)):
            for trial, e in entries.items():
                if e is not None and e.usable and not (source == "cross" and trial in cal.trials):
                    trials.setdefault(trial, []).append((cal.name, source, e))
    if not trials:
        return None
    several = len(results.calibrations) > 1
    fig, axes = _figure(1.0 + 1.9 * len(trials), len(trials))
    for ax, (trial, lines) in zip(axes, trials.items()):
        for name, source, e in lines:
            label = (f"model of {name}" + (" (own)" if source == "own" else "")) if several else None
            ax.plot(e.times, 1000 * e.per_frame_mean(), "-" if source == "own" else "--", lw=1.2, label=label)
        ax.set_title(f"trial {trial}", fontsize=10)
        ax.set_ylabel("mean error (mm)")
        ax.set_xlabel("time (s)")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        if several:
            ax.legend(fontsize=7, loc="upper right")
    return _png(fig)


def _interval_errors(values, intervals):
    """(lower, upper) error-bar lengths of `values` for intervals [(low, high) | None], never negative."""
    lower = [0.0 if ci is None or v is None else max(0.0, v - ci[0]) for v, ci in zip(values, intervals)]
    upper = [0.0 if ci is None or v is None else max(0.0, ci[1] - v) for v, ci in zip(values, intervals)]
    return [lower, upper]


def lengths_plot(results, lengths, references: dict | None = None) -> bytes | None:
    """Segment lengths in mm, each named once. Left: every calibration's length (bars from zero for
    one calibration, dots for several), the uniform start and the reference models. Right, zoomed:
    the calibrated length minus a reference (a reference model or truth when given, else the
    uniform start; several calibrations: minus their mean), with the 95 % intervals as error bars."""
    rows = [(label, key) for label, key in lengths.rows if any(label in v for v in lengths.values.values())]
    if not rows:
        return None
    references = references or {}
    cals = [c.name for c in results.calibrations]
    one = len(cals) == 1
    fig, axes = _figure_grid(_WIDTH + 2, 1.4 + 0.24 * len(rows), 1, 2)
    left, right = axes[0]
    y = np.arange(len(rows))[::-1]
    labels = [label for label, _ in rows]

    def reference_values(values):
        return np.array([values.get(key, values.get(label, np.nan)) if key else values.get(label, np.nan) for label, key in rows],
                        dtype=float)

    uniform = None
    if one:
        factor = lengths.uniform[cals[0]] or np.nan
        uniform = np.array([lengths.generic[cals[0]].get(label, np.nan) * factor for label in labels], dtype=float)
    zero_name, zero = (next(iter(references)), reference_values(next(iter(references.values())))) if references else (
        ("uniform start", uniform) if one else ("mean over calibrations", None))
    all_values = np.array([[lengths.values[c].get(label, np.nan) for label in labels] for c in cals], dtype=float)
    if zero is None:
        zero = np.nanmean(all_values, axis=0)
    for i, cal in enumerate(cals):
        v = 1000 * all_values[i]
        ci = [lengths.intervals[cal].get(label) for label in labels]
        err = _interval_errors(list(all_values[i]), ci)
        shift = 0.0 if one else 0.3 * (i - (len(cals) - 1) / 2) / max(1, len(cals) - 1)
        if one:
            left.barh(y, v, 0.6, color="#8fb3d9", label="calibrated")
        else:
            left.plot(v, y + shift, "o", ms=3, color=f"C{i % 10}", label=cal)
        d = 1000 * (all_values[i] - zero)
        right.errorbar(d, y + shift, xerr=1000 * np.array(err), fmt="o", ms=4, capsize=2, color=f"C{i % 10}",
                       label=cal if not one else "calibrated (95 % interval)")
    if uniform is not None:
        left.plot(1000 * uniform, y, "|", ms=10, mew=2, color="0.35", label="uniform start")
    for j, (label, values) in enumerate(references.items()):
        ref = reference_values(values)
        left.plot(1000 * ref, y, "D", ms=4, mfc="none", color=f"C{(j + 3) % 10}", label=label)
    left.set_xlim(left=0)
    left.set_yticks(y, labels, fontsize=7)
    left.set_xlabel("length (mm)")
    left.grid(axis="x", alpha=0.3)
    left.legend(fontsize=7, loc="lower right")
    right.axvline(0, color="0.5", lw=0.8)
    right.set_yticks(y, labels, fontsize=7)
    right.set_xlabel(f"calibrated − {zero_name} (mm)")
    right.grid(axis="x", alpha=0.3)
    right.legend(fontsize=7, loc="lower right")
    return _png(fig)


def _joint_panels(model) -> list:
    """[(title, unit, [coordinate indices])]: per joint, its unlocked rotations (deg), then its
    unlocked translations (mm) in a panel of their own."""
    groups = {}
    for i, c in enumerate(model.coordinates):
        if not c.locked:
            groups.setdefault(c.joint, []).append(i)
    panels = []
    for joint, indices in groups.items():
        rotations = [i for i in indices if model.coordinates[i].motion_type != "translational"]
        translations = [i for i in indices if model.coordinates[i].motion_type == "translational"]
        if rotations:
            panels.append((joint, "deg", rotations))
        if translations:
            panels.append((f"{joint} (translations)", "mm", translations))
    return panels


def _envelope(values: np.ndarray, columns: int) -> np.ndarray:
    """Indices of the samples (N,) that a line `columns` px wide shows: the first and the last, and
    the lowest and the highest of each of `columns` runs of consecutive samples (uniform times: a
    run is at most one pixel column). Every index when there are under 4 samples per column or a
    sample is not finite."""
    n = len(values)
    per = -(-n // max(1, columns))
    if per < 4 or not np.isfinite(values).all():
        return np.arange(n)
    runs = n // per
    block = values[:runs * per].reshape(runs, per)
    starts = np.arange(runs) * per
    return np.unique(np.concatenate([starts + block.argmin(axis=1), starts + block.argmax(axis=1), [0],
                                     np.arange(runs * per, n), [n - 1]]))


class JointAngles:
    """Joint-angle figures of one model, one per trial: coordinates over time grouped by joint, a
    panel per joint (degrees; its translations in mm in a panel of their own), on the trial's own
    time axis. The figure (panels, ticks, legends: most of its cost) is made at the first trial and
    redrawn with each next trial's data; a long trial's lines keep each pixel column's lowest and
    highest sample (`_envelope`: the same picture, for a fraction of the points)."""

    def __init__(self, model):
        self.model = model
        self._figure = None  # (fig, [(line, coordinate index, to unit)], axes, suptitle) once made

    def png(self, times, q, title: str) -> bytes | None:
        """The figure of one trial: times (N,) s, q (N, n_coordinates) rad / m; None when there is
        nothing to draw."""
        if len(times) == 0 or not _joint_panels(self.model):
            return None
        if self._figure is None:
            self._figure = self._make(times, q)
        fig, lines, axes, suptitle = self._figure
        for line, i, to_unit in lines:
            values = to_unit(q[:, i])
            keep = _envelope(values, int(line.axes.bbox.width))
            line.set_data(times[keep], values[keep])
        for ax in axes:
            ax.relim()
            ax.autoscale_view(scalex=False)
        axes[0].autoscale_view(scaley=False)  # the shared time axis, once (each panel's call scales all panels)
        suptitle.set_text(title)
        return _png(fig, tight=False)

    def _make(self, times, q):
        panels = _joint_panels(self.model)
        cols = 4
        rows = -(-len(panels) // cols)
        fig, grid = _figure_grid(_WIDTH + 2, 0.7 + 1.45 * rows, rows, cols, sharex=True)
        for ax in grid.flat[len(panels):]:
            ax.set_visible(False)
        last_row = grid.flat[max(0, len(panels) - cols):len(panels)]
        lines, axes = [], list(grid.flat[:len(panels)])
        for ax, (name, unit, indices) in zip(axes, panels):
            to_unit = np.degrees if unit == "deg" else (lambda v: 1000 * v)  # noqa: E731
            for i in indices:
                lines.append((ax.plot(times, to_unit(q[:, i]), lw=1.0, label=self.model.coordinates[i].name)[0], i, to_unit))
            ax.set_title(f"{name} ({unit})", fontsize=8, pad=2, y=1.0)  # a fixed place: no title layout pass per draw
            ax.tick_params(labelsize=6, pad=1)
            ax.ticklabel_format(axis="y", useOffset=False)  # no offset text under the fixed title
            ax.locator_params(nbins=4)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=5, loc="upper left", handlelength=1.2, borderpad=0.2, labelspacing=0.2, framealpha=0.6)
        for ax in last_row:
            ax.xaxis.set_tick_params(labelbottom=True)  # the last panel of each column shows its times
            ax.set_xlabel("time (s)", fontsize=7, labelpad=1)
        suptitle = fig.suptitle("", fontsize=10)
        fig.subplots_adjust(left=0.04, right=0.99, bottom=0.9 / fig.get_figheight(), top=1 - 0.45 / fig.get_figheight(),
                            hspace=0.55, wspace=0.22)
        return fig, lines, axes, suptitle


class ErrorHeatmaps:
    """Per-marker error over time as a heat map, one per trial: a row per marker, time across (its
    own axis), mm in colour; failed frames and missing markers blank. A trial with the markers of
    the one before is drawn on that one's figure (its rows, ticks and colour bar made once)."""

    def __init__(self):
        self._figure = None  # (marker names, fig, ax, image) of the last figure made

    def png(self, errors, title: str) -> bytes | None:
        """The heat map of one trial's `TrialErrors`; None when it has no usable error."""
        if errors is None or not errors.usable or not errors.marker_names:
            return None
        names = tuple(errors.marker_names)
        data = 1000 * np.where(errors.failed[:, None], np.nan, errors.errors).T  # (K, N) mm
        t = errors.times
        step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        extent = (t[0] - step / 2, t[-1] + step / 2, len(names) - 0.5, -0.5)
        top = float(np.nanpercentile(data, 99)) if np.isfinite(data).any() else 1.0
        if self._figure is not None and self._figure[0] == names:
            _, fig, ax, image = self._figure
            image.set_data(data)
            image.set_clim(0, top)
            image.set_extent(extent)
        else:
            fig, (ax,) = _figure(1.0 + 0.13 * len(names))
            image = ax.imshow(data, aspect="auto", interpolation="nearest", cmap="magma", vmin=0, vmax=top, extent=extent)
            ax.set_yticks(range(len(names)), names, fontsize=6)
            ax.set_xlabel("time (s)")
            fig.colorbar(image, ax=ax, label="marker error (mm)", pad=0.01)
            self._figure = (names, fig, ax, image)
        ax.set_title(title, fontsize=10, y=1.0)
        return _png(fig)
