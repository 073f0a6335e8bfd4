"""An anthropometric prior on segment lengths given the subject's height (and sex).

Means: de Leva 1996 (J Biomech 29:1223, Table 4: joint-centre segment lengths of a 1.741 m male
and a 1.735 m female reference, taken proportional to stature): thigh (hip to knee centre),
shank (knee centre to lateral malleolus), upper arm (shoulder to elbow centre), forearm (elbow
to wrist centre); without a sex, the mean of both. The model's lengths are recognised by their
segments' names (femur -> tibia, tibia -> talus/foot, humerus -> ulna/radius, radius/ulna -> hand).

Spread: segment lengths vary about 5 % (SD) between people of one stature. This is an
assumption, not a table value: long-bone lengths correlate with stature at about r = 0.7-0.8
and vary about 5-6 % in a population whose stature varies about 4 %, which leaves 3.5-4 %
given stature, and de Leva's endpoints are not exactly the model's joint centres. Left and
right lengths of one segment correlate at 0.9 (bilateral asymmetry of about 2 %); other pairs
are taken as independent. The prior is a multivariate normal with these.

It is weak by default ("weak": SDs doubled, so it only holds lengths the markers barely see);
"full" uses the SDs as they are, "off" leaves the lengths to the markers. calibration.json shows,
whichever is chosen, each recognised length's distance from the prior in (undoubled) SDs: a large
one flags a model or marker problem, which the prior must not hide.
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import ConfigError
from .geometry import segment_length_jacobian, segment_lengths
from .identifiability import length_status
from .parameters import mirror_name
from .stage1 import FactorPrior

__all__ = ["length_prior", "recognise", "LENGTH_RATIO", "RELATIVE_SD", "MODES"]

LENGTH_RATIO = {  # segment length / stature, de Leva 1996 Table 4 (male 1.741 m, female 1.735 m)
    "thigh": {"male": 0.4222 / 1.741, "female": 0.3685 / 1.735},
    "shank": {"male": 0.4340 / 1.741, "female": 0.4323 / 1.735},
    "upper arm": {"male": 0.2817 / 1.741, "female": 0.2751 / 1.735},
    "forearm": {"male": 0.2689 / 1.741, "female": 0.2643 / 1.735},
}
RELATIVE_SD = 0.05
BILATERAL_CORRELATION = 0.9
MODES = {"off": None, "weak": 2.0, "full": 1.0}  # mode -> factor on the SDs in the objective

_SEGMENTS = (  # (segment, parent body pattern, child body pattern)
    ("thigh", r"femur|thigh", r"tibia|shank|leg"),
    ("shank", r"tibia|shank", r"talus|foot|calc|ankle"),
    ("upper arm", r"humer|upperarm|uparm", r"ulna|radius|forearm|elbow"),
    ("forearm", r"ulna|radius|forearm", r"hand|lunate|wrist|carp"),
)


def recognise(length_name: str) -> str | None:
    """The anthropometric segment of a 'parent->child' length, or None."""
    parent, _, child = length_name.lower().partition("->")
    for segment, p, c in _SEGMENTS:
        if re.search(p, parent) and re.search(c, child):
            return segment
    return None


def _bilateral(a: str, b: str) -> bool:
    """Whether two lengths are one segment's left and right (their parents mirror each other)."""
    return recognise(a) == recognise(b) and mirror_name(a.split("->")[0]) == b.split("->")[0]


def _mean_ratio(segment: str, sex) -> float:
    table = LENGTH_RATIO[segment]
    return table[sex] if sex else 0.5 * (table["male"] + table["female"])


def length_prior(model, params, k_base, height, mode: str = "weak", sex=None):
    """(FactorPrior of the recognised measured lengths, or None; {length: {"segment",
    "prior_mean_m", "prior_sd_m"}}) for a subject of `height` (m). None and {} without a height."""
    if mode not in MODES:
        raise ConfigError(f"anthropometry must be one of {', '.join(MODES)}, got '{mode}'")
    if sex not in (None, "male", "female"):
        raise ConfigError(f"sex must be 'male' or 'female' (or not given), got '{sex}'")
    if height is None:
        return None, {}
    status = length_status(model, params)
    names = [n for n in segment_lengths(model) if recognise(n) and status[n]["measured"]]
    if not names:
        return None, {}
    mean = np.array([_mean_ratio(recognise(n), sex) * height for n in names])
    sd = RELATIVE_SD * mean
    R = np.eye(len(names))
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            if i != j and _bilateral(a, b):
                R[i, j] = BILATERAL_CORRELATION
    entries = {n: {"segment": recognise(n), "prior_mean_m": float(m), "prior_sd_m": float(s)} for n, m, s in zip(names, mean, sd)}
    if MODES[mode] is None:
        return None, entries
    all_names, J = segment_length_jacobian(model, k_base)
    B = len(model.bodies)
    slopes = (np.repeat(k_base, 3)[:, None] * params.tie_matrix()).reshape(B, 3, params.n_factors)
    A = np.einsum("lba,bap->lp", J[[all_names.index(n) for n in names]], slopes)  # lengths = A kappa
    scale = MODES[mode] * sd
    L = np.linalg.cholesky(R * np.outer(scale, scale))
    return FactorPrior(np.linalg.solve(L, A), np.linalg.solve(L, mean)), entries
