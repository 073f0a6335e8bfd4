"""The calibration's starting scale (#15): the uniform factor fitted to the data, the height kept
as a cross-check. Subjects made by OpenSim: a generic model scaled uniformly by OpenSim's
Model.scale, its markers posed by OpenSim, 1 mm of white noise."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from osimcal.calibration import CalibrationOptions, calibrate
from osimcal.calibration.start import starting_factor
from osimcal.errors import OsimcalWarning
from osimcal.mocap import read_markers
from osimcal.model import load_model
from tests.conftest import require_opensim, shared_path


def _subject(osim, model_file, marker_set, factor, q, path, seed=0, spread=0.0):
    """Write the markers of `model_file` scaled by `factor` (OpenSim), each segment pair (left
    and right) by a further 1 +- `spread`, at the poses q (F, C) to a .trc; returns its path."""
    from tests.truth.opensim_io import load, pose_frames, write_trc
    from tests.truth.subject import _scale

    model, state = load(model_file, marker_set)
    bodies = [model.getBodySet().get(i).getName() for i in range(model.getBodySet().getSize())]
    rng = np.random.default_rng(seed + 1)
    pair = {stem: 1.0 + rng.uniform(-spread, spread) for stem in {b.removesuffix("_r").removesuffix("_l") for b in bodies}}
    state = _scale(model, state, {b: factor * pair[b.removesuffix("_r").removesuffix("_l")] for b in bodies}, 70.0)
    markers = model.getMarkerSet()
    names = [markers.get(i).getName() for i in range(markers.getSize())]
    x, _ = pose_frames(model, state, q, names)
    x = x + np.random.default_rng(seed).normal(0.0, 0.001, x.shape)
    write_trc(path, np.arange(len(q)) / 60.0, names, x)
    return path


@pytest.fixture(scope="module")
def gait_case(tmp_path_factory):
    """gait2392 (no meshes beside it) and static trials of subjects 1.10 and 0.92 times its size."""
    osim = require_opensim()
    model_file, markers = shared_path("gait2392", "gait2392_simbody.osim"), shared_path("gait2392", "gait2392_Scale_MarkerSet.xml")
    folder = tmp_path_factory.mktemp("start")
    from tests.truth.opensim_io import load

    model, _ = load(model_file, markers)
    standing = np.array([[model.getCoordinateSet().get(i).getDefaultValue() for i in range(model.getCoordinateSet().getSize())]] * 10)
    trials = {k: _subject(osim, model_file, markers, k, standing, folder / f"static_{k}.trc") for k in (1.10, 0.92)}
    return load_model(model_file, markers=markers), trials


@pytest.mark.parametrize("true", [1.10, 0.92])
def test_gait2392_without_meshes_starts_from_its_static_trial(gait_case, true):
    """Within 5 % of the true factor whatever the height says: right, wrong by 25 %, or absent;
    a model height measured without meshes is flagged, a disagreement with the height warned."""
    model, trials = gait_case
    static = {"static": read_markers(trials[true])}
    height_m = 1.685 * true  # gait2392's standing height (with its meshes) times the factor
    for height, mismatch in ((height_m, False), (1.25 * height_m, True), (None, False)):
        factor, info, notes = starting_factor(model, static, "static", None, height)
        assert factor == pytest.approx(true, rel=0.05), (height, factor)
        assert info["trial"] == "static" and info["factor"] == factor
        assert any("differ by" in n for n in notes) == mismatch, notes
        if height is not None:
            assert any("no mesh found" in n for n in notes), notes  # the height cross-check is rough, and says so
    # measured: the fit lands within 0.3 % of the truth (1 mm noise, markers on their sites)
    assert factor == pytest.approx(true, rel=0.01)


def test_a_wrong_model_height_only_warns(gait_case):
    """A model height far off (gait2392's body origins alone span 1.017 m) no longer sets the start."""
    model, trials = gait_case
    factor, info, notes = starting_factor(model, {"static": read_markers(trials[1.10])}, "static", None, 1.85, model_height=1.017)
    assert factor == pytest.approx(1.10, rel=0.05) and info["height_factor"] == pytest.approx(1.85 / 1.017)
    assert any("differ by" in n and "1.017 m model height, given" in n for n in notes), notes


@pytest.fixture(scope="module")
def lai_case(tmp_path_factory):
    """LaiUhlrich2022 (no markers, no meshes) with LaiArnoldModified2017's 43 markers, and a walk
    from OpenCap's walking1 motion by a subject 0.93 times its size, each segment pair a further
    +-6 %."""
    from tests.truth.opensim_io import load, read_motion

    osim, shared = require_opensim(), shared_path
    folder = tmp_path_factory.mktemp("lai")
    markers = folder / "markers.xml"
    source = osim.Model(str(shared("corpus", "opencap", "LaiArnoldModified2017_contacts.osim")))
    source.getMarkerSet().printToXML(str(markers))
    model_file = shared("corpus", "opencap", "LaiUhlrich2022.osim")
    model, _ = load(model_file, markers)
    _, q = read_motion(model, shared("corpus", "opencap", "walking1_videoAndMocap.mot"))
    walk = _subject(osim, model_file, markers, 0.93, q[::4], folder / "walk.trc", spread=0.06)
    return model_file, markers, walk


def test_laiuhlrich_starts_from_the_first_frames_and_ends_better(lai_case):
    model_file, markers, walk = lai_case
    model = load_model(model_file, markers=markers)
    # the model stands 1.70 m (its markers end at C7, below the head: no height of their own)
    factor, info, notes = starting_factor(model, {"walk": read_markers(walk)}, None, None, 1.70 * 0.93, model_height=1.70)
    assert factor == pytest.approx(0.93, rel=0.05) and info["trial"] == "walk" and info["frames"] == 10
    quick = CalibrationOptions(frames=15, max_iterations=3, polish_frames=20, holdout=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OsimcalWarning)
        result = calibrate(model, [walk], height=1.70 * 0.93, model_height=1.70, options=quick)
    assert result.uniform_factor == pytest.approx(factor) and result.start["factor"] == pytest.approx(factor)
    # the loop's frames: the calibrated geometry fits them better than the uniformly scaled start
    ik = result.ik["walk"]
    frames = [f for _, f, _ in result.frames_used]
    assert np.nanmean(ik.errors[frames]) < 0.5 * result.history[0]["mean_error_m"]
    assert not [w for w in result.warnings if "worse than the uniformly scaled start" in w]
