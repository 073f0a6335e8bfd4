"""A health verdict on every result: whether a lab should trust it, and if not, why.

A run that completes is not necessarily a result. The checks below catch what ends in "converged"
although the model does not describe the subject: a marker error a lab would reject, a
calibration that ends worse than its uniformly scaled start, segment factors no human has, lengths
held at their bounds, a final geometric stage stopped by its iteration cap, frames IK could not
solve or fits far off the trial's, a marker that no longer follows the subject, a model the IK
laid down (the trial's vertical axis is not the model's). The verdict is plain data:

    {"trustworthy": bool, "problems": [str, ...], "cautions": [str, ...], "checks": {name: {"ok": bool, ...}}}

`calibration_health` reads a calibration's summary (the content of calibration.json), so a
report can judge any output folder; `ik_health` judges one IK result. The CLI exits with
`UNTRUSTWORTHY_EXIT` when a verdict is not trustworthy, unless told to accept poor results.
"""

from __future__ import annotations

import math

import numpy as np

from .kinematics.forward import body_transforms

__all__ = [
    "REJECT_MEAN_ERROR_M",
    "FACTOR_BAND",
    "FAILED_FRAMES_LIMIT",
    "UNTRUSTWORTHY_EXIT",
    "calibration_health",
    "final_errors",
    "loop_iterations",
    "worse_than_start",
    "ik_health",
    "undetermined_counts",
    "verdict",
    "outliers",
    "OUTLIER_Z",
    "UPRIGHT_TILT_LIMIT_DEG",
    "root_tilt",
    "off_markers_and_frames",
    "frame_runs",
    "runs_text",
    "MARKER_OFF",
    "FRAME_OFF",
]

REJECT_MEAN_ERROR_M = 0.030
"""A mean marker distance above this (m) is one a motion lab would reject."""
FACTOR_BAND = (0.5, 2.0)
"""Segment factors outside this band of the generic model (of the uniform factor the subject's height
gives, when the markers agree with it: `_size_reference`) describe no human subject."""
FAILED_FRAMES_LIMIT = 0.05
"""The largest fraction of frames IK may fail (too few markers) in a trial."""
WORSE_THAN_START = (1.05, 0.001)
"""A calibration whose mean error ends above its start by more than this fraction and this many
metres has made the fit worse."""


def worse_than_start(start_m: float, final_m: float) -> bool:
    """Whether a calibration's final mean error (m) on its loop's frames is worse than its uniformly
    scaled start's (m) by `WORSE_THAN_START`: above both start x 1.05 and start + 1 mm (the rule of the
    verdict and of the calibration's warning)."""
    ratio, margin = WORSE_THAN_START
    return bool(final_m > max(ratio * start_m, start_m + margin))


BOUND_GROUPS_LIMIT = 2
"""This many independent segment factors at their bounds fail the verdict (one is a caution: a
segment the markers barely see, such as a hand, may rest on its bound)."""
OFFSET_BOX_LIMIT = 2
"""This many markers whose calibrated offset rests on the +-max_displacement box fail the verdict.
The box lies beyond every marker prior (3 SDs of a tracking marker and more), so an offset on it
is a place neither the model nor the priors allow: one is a caution, several are mislabelled
markers (left and right swapped?), another marker set or the wrong model."""
SWAP_MATCH = 0.25
"""Two markers of one segment look swapped when each calibrated location lies within this fraction
of the distance between their model sites from the other's site (and each moved more than
`SWAP_PULL_SDS` of its prior SD): labels exchanged between two landmarks closer than the offset
box (a medial and a lateral malleolus, 0.1 m apart) end there, and no box holds them. Over 988
calibrations (truth subjects, corpus and QA runs) only a deliberate swap came this close."""
SWAP_PULL_SDS = 3.0
"""Prior SDs each of a swapped pair's offsets exceeds (the calibration's warning on offsets far
outside their prior uses the same 3)."""
UPRIGHT_TILT_LIMIT_DEG = 60.0
"""Median tilt (deg) of the root body from its default-pose orientation beyond which a trial's
vertical axis is taken not to be the model's: gait, running, sit-to-stand tilt the pelvis by tens
of degrees, a Z-up lab read as Y-up lays the model down (90 deg)."""

UNTRUSTWORTHY_EXIT = 3
"""Exit status of a command that ran but whose result is not trustworthy."""


def verdict(checks: dict) -> dict:
    """The verdict of named checks ({name: {"ok": bool, "problem": str (when not ok), "caution":
    str (a passing check's remark), ...}})."""
    problems = [c["problem"] for c in checks.values() if not c["ok"]]
    cautions = [c["caution"] for c in checks.values() if c["ok"] and c.get("caution")]
    return {"trustworthy": not problems, "problems": problems, "cautions": cautions, "checks": checks}


def _check(ok: bool, problem: str, **values) -> dict:
    out = {"ok": bool(ok), **values}
    if not ok:
        out["problem"] = problem
    return out


