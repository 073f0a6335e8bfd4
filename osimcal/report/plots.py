"""The report's plots as PNG bytes (matplotlib's Agg canvas: no display, no pyplot state).

Each function returns None when there is nothing to draw. `available()` is False when
matplotlib is not installed (the report then has tables only).
"""

from __future__ import annotations

import io

import numpy as np

__all__ = ["available", "error_time", "marker_bars", "convergence", "length_spread", "cross_heatmap", "trial_bars"]

_WIDTH = 9.0  # inches, at 100 dpi


def available() -> bool:
    try:
        import matplotlib  # noqa: F401, PLC0415
    except ImportError:
        return False
    return True


def _figure(height: float, panels: int = 1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    fig = Figure(figsize=(_WIDTH, height))
    FigureCanvasAgg(fig)
    axes = fig.subplots(panels, 1, squeeze=False)[:, 0]
    return fig, axes


def _png(fig) -> bytes:
    fig.tight_layout()
    out = io.BytesIO()
    fig.savefig(out, format="png", dpi=100)
    return out.getvalue()


def error_time(results) -> bytes | None:
    """Per-frame mean marker error over time: one panel per calibration, a line per trial
    (solid: its own trials, dashed: cross-trial IK)."""
    cals = [c for c in results.calibrations if any(e is not None and e.usable for e in [*c.trials.values(), *c.cross.values()])]
    if not cals:
        return None
    fig, axes = _figure(1.2 + 2.2 * len(cals), len(cals))
    for ax, cal in zip(axes, cals):
        for source, entries in (("own", cal.trials), ("cross", cal.cross)):
            for trial, e in entries.items():
                if e is None or not e.usable or (source == "cross" and trial in cal.trials):
                    continue
                ax.plot(e.times, 1000 * e.per_frame_mean(), "-" if source == "own" else "--", lw=1.2,
                        label=trial if source == "own" else f"{trial} (cross)")
        ax.set_title(f"calibration {cal.name}", fontsize=10)
        ax.set_ylabel("mean marker error (mm)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    return _png(fig)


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


def length_spread(results, values: dict) -> bytes | None:
    """Each length per calibration as % difference from its mean over the calibrations,
    with the bootstrap 95 % interval where calibration.json has one."""
    names = []
    for v in values.values():
        names += [k for k in v if k not in names]
    if not names:
        return None
    fig, (ax,) = _figure(1.2 + 0.22 * len(names))
    y = np.arange(len(names))[::-1]
    cals = results.calibrations
    for i, cal in enumerate(cals):
        intervals = (cal.summary.get("uncertainty") or {}).get("lengths_m") or {}
        shift = 0.25 * (i - (len(cals) - 1) / 2) / max(1, len(cals) - 1) if len(cals) > 1 else 0.0
        xs, lo, hi = [], [], []
        for n in names:
            mean = np.mean([values[c.name][n] for c in cals if n in values[c.name]])
            v = values[cal.name].get(n)
            x = np.nan if v is None else 100 * (v - mean) / mean
            ci = intervals.get(n, {}).get("ci95")
            xs.append(x)
            lo.append(0.0 if ci is None or v is None else max(0.0, 100 * (v - ci[0]) / mean))
            hi.append(0.0 if ci is None or v is None else max(0.0, 100 * (ci[1] - v) / mean))
        ax.errorbar(xs, y + shift, xerr=[lo, hi], fmt="o", ms=4, capsize=2, label=cal.name)
    ax.axvline(0, color="0.5", lw=0.8)
    ax.set_yticks(y, names, fontsize=7)
    bootstrap = any((c.summary.get("uncertainty") or {}).get("lengths_m") for c in cals)
    ax.set_xlabel("difference from the mean over calibrations (%)" + ("; bars: bootstrap 95 % interval" if bootstrap else ""))
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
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


def trial_bars(table) -> bytes | None:
    """Mean ± SD of the marker error per trial (Figure 3 form): a group per trial, a bar per
    calibrated model (hatched: the model's own calibration trial)."""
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
        bars = ax.bar(x, [r[5] for r in mine.values()], width * 0.95, yerr=[r[6] for r in mine.values()], capsize=3,
                      color=f"C{i % 10}", label=f"model of {cal}" if len(cals) > 1 else None)
        for bar, r in zip(bars, mine.values()):
            if len(cals) > 1 and r[2] == "own":
                bar.set_hatch("//")
    ax.set_xticks(range(len(trials)), trials, fontsize=8)
    ax.set_xlabel("trial")
    ax.set_ylabel("marker error (mm), mean ± SD")
    ax.grid(axis="y", alpha=0.3)
    if len(cals) > 1:
        ax.legend(fontsize=8, ncol=min(4, len(cals)))
    return _png(fig)
