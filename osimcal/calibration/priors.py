"""Prior on marker placement: each free axis of each uncertain marker has an offset from its
model site with a prior SD sigma, by the marker's class.

- **landmark**: a marker on palpated bone. The model site is where the model's author put the
  landmark; the subject's marker differs by the palpation error. Repeated palpations of the
  same subcutaneous landmark by one examiner lie 8 mm apart on average (lateral knee, PSIS;
  Simmonds & Kumar 1993, Int J Ind Ergon 11:145), i.e. about 4.5 mm per axis (the mean distance
  of two draws with per-axis SD s in the skin plane is 1.77 s); between examiners 12 mm (knee)
  to 25 mm (PSIS). Hence 5 mm for the points a protocol palpates (iliac spines, sacrum,
  epicondyles, malleoli, heel, metatarsal heads, acromion, C7, sternum, styloids: one
  examiner, one session). Broad or deep sites without a palpable point (greater trochanter,
  thoracic spinous processes, the dorsum of the midfoot) vary by about 15-20 mm (Della Croce et
  al. 1999, Med Biol Eng Comput 37:62): 10 mm.
- **tracking**: cluster, wand, headband and other soft-tissue markers. Their site is arbitrary
  (wherever the lab stuck the wand), and skin moves them 10-30 mm relative to the bone
  (Leardini et al. 2005, Gait Posture 21:212, thigh worst). 30 mm.
- **unclassified**: names that say nothing, and virtual points (joint centres, midpoints,
  video keypoints): 15 mm.

The class comes from the marker's name (`NAME_RULES`: common lab names, those of OpenSim's
gait2392/Rajagopal sets, Plug-in-Gait, OpenCap, CusToM/the whole-body set). Where the name says
nothing, geometry decides: three or more such markers riding one segment, away from its joint
centres and landmarks, form a cluster, so they are tracking markers (AddBiomechanics makes the
same split, with triads set to tracking). Then, in this order, a sidecar beside the model
(``<model>_marker_priors.json``), the setup file and the command line override it.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError, did_you_mean
from ..model.types import GROUND

__all__ = ["MarkerPrior", "CLASSES", "CLASS_SIGMA", "NAME_RULES", "classify_name", "marker_priors", "read_prior_sidecar",
           "check_prior_entry", "check_sigma", "sidecar_path"]

CLASSES = ("landmark", "tracking", "unclassified")

CLASS_SIGMA = {"landmark": 0.005, "tracking": 0.030, "unclassified": 0.015}
"""Default prior SD (m) per free axis, by class (see module docstring for the sources)."""

MAX_SIGMA = 0.2
"""Largest prior SD (m) a user may give. The widest default is 30 mm (tracking markers) and the
offsets are held in a box of `CalibrationOptions.max_displacement` (100 mm) per axis: an SD of twice
that box holds nothing, so a larger value is a millimetre figure given as metres (5 for 5 mm)."""

BROAD_LANDMARK_SIGMA = 0.010
"""Prior SD (m) of broad or deep landmarks (trochanter, thoracic spine, midfoot)."""

CLUSTER_MIN_MARKERS = 3
CLUSTER_CLEARANCE = 0.04
"""A cluster's markers lie this far (m, generic model) from the segment's joint centres and landmarks."""

_WORDS = r"[A-Z]+(?![a-z])\d*|[A-Z]?[a-z]+\d*|\d+[a-z]*"
_SIDES = {"r", "l", "right", "left"}
# Plug-in-Gait / CusToM style codes written with the side letter glued on (RASI, LKNE, RTARI).
_CODES = {"asi", "psi", "kne", "kni", "ank", "ane", "ani", "hee", "toe", "mt1", "mt2", "mt5", "tar", "tari", "sho", "elb",
          "wra", "wrb", "wri", "hum", "rad", "car", "fin", "thi", "tib", "upa", "frm", "fhd", "bhd", "bak", "bac", "fwt",
          "bwt", "hjc", "kjc", "ajc", "ejc", "wjc", "gtr", "med", "lat"}

# (pattern on the marker's words, class, sigma (m), what it is, the bodies it may ride: a body-name
# pattern, or None for any); first match wins. A landmark riding another body than its bone
# (an acromion marker on a torso without a scapula) moves relative to that body as the bone does:
# it is demoted to unclassified.
_L, _BROAD = CLASS_SIGMA["landmark"], BROAD_LANDMARK_SIGMA
NAME_RULES = (
    (r"^[LR](Hip|Knee|Ankle|Shoulder|Elbow|Wrist|Heel|BigToe|SmallToe|Eye|Ear)$", "unclassified", CLASS_SIGMA["unclassified"],
     "video keypoint (pose-estimator name)", None),
    (r"\b(hjc|kjc|ajc|ejc|wjc|jc|joint|ground|mid|cent\w*|center|centre|origin|virtual|mass)\b", "unclassified",
     CLASS_SIGMA["unclassified"], "virtual point (joint centre, midpoint, projection)", None),
    (r"\b(nose|eyes?|ears?|neck|hip|big|small|thumb|index|pinky|mouth)\b", "unclassified", CLASS_SIGMA["unclassified"],
     "video keypoint", None),
    (r"\b(thigh\d*|thi|th\d+|shank\d*|sh\d+|shin|tib|calf|upa|upper arm|upperarm|frm|forearm|biceps?|triceps?|wand\w*|"
     r"cluster\w*|tracking|fhd|bhd|headband|glass\d*|bak|bac|back|plate\d*)\b", "tracking", CLASS_SIGMA["tracking"],
     "cluster, wand, headband or soft-tissue marker", None),
    (r"\b(asis|asi|psis|psi|sacr\w*|s2|iliac|ilium|crest|fwt|bwt)\b", "landmark", _L, "iliac spine or sacrum",
     r"pelvis|sacrum|hip"),
    (r"\b(trochanter|gtr)\b", "landmark", _BROAD, "greater trochanter", r"femur|thigh"),
    (r"\b(t\d+|l\d|spine)\b", "landmark", _BROAD, "spinous process", r"thorax|torso|trunk|spine|back|lumbar|abdomen|chest"),
    (r"\b(midfoot)\b", "landmark", _BROAD, "midfoot", r"calc|foot|talus|navic|midfoot"),
    (r"^(?!.*\b(humer\w*|elbow)\b).*\b(knee|kne|kni|mknee|epicondyle\w*|ep[lm]|condyle)\b", "landmark", _L, "knee epicondyle",
     r"femur|tibia|thigh|shank|knee|leg|patella"),
    (r"\b(ankle|ank|ane|ani|mankle|malleol\w*)\b", "landmark", _L, "malleolus", r"tibia|fibula|shank|leg|talus|ankle"),
    (r"\b(heel|hee|calc\w*|toe|mt\d|\d?meta\w*|tar|tari)\b", "landmark", _L, "heel, metatarsal head or toe",
     r"calc|foot|toe|talus"),
    (r"\b(acromi\w*|sho|shoulder|ac|acc|aa|ai|ts)\b", "landmark", _L, "acromion or scapular landmark",
     r"scapula|clavicle|shoulder|acromion"),
    (r"\b(c7|clav\w*|strn|sternum|ij|px|xiphoid|sc)\b", "landmark", _L, "C7, sternum or clavicle",
     r"thorax|torso|trunk|spine|back|neck|chest|clavicle|abdomen"),
    (r"\b(elbow|elb|melbow|lelbow|hum|humer\w*|rad|ep|epicondyle\w*)\b", "landmark", _L, "elbow epicondyle",
     r"humer|ulna|radius|elbow|arm"),
    (r"\b(wrist|wr[aib]|lwrist|mwrist|styloid)\b", "landmark", _L, "styloid process", r"radius|ulna|hand|forearm|wrist|carp"),
    (r"\b(car|fin|mcp|knuckle|hand)\b", "landmark", _L, "hand landmark", r"hand|finger|carp|metacarp|radius|ulna"),
    (r"\b(head|top|vertex|skull)\b", "unclassified", CLASS_SIGMA["unclassified"], "head marker", None),
)


@dataclass(frozen=True)
class MarkerPrior:
    """A marker's prior: class, SD (m) per free axis, free axes ('' for a fixed marker), and where
    the class came from ("name rule" | "cluster" | "sidecar" | "setup" | "cli") with the reason."""

    name: str
    cls: str
    sigma: float
    free_axes: str
    source: str
    reason: str

    def summary(self, offset=None) -> dict:
        """The calibration.json entry (offset (3,) m in the body frame, when calibrated)."""
        out = {"class": self.cls, "sigma_m": self.sigma, "free_axes": self.free_axes, "source": self.source,
               "reason": self.reason}
        if offset is not None:
            out["offset_m"] = [float(v) for v in offset]
        return out


def _words(name: str) -> str:
    """A marker name as lower-case words without side tokens: 'R.Knee.Lat' -> 'knee lat',
    'RASI' -> 'asi', 'r_thigh1_study' -> 'thigh1', 'MidASIS' -> 'mid asis'."""
    name = re.sub(r"_study$", "", name, flags=re.IGNORECASE)
    out = []
    for part in re.split(r"[._\-\s]+", name):
        for word in re.findall(_WORDS, part):
            low = word.lower()
            if word.isupper() and len(low) >= 4 and low[0] in "rl" and low[1:] in _CODES:
                low = low[1:]
            if low not in _SIDES:
                out.append(low)
    return " ".join(out)


def classify_name(name: str, body: str | None = None):
    """(class, sigma (m), reason) from a marker's name and the name of the body it rides, or
    None when no rule matches. Patterns starting with '^' apply to the raw name, the others to
    its words (`_words`)."""
    words = _words(name)
    for pattern, cls, sigma, what, bones in NAME_RULES:
        if re.search(pattern, name if pattern.startswith("^[LR]") else words):
            if bones and body is not None and not re.search(bones, body.lower()):
                return "unclassified", CLASS_SIGMA["unclassified"], f"{what} riding {body}, which moves relative to its bone"
            return cls, sigma, what
    return None


def _joint_centres(model, body: int) -> np.ndarray:
    """(J, 3) the joint centres of a body in its own frame: its own joint's and its children's."""
    points = [model.joints[model.bodies[body].joint].X_B_M[:3, 3]]
    points += [j.X_P_F[:3, 3] for j in model.joints if j.parent == body]
    return np.array(points)


def _clusters(model, unnamed: list[int], landmarks: list[int]) -> set:
    """Indices (into model.markers) of unnamed markers that form clusters (see module docstring)."""
    out = set()
    for body in {model.markers[m].body for m in unnamed} - {GROUND}:
        on_body = [m for m in unnamed if model.markers[m].body == body]
        anchors = [_joint_centres(model, body)] + [model.markers[m].location_in_body[None] for m in landmarks
                                                    if model.markers[m].body == body]
        anchors = np.concatenate(anchors)
        away = [m for m in on_body
                if np.linalg.norm(anchors - model.markers[m].location_in_body, axis=1).min() >= CLUSTER_CLEARANCE]
        if len(away) >= CLUSTER_MIN_MARKERS:
            out.update(away)
    return out


def as_spec(spec):
    """A class name -> {"class": ...}, a number -> {"sigma_m": ...}; anything else as it is."""
    if isinstance(spec, str):
        return {"class": spec}
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return {"sigma_m": spec}
    return spec


def check_prior_entry(name, spec, where: str, marker_names) -> dict:
    """One override entry as {"class": ..., "sigma_m": ...} (either may be missing); ConfigError
    naming `where` and the entry for an unknown marker or class, or a sigma that is not a
    positive finite number. `spec`: a class name, a number (sigma in m) or a dict of both."""
    if name not in marker_names:
        raise ConfigError(f"{where}: entry '{name}': no marker of that name in the model{did_you_mean(name, marker_names)}")
    spec = as_spec(spec)
    if not isinstance(spec, dict) or not spec or set(spec) - {"class", "sigma_m"}:
        raise ConfigError(f"{where}: entry '{name}': expected a class ({', '.join(CLASSES)}), a sigma in m, "
                          f"or {{\"class\": ..., \"sigma_m\": ...}}, got {spec!r}")
    if "class" in spec and spec["class"] not in CLASSES:
        raise ConfigError(f"{where}: entry '{name}': unknown class '{spec['class']}' (one of {', '.join(CLASSES)})")
    if "sigma_m" in spec:
        spec = dict(spec, sigma_m=check_sigma(spec["sigma_m"], f"{where}: entry '{name}'", name))
    return spec


def check_sigma(sigma, where: str, name: str) -> float:
    """A prior SD (m) as a float: positive, finite and at most `MAX_SIGMA`; ConfigError starting with
    `where` and naming the marker (or class) `name` otherwise."""
    ok = isinstance(sigma, (int, float)) and not isinstance(sigma, bool) and math.isfinite(sigma) and sigma > 0
    if not ok:
        raise ConfigError(f"{where}: sigma must be a positive number of metres, got {sigma!r}")
    if sigma > MAX_SIGMA:
        example = f"{sigma / 1000:g} for {sigma:g} mm" if sigma >= 1 else "0.005 for 5 mm"
        raise ConfigError(f"{where}: sigma {sigma:g} m for {name} is not plausible for a marker offset (at most "
                          f"{MAX_SIGMA:g} m): give metres ({example})")
    return float(sigma)


def sidecar_path(model_file) -> Path:
    return Path(model_file).with_name(Path(model_file).stem + "_marker_priors.json")


def read_prior_sidecar(model_file, marker_names) -> dict:
    """The overrides of ``<model stem>_marker_priors.json`` beside a model ({} when absent):
    {marker: {"class"?, "sigma_m"?}}, each entry checked (`check_prior_entry`)."""
    path = sidecar_path(model_file)
    if not path.exists():
        return {}
    try:
        table = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read the marker priors: {exc}") from None
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: expected an object {{marker: class, sigma or {{class, sigma_m}}}}")
    return {name: check_prior_entry(name, spec, str(path), marker_names) for name, spec in table.items()}


def marker_priors(model, free_axes: dict, overrides=(), class_sigma: dict | None = None) -> dict:
    """{marker name: MarkerPrior} for every model marker.

    free_axes : {marker: axes such as "xz"} of the uncertain markers.
    overrides : (source, {marker: {"class"?, "sigma_m"?}}[, where]) entries, applied in order
        (later wins).
    class_sigma : per-class default SD (m) replacing `CLASS_SIGMA` (and the broad landmarks' when
        "landmark" is given).
    """
    sigmas = dict(CLASS_SIGMA, **(class_sigma or {}))
    named, unnamed = {}, []
    for i, marker in enumerate(model.markers):
        found = classify_name(marker.name, model.bodies[marker.body].name if marker.body >= 0 else "ground")
        if found is None:
            unnamed.append(i)
        else:
            cls, sigma, what = found
            custom = bool(class_sigma) and cls in class_sigma
            named[i] = (cls, sigmas[cls] if custom else sigma, what)
    landmarks = [i for i, v in named.items() if v[0] == "landmark"]
    clusters = _clusters(model, unnamed, landmarks)
    out = {}
    for i, marker in enumerate(model.markers):
        if i in named:
            cls, sigma, what = named[i]
            source, reason = "name rule", what
        elif i in clusters:
            cls, sigma, source = "tracking", sigmas["tracking"], "cluster"
            reason = f"one of {CLUSTER_MIN_MARKERS} or more unnamed markers on {model.bodies[marker.body].name}, away from its joints"
        else:
            cls, sigma, source, reason = "unclassified", sigmas["unclassified"], "name rule", "no rule matched"
        out[marker.name] = MarkerPrior(marker.name, cls, float(sigma), free_axes.get(marker.name, ""), source, reason)
    for source, table, *_ in overrides:
        for name, spec in table.items():
            spec, old = as_spec(spec), out[name]
            cls = spec.get("class", old.cls)
            sigma = spec.get("sigma_m", old.sigma if cls == old.cls else sigmas[cls])
            out[name] = MarkerPrior(name, cls, float(sigma), old.free_axes, source, f"set by the {source}")
    return out