def _mean_error_check(mean_m, what: str, trials: dict | None = None) -> dict:
    """The mean marker distance (m) against REJECT_MEAN_ERROR_M; `trials` ({name: mean m}) are
    named in the problem when there are several, so that the trial at fault shows."""
    if mean_m is None or not math.isfinite(mean_m):
        return _check(False, f"{what}: no mean marker distance (every frame failed?)", value_m=None,
                      limit_m=REJECT_MEAN_ERROR_M)
    per_trial = ""
    if trials and len(trials) > 1:
        per_trial = " (" + ", ".join(f"{n} {1000 * m:.1f} mm" if m is not None else f"{n} failed" for n, m in trials.items()) + ")"
    bad = {n: m for n, m in (trials or {}).items() if m is not None and m > REJECT_MEAN_ERROR_M}
    if mean_m > REJECT_MEAN_ERROR_M or not bad:
        return _check(mean_m <= REJECT_MEAN_ERROR_M,
                      f"{what}: mean marker distance {1000 * mean_m:.1f} mm{per_trial} is above {1000 * REJECT_MEAN_ERROR_M:.0f} mm, "
                      "an error a lab would reject (wrong model, marker set, units or subject height?)",
                      value_m=float(mean_m), limit_m=REJECT_MEAN_ERROR_M)
    return _check(False, f"{what}: mean marker distance {1000 * mean_m:.1f} mm, but trial "
                         + ", ".join(f"{n} {1000 * m:.1f} mm" for n, m in bad.items())
                         + f" is above {1000 * REJECT_MEAN_ERROR_M:.0f} mm, an error a lab would reject (another subject, "
                         "markers moved or renamed between trials, wrong units?)", value_m=float(mean_m),
                  limit_m=REJECT_MEAN_ERROR_M, trials_above=sorted(bad))


def empty_frames_text(empty) -> str:
    """What the IK did with a trial's (start, end) frames that hold no marker at all."""
    start, end = (int(n) for n in empty)
    where = " and ".join(t for t in (f"{start} at the start" if start else "", f"{end} at the end" if end else "") if t)
    return (f"{start + end} empty frames ({where}): no marker data there, left out of the IK and its motion "
            "(not counted as failures)")


def _failed_frames_check(trials: dict, empty: dict | None = None, off: dict | None = None) -> dict:
    """trials: {name: (failed frames, frames)}; empty: {name: (start, end)} frames without any
    marker left out at the trial's ends (a caution); off: {name: `off_markers_and_frames` dict},
    whose off frames count with the failed ones."""
    off = {n: f for n, f in (off or {}).items() if f and f.get("frames")}
    count = {n: f + (off[n]["frames"] if n in off else 0) for n, (f, _) in trials.items()}
    bad = {n: (f, t) for n, (f, t) in trials.items() if t and count[n] / t > FAILED_FRAMES_LIMIT}
    text = ", ".join(f"{n} {f} of {t}" + (_off_frames_text(off[n]) if n in off else "") for n, (f, t) in bad.items())
    out = _check(not bad, f"IK failed on too many frames (fewer than the markers it needs, or a fit far off the "
                          f"trial's: more than {100 * FAILED_FRAMES_LIMIT:.0f} % in all): {text}",
                 failed={n: int(f) for n, (f, _) in trials.items()}, frames={n: int(t) for n, (_, t) in trials.items()},
                 off={n: int(f["frames"]) for n, f in off.items()}, limit_fraction=FAILED_FRAMES_LIMIT)
    empty = {n: tuple(int(v) for v in e) for n, e in (empty or {}).items() if any(e)}
    notes = [f"{n}: {empty_frames_text(e)}" for n, e in empty.items()]
    notes += [f"{n}: {f['frames']} frames off{_off_frames_text(f)}" for n, f in off.items() if n not in bad]
    if empty:
        out["empty_frames"] = empty
    if out["ok"] and notes:
        out["caution"] = "; ".join(notes)
    return out


def _off_frames_text(found: dict) -> str:
    """' and N frames off (frames A-B: X mm RMS against Y mm typical)' of an `off_markers_and_frames` dict."""
    return (f" and {found['frames']} frames off (frames {runs_text(found['spans'])}: {1000 * found['rms_m']:.1f} mm RMS "
            f"against the trial's typical {1000 * found['typical_rms_m']:.1f} mm; their poses are not the subject's)")


MARKER_OFF = (10.0, 0.100)
"""A marker is off in a frame when its error is above this many times the frame's median marker
error and above this many metres: it no longer follows the subject (stuck, fallen off, a gap filled
by holding its last value, a label swapped). 100 mm is the calibration's offset box
(`CalibrationOptions.max_displacement`): no marker sits that far from its model site. Measured on
the shared trials (osimcal ik with the shipped or OpenSim-scaled models: gait2392 subject01_walk1,
the gait2392_walks, walk3d, tracking10dof, gait10dof18musc, SideStep with the whole-body model, an
OpenSim-made LaiArnold walk; and the final IK of calibrate on the corpus cases, the sample throws
and the OpenSim-made truth subjects): an error above 100 mm is at most 6.9 times its frame's median
(tracking10dof L.Acromium, 110 mm: a planar model cannot follow the arms), an error above 10 times
the median at most 81 mm (gait2392_walks R.Acromium, 10.3 times, as in every gait2392 walk); the
only marker off is constraintTest's L.Scapula (350 mm, 34 times, in every frame: its data and model
markers disagree). Faults in the OpenSim-made walk: a toe marker frozen from 38 % of it, 108-931 mm
at 30-100 times the median in frames 85-157; toe labels swapped for 10 frames, 102-302 mm at 17-34
times."""
FRAME_OFF = (5.0, 0.030)
"""A frame is off when its RMS marker error is above this many times the trial's median frame RMS
and above this many metres (`REJECT_MEAN_ERROR_M`): its pose is not the subject's. Off frames (and
frames with a marker off) count with the failed ones against `FAILED_FRAMES_LIMIT`. Measured on the
trials of `MARKER_OFF`: no frame above 5 times its trial's median exceeds 18.6 mm RMS (the sample's
throw4 at 8.4 times), no frame above 30 mm is more than 1.27 times its trial's median (trials that fit
loosely throughout: tracking10dof, gait10dof18musc, constraintTest); toe labels swapped for 10 frames
of the OpenSim-made walk: frames of 28-66 mm RMS against a median of 3.0 mm."""


