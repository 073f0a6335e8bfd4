"""Issue #14's targets on synthetic subjects made by OpenSim (one seed per case here; several in
`python bench/truth.py`): osimcal's lengths, intervals and marker placements against the truth,
and against OpenSim's Scale + IK on the same files. Lengths are measured by OpenSim on each
output model. Targets osimcal does not reach yet are strict xfails: they fail the moment they pass.
"""

from __future__ import annotations

import numpy as np
import pytest

from osimcal.calibration.calibrate import PRIOR_SET_SHARE
from tests.truth.cases import CASES

NAMES = list(CASES)

# (target, case) -> what osimcal measures there today (seed 1, 40 frames; before the #14 method work
# in brackets)
NOT_YET = {
    ("against_opensim", "gait2392"): "1.13 mm against OpenSim's 2.05 mm, 0.55x (5.14 mm)",
    ("moved", "lai2017"): "6.3 mm median (8.4 mm)",
    ("noiseless", "gait2392"): "tibia_r->talus_r 0.54 mm (calcn->toes 3.6 mm, pelvis 3.1 mm)",
    ("noiseless", "lai2017"): "calcn_r->toes_r 0.85 mm (calcn->toes 4.4 mm)",
}


def _cases(target: str):
    return [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=f"#14: {NOT_YET[target, n]}"))
            if (target, n) in NOT_YET else n for n in NAMES]


@pytest.mark.parametrize("name", _cases("length_rms"))
def test_length_error_rms_at_most_3_mm(truth_runs, name):
    r = truth_runs(name)
    assert r["osimcal"]["length_rms_m"] <= 0.003


@pytest.mark.parametrize("name", _cases("against_opensim"))
def test_length_error_at_most_half_of_opensims(truth_runs, name):
    r = truth_runs(name)
    assert r["osimcal"]["length_rms_m"] <= 0.5 * r["opensim"]["length_rms_m"]


@pytest.mark.parametrize("name", _cases("moved"))
def test_moved_markers_located_to_5_mm_median(truth_runs, name):
    assert truth_runs(name)["osimcal"]["moved_median_m"] <= 0.005


@pytest.mark.parametrize("name", _cases("coverage"))
def test_intervals_hold_90_percent_of_the_true_lengths(truth_runs, name):
    assert truth_runs(name)["osimcal"]["coverage"] >= 0.9


@pytest.mark.parametrize("name", _cases("unmeasured"))
def test_no_interval_for_unmeasured_lengths(truth_runs, name):
    r = truth_runs(name)
    assert r["unmeasured"], "each case has lengths no marker sees"
    assert r["osimcal"]["unmeasured_with_interval"] == []


@pytest.mark.parametrize("name", _cases("noiseless"))
def test_noiseless_subject_recovered_to_half_a_mm(truth_runs, name):
    r = truth_runs(name, noise=False)
    errors = {n: abs(r["osimcal"]["length_errors_m"][n]) for n in r["measured"]}
    assert max(errors.values()) <= 0.0005, {n: round(e * 1e3, 2) for n, e in errors.items()}


PULL_SLACK = 1e-4  # m: numerics of a noiseless fit (the noise SD is never taken below 0.1 mm)


@pytest.mark.parametrize("name", NAMES)
def test_noiseless_errors_are_the_priors_pull(truth_runs, name):
    """On a noiseless subject, what is left of each length's error is the priors' pull: within
    1.96 x the priors' part of its SD (sqrt(prior share) x SD) plus PULL_SLACK. An error of the
    model, the kinematics or the solver, which no prior explains, would show beyond it; so would
    a prior share or SD that understates the priors' part. The feet, whose only markers are a
    heel and a toe both free, are the lengths the data hardly measure (prior share over
    `PRIOR_SET_SHARE`), and said to be."""
    r = truth_runs(name, noise=False)
    ours = r["osimcal"]
    pulls = ours["prior_pulls"]
    assert set(pulls) == set(r["measured"])
    beyond = {n: (round(abs(ours["length_errors_m"][n]) * 1e3, 2), round(pulls[n][1] * 1e3, 2)) for n in r["measured"]
              if abs(ours["length_errors_m"][n]) > pulls[n][1] + PULL_SLACK}
    assert not beyond, beyond
    if name in ("gait2392", "lai2017"):
        feet = {"calcn_r->toes_r", "calcn_l->toes_l"}
        assert {n for n, (share, _) in pulls.items() if share > PRIOR_SET_SHARE} == feet
        said = [w for w in ours["warnings"] if w.startswith("lengths the data hardly measure")]
        assert len(said) == 1 and all(n in said[0] for n in feet), ours["warnings"]


@pytest.mark.parametrize("name", NAMES)
def test_opensim_comparator_ran_on_the_same_files(truth_runs, name):
    """OpenSim's Scale + IK fits the noisy walk to within a few noise levels (the comparator is
    a working pipeline, not a broken one), and both tools measured every length."""
    r = truth_runs(name)
    assert r["opensim"]["walk_marker_rms_m"] < 0.012
    assert set(r["osimcal"]["lengths_m"]) == set(r["opensim"]["lengths_m"]) == set(r["true_lengths_m"])
    assert np.isfinite(r["true_uniform_factor"])
