"""Segment lengths as the paper names them, and their repeatability across calibrations
(Table 1 of Muller et al. 2015: sigma_n and epsilon_n).

A named length is the distance between two joint centres of the calibrated model in its default
pose, each centre named by the child body of its joint (the origin of that joint's child frame):

=============  ===============================  ==========================================
length          whole-body model (models/osim)   gait2392-like models (gait2392, Rajagopal)
=============  ===============================  ==========================================
pelvis width    hip_r - hip_l                    femur_r - femur_l (the same joints)
thigh R/L       hip - knee (femur - tibia)       femur - tibia
shank R/L       knee - ankle (tibia - talus)     tibia - talus
trunk height    lumbar - neck (thorax - head)    torso - head / torso - neck, when present
upper arm R/L   shoulder - elbow (humerus-ulna)  humerus - ulna, when present
lower arm R/L   elbow - wrist (ulna - hand)      ulna - hand, when present
=============  ===============================  ==========================================

A length whose bodies the model lacks is left out. Every segment also has its 'parent->child'
length (proximal joint centre to the child's joint centre, `calibration.json`'s
``segment_lengths_m``).

sigma_n = SD / mean of a length across the calibrations (SD with ddof=1, at least two values);
epsilon_n = mean over the calibrations of |L_i - L_ref| / L_ref, with L_ref from a second
method (a CSV of ``name,length`` rows, metres, or millimetres when the header says ``mm``; or
another run's ``report_lengths.csv``, its calibrated length or, over several calibrations, their
mean).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError

__all__ = ["PAPER_LENGTHS", "joint_centres", "paper_pairs", "paper_lengths", "model_lengths", "reference_lengths",
           "read_compare", "repeatability", "LengthRows", "gather_lengths"]

# name -> alternatives, each a pair of joint-child bodies whose joint centres span the length
PAPER_LENGTHS = {
    "pelvis width": (("femur_r", "femur_l"),),
    "thigh R": (("femur_r", "tibia_r"),),
    "thigh L": (("femur_l", "tibia_l"),),
    "shank R": (("tibia_r", "talus_r"),),
    "shank L": (("tibia_l", "talus_l"),),
    "trunk height": (("thorax", "head"), ("torso", "head"), ("torso", "neck")),
    "upper arm R": (("humerus_r", "ulna_r"),),
    "upper arm L": (("humerus_l", "ulna_l"),),
    "lower arm R": (("ulna_r", "hand_r"),),
    "lower arm L": (("ulna_l", "hand_l"),),
}


def joint_centres(model) -> dict:
    """{child body name: (3,) position (m) in ground of its joint's centre} in the default pose."""
    X = model.body_transforms(np.asarray(model.default_q, dtype=float)[None])[0]
    return {model.bodies[j.child].name: (X[j.child] @ np.asarray(j.X_B_M))[:3, 3] for j in model.joints}


def paper_pairs(model) -> dict:
    """{paper name: (body a, body b)}: the joint-child pair that spans each named length the model allows."""
    centres = {model.bodies[j.child].name for j in model.joints}
    out = {}
    for name, alternatives in PAPER_LENGTHS.items():
        pair = next(((a, b) for a, b in alternatives if a in centres and b in centres), None)
        if pair is not None:
            out[name] = pair
    return out


def paper_lengths(model) -> dict:
    """{paper name: length (m)} for the named lengths the model's bodies allow."""
    centres = joint_centres(model)
    return {name: float(np.linalg.norm(centres[a] - centres[b])) for name, (a, b) in paper_pairs(model).items()}


def model_lengths(model) -> dict:
    """{name: m}: the paper's named lengths and every 'parent->child' segment length of a model as it is."""
    from ..calibration.geometry import segment_lengths

    return {**paper_lengths(model), **segment_lengths(model)}


@dataclass
class LengthRows:
    """The lengths of the calibrations in an output folder, one row per distinct length.

    rows : [(label, segment key or None)]: a named length that is also a segment's
        'parent->child' length is one row ("thigh R", "femur_r->tibia_r"); values, generic and
        intervals are keyed by label. values {calibration: {label: m}}; generic {calibration:
        {label: m}} (the model before scaling); uniform {calibration: factor} (the start is the
        generic model times it); intervals {calibration: {label: (low, high) m}}; status
        {calibration: {label: "measured" | "follows PARENT"}} when calibration.json says.
    """

    rows: list
    values: dict
    generic: dict
    uniform: dict
    intervals: dict
    status: dict


def gather_lengths(results, problems: list) -> LengthRows:
    """The lengths of every calibration of `results`: the paper's named lengths from each
    calibrated .osim, the 'parent->child' lengths of its calibration.json, named once."""
    from .results import load_quietly

    rows, values, generic, uniform, intervals, status = [], {}, {}, {}, {}, {}
    generic_models = {}  # model file -> the generic model (calibrations of one model read it once)
    for cal in results.calibrations:
        calibrated = cal.calibrated_model(problems)
        summary = cal.summary
        segments = {k: float(v) for k, v in (summary.get("segment_lengths_m") or {}).items()}
        aliases = {name: f"{a}->{b}" for name, (a, b) in paper_pairs(calibrated).items()} if calibrated else {}
        named = paper_lengths(calibrated) if calibrated else {}
        merged = {key: name for name, key in aliases.items() if key in segments}
        mine = {}
        for name, value in named.items():
            key = aliases[name] if aliases[name] in segments else None
            mine[name] = segments[key] if key else value
            if (name, key) not in rows:
                rows.append((name, key))
        for key, value in segments.items():
            if key not in merged:
                mine[key] = value
                if (key, key) not in rows:
                    rows.append((key, key))
        values[cal.name] = mine
        labels = {key: name for key, name in merged.items()} | {k: k for k in segments if k not in merged}
        model_file = (summary.get("inputs") or {}).get("model_file")
        if model_file and named and model_file not in generic_models:
            generic_models[model_file] = load_quietly(model_file, problems, f"calibration {cal.name}: the generic model")
        original = generic_models.get(model_file) if named else None
        base = {k: float(v) for k, v in (summary.get("generic_segment_lengths_m") or {}).items()}
        if "uniform_segment_lengths_m" not in summary and summary.get("uniform_factor"):
            base = {k: v / summary["uniform_factor"] for k, v in base.items()}  # older files held the uniform start there
        generic[cal.name] = {labels.get(k, k): v for k, v in base.items()} | (
            {n: v for n, v in paper_lengths(original).items() if n not in merged.values()} if original else {})
        uniform[cal.name] = summary.get("uniform_factor")
        boot = (summary.get("uncertainty") or {}).get("lengths_m") or {}
        table = summary.get("lengths") or {}
        intervals[cal.name] = {labels.get(k, k): tuple(v["ci95"]) for k, v in boot.items() if v.get("ci95")}
        intervals[cal.name].update({labels.get(k, k): tuple(v["ci95"]) for k, v in table.items() if v.get("ci95")})
        status[cal.name] = {labels.get(k, k): _status(v) for k, v in table.items() if "measured" in v}
    named_first = [r for r in rows if r[0] in PAPER_LENGTHS] + [r for r in rows if r[0] not in PAPER_LENGTHS]
    return LengthRows(named_first, values, generic, uniform, intervals, status)


def _status(entry: dict) -> str:
    """What a calibration's lengths table says of one length: measured (with the priors' share of
    its variance), hardly measured (the priors set it), or the segment it follows."""
    if not entry.get("measured", True):
        return f"follows {entry.get('follows', 'its parent')}"
    if "prior_share" not in entry:
        return "measured"
    share = f"priors' share {100 * entry['prior_share']:.0f} %"
    return f"hardly measured: {share}" if entry.get("measured_by") == "the priors" else f"measured ({share})"


def reference_lengths(references: dict) -> dict:
    """{label: {name: m}} of reference models ({label: .osim path}); errors name the file."""
    import warnings

    from ..errors import OsimcalError, OsimcalWarning
    from ..model import load_model

    out = {}
    for label, path in references.items():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", OsimcalWarning)
                out[label] = model_lengths(load_model(path))
        except (OsimcalError, OSError) as exc:
            raise ConfigError(f"{path}: cannot read the reference model '{label}': {exc}") from None
    return out


PLAUSIBLE_LENGTH_M = (0.001, 3.0)  # a human segment length (m): anything outside is a unit slip


def read_compare(path) -> dict:
    """Reference lengths {name: m} from a CSV: a header row, then ``name,length`` rows, in m, or in
    mm when the header says "mm"; or osimcal's own report_lengths.csv (header 'length,segment,...'):
    its calibrated column, or 'mean_mm' over several calibrations (rows without a value skipped).
    ConfigError naming the file and row for a length that is not a number or not a plausible human
    segment length (`PLAUSIBLE_LENGTH_M`)."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = [r for r in csv.reader(handle) if r and any(c.strip() for c in r)]
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the comparison lengths: {exc}") from None
    if len(rows) < 2:
        raise ConfigError(f"{path}: expected a header row and at least one 'name,length' row")
    header = [c.strip().lower() for c in rows[0]]
    if header[:2] == ["length", "segment"] and len(header) > 2:  # a report_lengths.csv
        column = header.index("mean_mm") if "mean_mm" in header else 2
        unit = ("mm", f"column '{rows[0][column].strip()}' of osimcal's report_lengths.csv")
        pairs = [(n, r[0], r[column] if column < len(r) else "") for n, r in enumerate(rows[1:], start=2)]
        return {name.strip(): _metres(path, n, name, text, unit, f"a number in {unit[1]}, got {text!r}")
                for n, name, text in pairs if text.strip()}
    in_mm = "mm" in ",".join(rows[0]).lower()
    unit = ("mm", "the header says mm") if in_mm else ("m", "a header naming mm, such as 'name,length_mm', makes them mm")
    out = {}
    for lineno, row in enumerate(rows[1:], start=2):
        if len(row) < 2:
            raise ConfigError(f"{path}: row {lineno}: expected 'name,length' with a number, got {row!r}")
        out[row[0].strip()] = _metres(path, lineno, row[0], row[1], unit, f"'name,length' with a number, got {row!r}")
    return out


def _metres(path, lineno: int, name: str, text: str, unit: tuple, expected: str) -> float:
    """The length (m) of a --compare CSV's cell `text`, read in unit[0] ('m' or 'mm', unit[1] says
    why); ConfigError naming the file and row when it is not a number (saying it `expected`) or no
    human segment length."""
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{path}: row {lineno}: expected {expected}") from None
    metres = value * (1e-3 if unit[0] == "mm" else 1.0)
    lo, hi = PLAUSIBLE_LENGTH_M
    if not (math.isfinite(metres) and lo < metres <= hi):
        raise ConfigError(f"{path}: row {lineno} ({name.strip()}): {text.strip()} {unit[0]} cannot be a human segment "
                          f"length (expected {lo:g} to {hi:g} m); lengths are read in {unit[0]} ({unit[1]})")
    return metres


def repeatability(values, reference: float | None = None) -> dict:
    """mean, sd, sigma_n, epsilon_n of one length's values (m) over the calibrations (None when undefined)."""
    v = np.array([x for x in values if x is not None], dtype=float)
    mean = float(v.mean()) if v.size else None
    sd = float(v.std(ddof=1)) if v.size > 1 else None
    return {"mean": mean, "sd": sd, "sigma_n": sd / mean if sd is not None and mean else None,
            "epsilon_n": float(np.mean(np.abs(v - reference) / reference)) if reference and v.size else None}
