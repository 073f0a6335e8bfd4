"""The out-of-sample error of one trial: blocks as long as its residuals stay correlated are
held out; a trial too short for that correlation to be measured is not cut into single frames
(neighbours are not independent of the frames fitted), the error is said not to be measured."""

from __future__ import annotations

import pytest

from osimcal.calibration.calibrate import CalibrationOptions
from osimcal.calibration.output import result_summary
from osimcal.calibration.run import calibrate
from osimcal.calibration.subsets import longest_lag
from osimcal.mocap import read_markers
from osimcal.model import load_model


@pytest.fixture
def case(shared):
    path = lambda name: shared("gait2392", name)  # noqa: E731
    model = load_model(path("gait2392_simbody.osim"), markers=path("gait2392_Scale_MarkerSet.xml"))
    return model, read_markers(path("subject01_walk1.trc"))


def test_a_five_frame_trial_has_no_out_of_sample_error(case):
    model, walk = case
    short = walk.between(walk.times[40], walk.times[44])
    assert short.n_frames == 5 and longest_lag(5) == 1
    result = calibrate(model, {"short": short}, height=1.80, options=CalibrationOptions(frames=5, polish_frames=5))
    held = result.out_of_sample
    assert held["scheme"] == "none" and "too short to hold out blocks" in held["reason"]
    assert "out_of_sample_mean_m" not in held
    health = result_summary(result)["health"]
    assert any(c.startswith("out-of-sample error not measured: trial short (5 frames)") for c in health["cautions"])


def test_a_walk_is_held_out_in_blocks_of_its_correlation(case):
    model, walk = case
    result = calibrate(model, {"walk": walk}, height=1.80, options=CalibrationOptions(frames=10, polish_frames=20))
    held = result.out_of_sample
    assert held["scheme"] == "blocks" and held["out_of_sample_mean_m"] > 0
    block = int(held["held_out"].split("block of ")[1].split()[0])
    assert 1 < block < longest_lag(walk.n_frames)
    assert "out_of_sample" not in result_summary(result)["health"]["checks"]