def frame_runs(mask) -> list:
    """[(first, last)] of the runs of True in mask (N,)."""
    edges = np.flatnonzero(np.diff(np.r_[0, np.asarray(mask, dtype=int), 0]))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def off_markers_and_frames(result) -> dict:
    """Where an `IKResult`'s markers and frames are off (`MARKER_OFF`, `FRAME_OFF`), as plain data:
    {"markers": {name: {"frames": n, "span": [first, last], "error_m": mean error where off,
    "others_m": mean frame median there, "at_origin": n of those frames whose sample is (0, 0, 0)}},
    "frames": n off (either rule), "spans": [[first, last], ...], "rms_m": mean RMS of the off
    frames, "typical_rms_m": median frame RMS}. Frames are the result's rows; failed frames are
    never off."""
    errors = np.array(result.errors, dtype=float)
    ok = ~np.asarray(result.failed, dtype=bool)
    errors[~ok] = np.nan
    seen = np.isfinite(errors)
    filled = np.where(seen, errors, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        median = np.nanmedian(np.where(seen.any(axis=1)[:, None], errors, 0.0), axis=1)
        rms = np.sqrt((filled ** 2).sum(axis=1) / seen.sum(axis=1))
    typical = float(np.nanmedian(rms[ok])) if ok.any() else 0.0
    ratio, floor = MARKER_OFF
    off = seen & (filled > np.maximum(ratio * median[:, None], floor))
    names = getattr(result, "marker_names", None) or [f"marker {k}" for k in range(errors.shape[1])]
    at_origin = getattr(result, "at_origin", None)
    at_origin = np.zeros_like(off) if at_origin is None else np.asarray(at_origin, dtype=bool)
    markers = {}
    for k in np.flatnonzero(off.any(axis=0)):
        rows = off[:, k]
        markers[str(names[k])] = {"frames": int(rows.sum()), "span": [int(np.flatnonzero(rows)[0]), int(np.flatnonzero(rows)[-1])],
                                  "error_m": float(filled[rows, k].mean()), "others_m": float(median[rows].mean()),
                                  "at_origin": int((rows & at_origin[:, k]).sum())}
    ratio, floor = FRAME_OFF
    frames = off.any(axis=1) | (ok & (rms > max(ratio * typical, floor)))
    return {"markers": markers, "frames": int(frames.sum()), "spans": [list(r) for r in frame_runs(frames)],
            "rms_m": float(rms[frames].mean()) if frames.any() else None, "typical_rms_m": typical}


def runs_text(spans, limit: int = 4) -> str:
    """'50-99, 120' of [(first, last)] runs of frames (at most `limit`, then '...')."""
    shown = [f"{a}-{b}" if b > a else f"{a}" for a, b in spans[:limit]]
    return ", ".join(shown) + (", ..." if len(spans) > limit else "")


def _off_markers_text(name: str, markers: dict, frames: int) -> str:
    """One trial's off markers ({name: entry of `off_markers_and_frames`}), the worst first: the one
    that drags the pose, or the first of two swapped ones; the others are listed after it."""
    order = sorted(markers, key=lambda m: -markers[m]["error_m"] * markers[m]["frames"])
    worst = markers[order[0]]
    text = (f"{name}: marker {order[0]} is off in {worst['frames']} of {frames} frames (frames {worst['span'][0]}-{worst['span'][1]}): "
            f"{1000 * worst['error_m']:.0f} mm mean error there against {1000 * worst['others_m']:.1f} mm for the frame's other markers (median)")
    if len(order) > 1:
        text += "; also off: " + ", ".join(f"{m} ({markers[m]['frames']} frames, {markers[m]['span'][0]}-{markers[m]['span'][1]}, "
                                           f"{1000 * markers[m]['error_m']:.0f} mm)" for m in order[1:6]) + (", ..." if len(order) > 6 else "")
    text += (f": it no longer follows the subject (lost, stuck, a gap filled by holding its last value, labels swapped in "
             f"those frames?) or drags the pose of the others; drop it (--weight {order[0]}=0) or fix its gap or labels")
    return text + _at_origin_text(markers)


def _at_origin_text(markers: dict) -> str:
    """'; the samples of R.ASIS in 10 of its 10 off frames are exactly (0, 0, 0) ...' for the off
    markers ({name: entry of `off_markers_and_frames`}) with samples at the lab origin; '' if none."""
    zero = [m for m in markers if markers[m].get("at_origin")]
    if not zero:
        return ""
    where = ", ".join(f"{m} in {markers[m]['at_origin']} of its {markers[m]['frames']} off frames" for m in zero[:6])
    return (f"; the samples of {where}{', ...' if len(zero) > 6 else ''} are exactly (0, 0, 0), the lab origin: missing "
            "samples written as zeros? blank them in the file (empty cells or NaN) so that they are gaps, not data")


def _off_markers_check(trials: dict) -> dict:
    """trials: {name: (`off_markers_and_frames` dict, frames)}. A marker off in more than
    FAILED_FRAMES_LIMIT of a trial's frames fails (there it drags the pose away from the subject's);
    off in fewer frames, it is a caution."""
    problems, cautions = [], []
    for name, (found, frames) in trials.items():
        markers = (found or {}).get("markers", {})
        if not markers:
            continue
        many = frames and max(m["frames"] for m in markers.values()) / frames > FAILED_FRAMES_LIMIT
        (problems if many else cautions).append(_off_markers_text(name, markers, frames))
    out = _check(not problems, "; ".join(problems), markers={n: (f or {}).get("markers", {}) for n, (f, _) in trials.items()},
                 limit=list(MARKER_OFF), limit_fraction=FAILED_FRAMES_LIMIT)
    if out["ok"] and cautions:
        out["caution"] = "; ".join(cautions)
    return out


def root_tilt(model, q) -> tuple[str, np.ndarray]:
    """(name, tilt (N,) deg) of the model's root body (of the bodies jointed to ground, the one
    carrying the most bodies) at the poses q (N, n_coordinates): the angle between ground's Y and
    the body axis that points along Y in the default pose. A body welded to ground tilts 0."""
    bodies = model.bodies
    base = list(range(len(bodies)))
    for b, body in enumerate(bodies):  # topologically ordered: a parent's base is known
        base[b] = b if body.parent < 0 else base[body.parent]
    root = max(set(base), key=base.count)
    R0 = body_transforms(model, model.default_q[None])[0, root, :3, :3]
    up_in_body = R0[1]  # R0^T e_y
    up = body_transforms(model, np.asarray(q, dtype=float))[:, root, :3, :3] @ up_in_body
    return bodies[root].name, np.degrees(np.arccos(np.clip(up[:, 1], -1.0, 1.0)))


def _upright_check(body: str | None, tilt_deg, what: str) -> dict | None:
    """The root body's median tilt (deg) over the solved frames against UPRIGHT_TILT_LIMIT_DEG."""
    if body is None or tilt_deg is None or not math.isfinite(tilt_deg):
        return None
    return _check(tilt_deg <= UPRIGHT_TILT_LIMIT_DEG,
                  f"{what}: the model lies down: its root body '{body}' is tilted {tilt_deg:.0f} deg from its "
                  f"upright default pose in the median frame (above {UPRIGHT_TILT_LIMIT_DEG:.0f} deg): the trial's "
                  "vertical axis is probably not the model's Y (check --rotate: the warning on the trial's axes names the vertical)",
                  body=body, tilt_deg=float(tilt_deg), limit_deg=UPRIGHT_TILT_LIMIT_DEG)


def median_tilt(result) -> float | None:
    """Median root-body tilt (deg) of an `IKResult` over its solved frames (None when unknown)."""
    tilt = getattr(result, "tilt_deg", None)
    if tilt is None:
        return None
    tilt = np.asarray(tilt)[~np.asarray(result.failed)]
    return float(np.median(tilt)) if tilt.size else None


def ik_health(result, what: str = "IK") -> dict:
    """Verdict on one `IKResult`: its mean marker distance, markers that are off, its failed (or off)
    frames, whether its frames settled, whether measured markers determine its coordinates and
    whether the model stands."""
    ok = ~np.asarray(result.failed)
    errors = np.asarray(result.errors)[ok]
    errors = errors[np.isfinite(errors)]
    mean = float(errors.mean()) if errors.size else None
    off = off_markers_and_frames(result)
    checks = {"mean_error": _mean_error_check(mean, what),
              "off_markers": _off_markers_check({what: (off, int(ok.size))}),
              "failed_frames": _failed_frames_check({what: (int((~ok).sum()), int(ok.size))},
                                                    {what: getattr(result, "empty_frames", (0, 0))}, {what: off}),
              "settled": _settled_check(result, what),
              "determined": _determined_check({what: (undetermined_counts(result), int(ok.size))})}
    upright = _upright_check(getattr(result, "root_body", None), median_tilt(result), what)
    return verdict({"upright": upright, **checks} if upright else checks)  # first: it explains the others


def undetermined_counts(result) -> dict:
    """{coordinate: frames} of an `IKResult`'s coordinates that no measured marker determines in
    some frames (`IKResult.undetermined`)."""
    return {c: int(np.sum(m)) for c, m in (getattr(result, "undetermined", None) or {}).items() if np.any(m)}


def _determined_check(trials: dict) -> dict:
    """trials: {name: ({coordinate: frames no marker with data moves it}, frames)}. A coordinate
    held so in more than FAILED_FRAMES_LIMIT of a trial's frames fails (there its angles are not
    measured, as in a failed frame); in fewer frames it is a caution."""
    def listed(counts, frames):
        items = sorted(counts.items(), key=lambda t: -t[1])
        return ", ".join(f"{c} {k} of {frames}" for c, k in items[:8]) + (f", and {len(items) - 8} more" if len(items) > 8 else "")
    problems, cautions = [], []
    for name, (counts, frames) in trials.items():
        bad = {c: k for c, k in counts.items() if frames and k / frames > FAILED_FRAMES_LIMIT}
        if bad:
            problems.append(f"{name}: {len(bad)} coordinate{'s' if len(bad) != 1 else ''} not determined by any measured "
                            f"marker in more than {100 * FAILED_FRAMES_LIMIT:.0f} % of the frames (frames: {listed(bad, frames)}): "
                            "held at their last determined value or default there, not measured (markers without data?)")
        elif counts:
            cautions.append(f"{name}: coordinates not determined by any measured marker in some frames "
                            f"(frames: {listed(counts, frames)}): held at their last determined value there")
    out = _check(not problems, "; ".join(problems), frames={n: c for n, (c, _) in trials.items()},
                 limit_fraction=FAILED_FRAMES_LIMIT)
    if out["ok"] and cautions:
        out["caution"] = "; ".join(cautions)
    return out


def _settled_check(result, what: str) -> dict:
    """Frames whose IK did not settle (or that a start from a neighbouring frame still improved)
    fail; coordinate jumps between frames that fit better than a continuous alternative are a
    caution (`osimcal.ik.trial`)."""
    unsettled = np.flatnonzero(result.unsettled) if getattr(result, "unsettled", None) is not None else np.zeros(0, int)
    jumps = np.flatnonzero(result.jumps) if getattr(result, "jumps", None) is not None else np.zeros(0, int)
    out = _check(unsettled.size == 0, f"{what}: {unsettled.size} frames did not settle (the fit there may be short of "
                 f"the best; frames {', '.join(str(f) for f in unsettled[:8])}{', ...' if unsettled.size > 8 else ''})",
                 unsettled=[int(f) for f in unsettled], jumps=[int(f) for f in jumps])
    if out["ok"] and jumps.size:
        out["caution"] = (f"{what}: coordinates jump between frames at {jumps.size} frames ({', '.join(str(f) for f in jumps[:8])}"
                          f"{', ...' if jumps.size > 8 else ''}): there the best fit itself jumps")
    return out


def _flat(value) -> list:
    return [float(v) for v in value] if isinstance(value, (list, tuple)) else [float(value)]


def _at_bounds(factors: dict, bounds, uniform) -> list:
    """Bodies whose factor (relative to the uniform start) lies on a bound of `bounds`."""
    if not bounds or not uniform:
        return []
    lo, hi = (float(b) for b in bounds)
    return [b for b, f in factors.items() if any(v / uniform <= lo * (1 + 1e-6) or v / uniform >= hi * (1 - 1e-6) for v in f)]


def _size_reference(summary: dict) -> tuple[float, str]:
    """(factor, what it is) the segment factors are judged against: the uniform factor the subject's
    height gives, when the markers agree with it (`_start_check`: a child's whole body is small,
    not its segments), else 1, the generic model."""
    start = summary.get("start") or {}
    agreement = _height_agreement(start)
    if agreement is not None and agreement[0] <= agreement[1]:
        by_height = start["height_factor"]
        return float(by_height), f"the {by_height:.3g} the subject's height gives"
    return 1.0, "the generic model"


def _band_check(factors: dict, reference: float = 1.0, against: str = "the generic model") -> dict:
    lo, hi = FACTOR_BAND
    outside = {b: f for b, f in factors.items() if any(not (lo <= v / reference <= hi) for v in f)}
    shown = ", ".join(f"{b} {'/'.join(f'{v:.4g}' for v in f)}" for b, f in list(outside.items())[:6])
    return _check(not outside, f"segment factors outside {lo:g}-{hi:g} times {against} describe no human subject: "
                               f"{shown} (height in metres? marker units? the model's size?)",
                  band=list(FACTOR_BAND), reference=reference, outside=sorted(outside))


def _bounds_check(summary: dict, factors: dict) -> dict:
    bounds = (summary.get("inputs", {}).get("options", {}) or {}).get("factor_bounds")
    at = _at_bounds(factors, bounds, summary.get("uniform_factor"))
    parents = dict(reversed(k.split("->", 1)) for k in (summary.get("segment_lengths_m") or {}) if "->" in k)
    groups = [b for b in at if not (parents.get(b) in at and factors[parents[b]] == factors[b])]  # tied ones count once
    check = _check(len(groups) < BOUND_GROUPS_LIMIT,
                   f"segment factors stopped at their bounds ({', '.join(at[:8])}{', ...' if len(at) > 8 else ''}): "
                   "the markers pull the lengths further than allowed; the uniform start (height) or the "
                   "model is likely wrong", at_bounds=at, factors_at_bounds=len(groups), limit=BOUND_GROUPS_LIMIT,
                   bounds=list(bounds) if bounds else None)
    if at and check["ok"]:
        check["caution"] = f"segment factor at its bound ({', '.join(at)}): that length is held, not measured"
    return check


def _offset_box_check(summary: dict) -> dict:
    box = (summary.get("inputs", {}).get("options", {}) or {}).get("max_displacement")
    offsets = summary.get("marker_offsets") or {}
    if not box:
        return {}
    pinned = sorted(m for m, entry in offsets.items() if max(abs(float(v)) for v in entry.get("displacement_m", [0.0])) >= box * (1 - 1e-6))
    check = _check(len(pinned) < OFFSET_BOX_LIMIT,
                   f"marker offsets on the {1000 * box:.0f} mm box that bounds them ({', '.join(pinned[:8])}"
                   f"{', ...' if len(pinned) > 8 else ''}): these markers are where neither the model's sites nor the "
                   "priors allow; mislabelled markers (left and right swapped?), another marker set, or the wrong model",
                   at_box=pinned, box_m=float(box), limit=OFFSET_BOX_LIMIT)
    if pinned and check["ok"]:
        check["caution"] = f"marker offset on its {1000 * box:.0f} mm box ({pinned[0]}): its placement is held there, not fitted"
    return check


def _swap_check(summary: dict) -> dict:
    """Pairs of markers of one segment each calibrated onto the other's model site (`SWAP_MATCH`)."""
    offsets = summary.get("marker_offsets") or {}
    if not offsets:
        return {}
    pairs = _swapped_pairs(offsets, summary.get("markers") or {})
    items = [f"{a} and {b} (each moved {1000 * da:.0f} / {1000 * db:.0f} mm onto the other's site, {1000 * gap:.0f} mm "
             "apart)" for a, b, gap, da, db in pairs]
    return _check(not pairs, "markers that look swapped: " + "; ".join(items) + ": their labels are likely exchanged in the "
                  "trials (fix the labels, or give the markers their true sites)", swapped=[[a, b] for a, b, *_ in pairs])


def _swapped_pairs(offsets: dict, priors: dict) -> list:
    """[(a, b, m between their sites, |offset a| m, |offset b| m)] of `_swap_check`'s pairs."""
    by_body = {}
    for name, entry in sorted(offsets.items()):
        if "location_m" in entry and "displacement_m" in entry:  # (a summary of an older osimcal has no locations)
            by_body.setdefault(entry.get("body"), []).append(name)
    out = []
    for names in by_body.values():
        moved = {n: np.asarray(offsets[n]["displacement_m"], float) for n in names}
        at = {n: np.asarray(offsets[n]["location_m"], float) for n in names}
        site = {n: at[n] - moved[n] for n in names}
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                gap = float(np.linalg.norm(site[a] - site[b]))
                pulled = all(np.linalg.norm(moved[n]) > SWAP_PULL_SDS * priors.get(n, {}).get("sigma_m", 0.0) for n in (a, b))
                onto = max(np.linalg.norm(at[a] - site[b]), np.linalg.norm(at[b] - site[a])) < SWAP_MATCH * gap
                if pulled and onto:
                    out.append((a, b, gap, float(np.linalg.norm(moved[a])), float(np.linalg.norm(moved[b]))))
    return out


HEIGHT_START_MISMATCH = (0.10, 0.20)
"""The uniform factor fitted to the data and the one from the height may differ by this fraction
(model height from meshes or given; measured without meshes, which falls short) before the
inputs are taken to disagree (a wrong height, wrong marker units, another subject's trial)."""


def _height_agreement(start: dict) -> tuple[float, float] | None:
    """(gap, limit): how far the fitted uniform factor lies from the height's, as a fraction, and
    how far it may (`HEIGHT_START_MISMATCH`); None without a height."""
    factor, by_height = start.get("factor"), start.get("height_factor")
    if not factor or not by_height:
        return None
    return abs(factor / by_height - 1.0), HEIGHT_START_MISMATCH[1 if start.get("model_height_rough") else 0]


def _start_check(summary: dict) -> dict:
    start = summary.get("start") or {}
    agreement = _height_agreement(start)
    if agreement is None:
        return {}
    gap, limit = agreement
    factor, by_height = start["factor"], start["height_factor"]
    return {"start": _check(gap <= limit, f"the subject height and the markers disagree by {100 * gap:.0f} % (uniform factor "
                                          f"{by_height:.3f} from the height, {factor:.3f} fitted to the markers): a wrong height, "
                                          "wrong marker units, or a model height measured short (--model-height, --geometry)",
                            factor=factor, height_factor=by_height, limit=limit)}


def _history_errors(summary: dict) -> tuple:
    """(start, final, final on the start's frames) mean marker distances (m) of a calibration's
    history: the start is measured on the loop's frames, the final error (after a polish) on every
    frame, so the change from the start compares the loop's frames (`calibration_frames_error_m`)."""
    history = [h for h in summary.get("iterations") or [] if h.get("mean_error_m") is not None]
    if not history:
        return None, None, None
    last = history[-1]
    return history[0]["mean_error_m"], last["mean_error_m"], last.get("calibration_frames_error_m", last["mean_error_m"])


def _pooled(entries) -> float | None:
    """Mean marker distance (m) over the solved frames of calibration.json "ik" entries."""
    rows = [(e["mean_marker_distance_m"], e.get("frames", 0) - e.get("failed_frames", 0)) for e in entries
            if e.get("mean_marker_distance_m") is not None]
    n = sum(k for _, k in rows)
    return sum(m * k for m, k in rows) / n if n > 0 else None


def final_errors(ik: dict, history: list) -> dict:
    """The headline errors (m) of a calibration from its per-trial IK entries (calibration.json
    "ik", each with "static": bool) and its history: over the motion trials' frames (the headline:
    a static trial's many frames of one pose would outweigh the motion), the static trial's, every
    frame's, and the loop's calibration frames'. None where there is nothing to average."""
    static = next((n for n, e in ik.items() if e.get("static")), None)
    motion = [e for n, e in ik.items() if n != static]
    start, every, frames = _history_errors({"iterations": history})
    return {"motion_m": _pooled(motion) if motion else _pooled(ik.values()), "motion_trials": [n for n in ik if n != static],
            "static": static, "static_m": _pooled([ik[static]]) if static else None,
            "every_frame_m": _pooled(ik.values()), "calibration_frames_m": frames}


def loop_iterations(history: list) -> int:
    """The iterations of the calibration loop in `history` (calibration.json "iterations"), as the
    run counts them ("converged after N iterations"): the uniform start (iteration 0) and the
    polish are not iterations of the loop."""
    return sum(1 for h in history if h.get("iteration") not in (0, "polish"))


STAGE_FRAMES_RULE = 1
"""A geometric stage (the loop's, the polish) should fit on at least this many motion frames per
unknown of its most parametrised segment (its factor(s) and its markers' free offset components):
poses that differ are what tells a length from its markers' offsets (a static trial is one pose,
however many frames it has). Fewer is a caution: --frames 2 on gait2392 walk1 + static (its most
parametrised segment calcn_r: 1 factor and 6 markers' 18 offset components, so 19) fits the walk to
10.7 mm against 5.7 mm with the default 30 frames."""
MOTION_ABOVE_FIT = (1.5, 0.002)
"""The motion trials' final mean error above the calibration frames' by more than this ratio and
this many metres is a caution: the geometry fits the frames it was fitted on and not the motion
(--frames 2 on gait2392: 10.7 against 4.8 mm; the default: 5.7 against 6.3 mm)."""


def _stage_frames_check(summary: dict, errors: dict) -> dict:
    """Cautions on what the geometric stages fitted on (`STAGE_FRAMES_RULE`, `MOTION_ABOVE_FIT`)."""
    stage = summary.get("stage_frames") or {}
    notes = []
    need = STAGE_FRAMES_RULE * stage.get("unknowns_per_segment", 0)
    for key, what in (("loop_motion_frames", "the calibration loop"), ("polish_motion_frames", "the polish")):
        if key in stage and stage[key] < need:
            notes.append(f"{what} fitted on {stage[key]} motion frames, fewer than the {need} unknowns of its most "
                         f"parametrised segment ({stage.get('segment')}): too few poses to tell lengths from marker offsets "
                         "(more frames: --frames)")
    motion, fit = errors.get("motion_m"), errors.get("calibration_frames_m")
    ratio, margin = MOTION_ABOVE_FIT
    if motion is not None and fit is not None and motion > ratio * fit and motion - fit > margin:
        notes.append(f"the motion trials fit to {1000 * motion:.1f} mm, far above the {1000 * fit:.1f} mm of the calibration "
                     f"frames (more than {ratio:g} times and {1000 * margin:.0f} mm): the geometry fits the frames it was "
                     "fitted on, not the motion (more frames: --frames)")
    out = {"ok": True, **stage, "motion_m": motion, "calibration_frames_m": fit}
    if notes:
        out["caution"] = "; ".join(notes)
    return out


def _polish_check(summary: dict) -> dict:
    """The final geometric stage (the polish) must have converged: one stopped by its iteration
    cap leaves lengths and offsets short of the optimum the intervals describe."""
    polish = next((h for h in summary.get("iterations") or [] if h.get("iteration") == "polish"), {})
    if "solver_converged" not in polish:
        return {}
    return {"polish": _check(polish["solver_converged"],
                             f"the polish (the final geometric stage) stopped at its cap of {polish['solver_iterations']} "
                             "iterations, still lowering its cost: the lengths and offsets are not at their optimum "
                             "(a pose or a parameter on a bound, or a model the markers do not fit)",
                             iterations=polish["solver_iterations"])}


TRIAL_AGREEMENT = {"caution": (2.0, 0.005), "problem": (4.0, 0.010)}
"""A trial whose mean marker distance is above the other trials' (pooled over their solved frames)
by more than this ratio and this many metres is a caution, or a problem: one model does not fit
them all (a static of another subject, markers moved or relabelled between trials). Measured
(trial against the others, default options): gait2392 walk1 + static 8.2 against 5.7 mm (1.43,
+2.5 mm), gait10dof18musc subject01 walk + static 51.4 against 17.9 mm (2.86, +33 mm: a caution;
the 30 mm limit already fails it), the whole-body sample's four throws 2.2-2.4 mm (at most 1.09);
qa21 18, a static of another subject: 11.7 against 0.0 mm (a problem)."""


def _trial_agreement_check(trials: dict, frames: dict) -> dict:
    """Each trial's mean marker distance (m) against the other trials' (`TRIAL_AGREEMENT`); trials:
    {name: mean m or None}, frames: {name: solved frames}."""
    named = {n: m for n, m in trials.items() if m is not None and frames.get(n, 0) > 0}
    if len(named) < 2:
        return {}
    found = {}
    for n, m in named.items():
        others = sum(v * frames[o] for o, v in named.items() if o != n) / sum(frames[o] for o in named if o != n)
        for level in ("problem", "caution"):
            ratio, margin = TRIAL_AGREEMENT[level]
            if m > ratio * others and m - others > margin:
                found[n] = (level, m, others)
                break
    if not found:
        return {"trial_agreement": {"ok": True, "limits": TRIAL_AGREEMENT}}
    text = "; ".join(f"trial {n} fits to {1000 * m:.1f} mm against {1000 * o:.1f} mm for the other trials" for n, (_, m, o) in found.items())
    text += (" (more than {:g} times and {:.0f} mm): one model does not fit them all; another subject, or markers moved "
             "or relabelled between trials?")
    problem = any(level == "problem" for level, _, _ in found.values())
    ratio, margin = TRIAL_AGREEMENT["problem" if problem else "caution"]
    out = _check(not problem, text.format(ratio, 1000 * margin), limits=TRIAL_AGREEMENT, trials=sorted(found))
    if not problem:
        out["caution"] = text.format(ratio, 1000 * margin)
    return {"trial_agreement": out}


def calibration_health(summary: dict) -> dict:
    """Verdict on a calibration from its summary (calibration.json's content): the final mean
    marker distance, the change from the uniformly scaled start, the segment factors (band and
    bounds), the starting scale against the height, the polish's convergence, and the IK of every
    trial (markers off, failed or off frames, coordinates no measured marker determines)."""
    start, final, same_frames = _history_errors(summary)
    errors = summary.get("final_error") or final_errors(summary.get("ik") or {}, summary.get("iterations") or [])
    trials = {n: r.get("mean_marker_distance_m") for n, r in (summary.get("ik") or {}).items()}
    headline = errors["motion_m"] if errors.get("static") and errors.get("motion_m") is not None else final
    checks = {"mean_error": _mean_error_check(headline, "calibration" + (" (motion trials)" if errors.get("static") else ""),
                                              trials)}
    if start is not None:
        same_frames = np.inf if same_frames is None else same_frames  # None: every calibration frame failed
        checks["improvement"] = _check(not worse_than_start(start, same_frames),
                                       f"the calibration ended worse than its uniformly scaled start on the calibration "
                                       f"frames ({1000 * start:.1f} -> {1000 * same_frames:.1f} mm)", start_m=start, final_m=same_frames)
    factors = {b: _flat(f) for b, f in summary.get("factors", {}).items()}
    checks["factor_band"] = _band_check(factors, *_size_reference(summary))
    checks["factor_bounds"] = _bounds_check(summary, factors)
    box = _offset_box_check(summary)
    if box:
        checks["offset_box"] = box
    swapped = _swap_check(summary)
    if swapped:
        checks["swapped_markers"] = swapped
    checks.update(_start_check(summary))
    checks.update(_polish_check(summary))
    stage = _stage_frames_check(summary, errors)
    if summary.get("stage_frames") or stage.get("caution"):
        checks["stage_frames"] = stage
    held_out = summary.get("out_of_sample") or {}
    if held_out.get("scheme") == "none" and held_out.get("reason"):
        checks["out_of_sample"] = {"ok": True, "caution": f"out-of-sample error not measured: {held_out['reason']}"}
    ik = summary.get("ik", {})
    checks.update(_trial_agreement_check(trials, {n: r.get("frames", 0) - r.get("failed_frames", 0) for n, r in ik.items()}))
    if ik:
        if any("off" in r for r in ik.values()):
            checks["off_markers"] = _off_markers_check({f"trial {n}": (r.get("off"), r.get("frames", 0)) for n, r in ik.items()})
        checks["failed_frames"] = _failed_frames_check({n: (r.get("failed_frames", 0), r.get("frames", 0)) for n, r in ik.items()},
                                                        {n: r.get("empty_frames", (0, 0)) for n, r in ik.items()},
                                                        {n: r.get("off") for n, r in ik.items()})
        checks["determined"] = _determined_check({f"trial {n}": (r.get("undetermined", {}), r.get("frames", 0)) for n, r in ik.items()})
        lying = {n: r for n, r in ik.items() if r.get("root_tilt_deg") is not None}
        if lying:
            name, worst = max(lying.items(), key=lambda item: item[1]["root_tilt_deg"])
            upright = _upright_check(worst.get("root_body"), worst["root_tilt_deg"], f"trial {name}" if len(ik) > 1 else "IK")
            checks = {"upright": upright, **checks}  # first: a model lying down explains the other problems
    return verdict(checks)


OUTLIER_Z = 5.0
"""A calibration's length this many robust SDs from the median of the others' is an outlier."""
OUTLIER_FLOOR = 0.02
"""The robust SD is taken as at least this fraction of the median length (identical lengths)."""


def outliers(values: dict, verdicts: dict | None = None) -> dict:
    """{calibration: [reasons]} of the calibrations to leave out of the means across calibrations:
    those whose verdict is not trustworthy, and, among three or more, those with a length more than
    `OUTLIER_Z` robust SDs (1.4826 x the median absolute deviation, at least `OUTLIER_FLOOR` of the
    median) from the median. values: {calibration: {length: m}}; verdicts: {calibration: verdict}."""
    out = {name: ["not trustworthy: " + "; ".join(v.get("problems") or [])]
           for name, v in (verdicts or {}).items() if v and not v.get("trustworthy", True)}
    lengths = sorted({k for v in values.values() for k in v})
    for length in lengths:
        named = {n: v[length] for n, v in values.items() if v.get(length) is not None and math.isfinite(v[length])}
        if len(named) < 3:
            continue
        xs = sorted(named.values())
        median = _median(xs)
        scale = max(1.4826 * _median([abs(x - median) for x in xs]), OUTLIER_FLOOR * abs(median))
        for n, x in named.items():
            if scale > 0 and abs(x - median) > OUTLIER_Z * scale:
                out.setdefault(n, []).append(f"{length} = {1000 * x:.1f} mm, the others' median {1000 * median:.1f} mm")
    return out


def _median(xs: list) -> float:
    xs = sorted(xs)
    k = len(xs) // 2
    return xs[k] if len(xs) % 2 else 0.5 * (xs[k - 1] + xs[k])
