"""The health verdict: each check fails on the result it is meant to catch, and only there; the
issue's cases (wrong units, a wrong height, a start 25 % too large) end untrustworthy or refused."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from osimcal.calibration.calibrate import CalibrationOptions
from osimcal.calibration.output import result_summary, write_calibration
from osimcal.calibration.run import calibrate
from osimcal.errors import ConfigError, MocapFormatError, OsimcalWarning
from osimcal.health import REJECT_MEAN_ERROR_M, calibration_health, ik_health, off_markers_and_frames, root_tilt
from osimcal.ik import inverse_kinematics
from osimcal.mocap import lab_rotation, read_markers, read_trc, write_trc
from osimcal.model import load_model
from osimcal.validate import check_height


def _summary(**changes):
    summary = {"uniform_factor": 1.0, "factors": {"a": 1.05, "b": [0.95, 1.0, 1.1]},
               "iterations": [{"mean_error_m": 0.020}, {"mean_error_m": 0.012}],
               "ik": {"t": {"frames": 100, "failed_frames": 0}}, "inputs": {"options": {"factor_bounds": [0.8, 1.2]}}}
    summary.update(changes)
    return summary


def test_a_sound_calibration_is_trustworthy():
    health = calibration_health(_summary())
    assert health["trustworthy"] and health["problems"] == []
    assert set(health["checks"]) == {"mean_error", "improvement", "factor_band", "factor_bounds", "failed_frames", "determined"}


def test_a_coordinate_no_marker_determines_fails_over_five_percent_of_a_trial():
    held = calibration_health(_summary(ik={"t": {"frames": 100, "failed_frames": 0, "undetermined": {"knee_angle_r": 6}}}))
    assert not held["trustworthy"] and "trial t: 1 coordinate not determined" in held["problems"][0]
    assert "knee_angle_r 6 of 100" in held["problems"][0]
    few = calibration_health(_summary(ik={"t": {"frames": 100, "failed_frames": 0, "undetermined": {"knee_angle_r": 5}}}))
    assert few["trustworthy"] and any("knee_angle_r 5 of 100" in c for c in few["cautions"])


@pytest.mark.parametrize("changes,check,words", [
    ({"iterations": [{"mean_error_m": 0.1}, {"mean_error_m": 0.0702}]}, "mean_error", "70.2 mm is above 30 mm"),
    ({"iterations": [{"mean_error_m": 0.010}, {"mean_error_m": 0.020}]}, "improvement", "worse than its uniformly scaled start"),
    ({"factors": {"a": 107.5}, "uniform_factor": 107.5}, "factor_band", "a 107.5"),
    ({"factors": {"a": 0.8, "b": 0.8}}, "factor_bounds", "stopped at their bounds (a, b)"),
    ({"ik": {"t": {"frames": 100, "failed_frames": 6}}}, "failed_frames", "t 6 of 100"),
    ({"iterations": [{"mean_error_m": 0.020}, {"iteration": "polish", "mean_error_m": 0.012, "solver_iterations": 60,
                                               "solver_converged": False}]}, "polish", "stopped at its cap of 60 iterations"),
    ({"ik": {"t": {"frames": 100, "failed_frames": 0, "root_body": "pelvis", "root_tilt_deg": 95.0}}}, "upright",
     "root body 'pelvis' is tilted 95 deg"),
])
def test_each_check_fails_on_its_case(changes, check, words):
    health = calibration_health(_summary(**changes))
    assert not health["trustworthy"]
    failing = [name for name, c in health["checks"].items() if not c["ok"]]
    assert failing == [check]
    assert words in health["problems"][0]


def test_a_small_subject_whose_height_agrees_is_judged_against_its_own_size():
    """A 0.85 m child on a 1.8 m model has factors near 0.48: outside 0.5-2 of the generic model,
    inside it of the factor its height gives when the markers agree with that height. Without a
    height, or with one the markers contradict, the generic model stays the reference."""
    child = {"factors": {"tibia_r": 0.4761, "femur_r": 0.49}, "uniform_factor": 0.485}
    agreeing = calibration_health(_summary(**child, start={"factor": 0.485, "height_factor": 0.472}))
    assert agreeing["checks"]["factor_band"]["ok"], agreeing["problems"]
    assert agreeing["checks"]["factor_band"]["reference"] == pytest.approx(0.472)
    for start in ({}, {"factor": 0.485, "height_factor": 0.95}):
        health = calibration_health(_summary(**child, start=start))
        assert not health["checks"]["factor_band"]["ok"]
        assert "0.5-2 times the generic model" in health["checks"]["factor_band"]["problem"]


def test_a_large_mean_error_names_each_trial_s_error():
    trials = {"walk": {"frames": 150, "failed_frames": 0, "mean_marker_distance_m": 0.018},
              "static": {"frames": 300, "failed_frames": 0, "mean_marker_distance_m": 0.0512}}
    health = calibration_health(_summary(iterations=[{"mean_error_m": 0.05}, {"mean_error_m": 0.0402}], ik=trials))
    assert not health["trustworthy"]
    assert "mean marker distance 40.2 mm (walk 18.0 mm, static 51.2 mm) is above 30 mm" in health["problems"][0]


def test_the_change_from_the_start_compares_the_same_frames():
    """The start is measured on the loop's frames and the polished result on every frame (here a
    static trial the model cannot fit dominates them): the verdict compares the loop's frames."""
    polished = {"iteration": "polish", "mean_error_m": 0.028, "calibration_frames_error_m": 0.012}
    health = calibration_health(_summary(iterations=[{"mean_error_m": 0.020}, polished]))
    assert health["checks"]["improvement"]["ok"] and health["checks"]["improvement"]["final_m"] == 0.012
    worse = dict(polished, calibration_frames_error_m=0.025)
    assert not calibration_health(_summary(iterations=[{"mean_error_m": 0.020}, worse]))["checks"]["improvement"]["ok"]
    failed = dict(polished, calibration_frames_error_m=None)  # every loop frame failed in the final IK
    assert not calibration_health(_summary(iterations=[{"mean_error_m": 0.020}, failed]))["checks"]["improvement"]["ok"]


class _IK:
    def __init__(self, errors, failed):
        self.errors, self.failed = np.asarray(errors, float), np.asarray(failed, bool)


def test_ik_verdict():
    assert ik_health(_IK([[0.01, 0.02]] * 10, [False] * 10))["trustworthy"]
    bad = ik_health(_IK([[0.2, 0.1]] * 10, [False] * 10))
    assert not bad["trustworthy"] and "150.0 mm" in bad["problems"][0]
    failed = ik_health(_IK([[0.01, np.nan]] * 10, [False] * 9 + [True]))
    assert [n for n, c in failed["checks"].items() if not c["ok"]] == ["failed_frames"]


def test_a_marker_is_off_where_it_is_far_beyond_its_frame_s_others():
    """100 frames of 10 markers at 5 mm; marker 0 at 150 mm (30 times the median) in frames 2-4 and
    at 90 mm (below the 100 mm floor) in frame 6; frame 8's markers all at 60 mm (12 times the trial's
    median RMS); frame 9 failed: 1 failed and 4 off frames, 5 %, pass (a caution); one more fails."""
    errors = np.full((100, 10), 0.005)
    errors[2:5, 0], errors[6, 0], errors[8] = 0.150, 0.090, 0.060
    errors[9] = np.nan
    failed = np.arange(100) == 9
    found = off_markers_and_frames(_IK(errors, failed))
    assert found["markers"] == {"marker 0": {"frames": 3, "span": [2, 4], "error_m": pytest.approx(0.150), "others_m": pytest.approx(0.005),
                                            "at_origin": 0}}
    assert found["frames"] == 4 and found["spans"] == [[2, 4], [8, 8]] and found["typical_rms_m"] == pytest.approx(0.005)
    health = ik_health(_IK(errors, failed))
    assert health["trustworthy"] and "marker 0 is off in 3 of 100 frames (frames 2-4)" in health["checks"]["off_markers"]["caution"]
    assert "4 frames off (frames 2-4, 8" in health["checks"]["failed_frames"]["caution"]
    errors[50] = 0.060  # RMS: frames 2-4 47.7 mm, 8 and 50 60 mm
    health = ik_health(_IK(errors, failed))
    assert [n for n, c in health["checks"].items() if not c["ok"]] == ["failed_frames"]
    assert "IK 1 of 100 and 5 frames off (frames 2-4, 8, 50: 52.6 mm RMS" in health["problems"][0]
    errors[10:13, 0] = 0.150  # marker 0 off in 6 % of the frames
    assert "IK: marker marker 0 is off in 6 of 100 frames (frames 2-12)" in ik_health(_IK(errors, failed))["problems"][0]


def test_no_marker_or_frame_is_off_on_the_shared_walk(shared):
    model = load_model(shared("gait2392", "OutputReference", "subject01_simbody.osim"))
    found = off_markers_and_frames(inverse_kinematics(model, shared("gait2392", "subject01_walk1.trc"), quiet=True))
    assert found["markers"] == {} and found["frames"] == 0, found


def test_height_in_cm_or_mm_is_refused():
    assert check_height(1.8) == 1.8
    for value, hint in ((180, "cm"), (1800, "mm"), (0.3, ""), (float("inf"), "finite"), (-1, "")):
        with pytest.raises(ConfigError, match=hint):
            check_height(value)


@pytest.fixture
def arm26(shared):
    return load_model(shared("arm26", "arm26.osim")), shared("arm26", "arm26_elbow_flex.trc")


def test_metres_written_as_mm_are_refused_by_ik_and_calibration(arm26, tmp_path):
    model, trc = arm26
    trial = read_trc(trc)
    wrong = tmp_path / "metres_as_mm.trc"
    write_trc(wrong, trial, units="m")
    wrong.write_text(wrong.read_text().replace("\tm\t", "\tmm\t", 1))  # metres, header says mm
    assert read_trc(wrong).metadata["units"] == "mm"
    with pytest.raises(MocapFormatError, match="1000x too small: the file may be in metres while it says mm") as info:
        inverse_kinematics(model, wrong)
    assert str(wrong) in str(info.value)
    with pytest.raises(MocapFormatError, match="wrong units"):
        calibrate(model, [wrong])


def test_ik_verdict_on_real_data(arm26):
    model, trc = arm26
    health = inverse_kinematics(model, trc).health
    assert health["trustworthy"], health["problems"]


def test_a_start_25_percent_too_large_is_not_trustworthy(shared, tmp_path):
    """gait2392 on subject01 with a height 25.6 % too large (what a model whose height is
    underestimated by that much gives): the calibration starts from the data's factor, and the
    verdict says that the height and the markers disagree."""
    case = lambda name: shared("gait2392", name)  # noqa: E731
    model = load_model(case("gait2392_simbody.osim"), markers=case("gait2392_Scale_MarkerSet.xml"))
    result = calibrate(model, [case("subject01_walk1.trc")], static=case("subject01_static.trc"), height=1.256 * 1.80,
                       options=CalibrationOptions(frames=10, polish_frames=20))
    write_calibration(result, tmp_path, inputs={"options": {"factor_bounds": [0.8, 1.2]}})
    health = json.loads((tmp_path / "calibration.json").read_text())["health"]
    assert not health["trustworthy"]
    failing = {name for name, c in health["checks"].items() if not c["ok"]}
    assert failing & {"factor_bounds", "factor_band", "mean_error", "start"}, health
    assert not result.health["trustworthy"] and set(health["problems"]) <= set(result.health["problems"])  # the Python API says it too


def test_the_shared_calibration_is_trustworthy(shared, tmp_path):
    case = lambda name: shared("gait2392", name)  # noqa: E731
    model = load_model(case("gait2392_simbody.osim"), markers=case("gait2392_Scale_MarkerSet.xml"))
    result = calibrate(model, [case("subject01_walk1.trc")], static=case("subject01_static.trc"), height=1.80,
                       options=CalibrationOptions(frames=10, polish_frames=20))
    write_calibration(result, tmp_path, inputs={"options": _BOUNDS})
    health = json.loads((tmp_path / "calibration.json").read_text())["health"]
    assert health["trustworthy"], health["problems"]
    assert health["checks"]["mean_error"]["value_m"] < REJECT_MEAN_ERROR_M
    assert health["checks"]["offset_box"]["at_box"] == []


_BOUNDS = {"factor_bounds": [0.8, 1.2], "max_displacement": CalibrationOptions().max_displacement}


def test_offsets_on_their_box_fail_the_verdict_from_two_markers():
    def offsets(*pinned):
        return {"marker_offsets": {m: {"displacement_m": [0.1 if m in pinned else 0.02, -0.01, 0.0]} for m in ("a", "b", "c")},
                "inputs": {"options": _BOUNDS}}

    assert calibration_health(_summary(**offsets()))["checks"]["offset_box"] == {"ok": True, "at_box": [], "box_m": 0.1, "limit": 2}
    one = calibration_health(_summary(**offsets("b")))
    assert one["trustworthy"] and "marker offset on its 100 mm box (b)" in one["cautions"][0]
    two = calibration_health(_summary(**offsets("a", "c")))
    assert not two["trustworthy"] and "marker offsets on the 100 mm box that bounds them (a, c)" in two["problems"][0]


def test_two_markers_each_calibrated_onto_the_others_site_look_swapped():
    """A medial and a lateral ankle marker 0.1 m apart, their labels exchanged: each offset carries
    it onto the other's site, inside the 100 mm box, so no box check sees it. Moved towards each
    other but not onto, or one moved alone, or within the priors' 3 SDs: not a swap."""
    def offsets(moved_a, moved_b, sigma=0.005):
        site = {"ank": np.array([0.0, -0.4, 0.05]), "mank": np.array([0.0, -0.4, -0.05])}
        moved = {"ank": np.asarray(moved_a), "mank": np.asarray(moved_b)}
        return {"marker_offsets": {n: {"body": "tibia_r", "displacement_m": moved[n].tolist(),
                                       "location_m": (site[n] + moved[n]).tolist()} for n in site},
                "markers": {n: {"sigma_m": sigma} for n in site}, "inputs": {"options": _BOUNDS}}

    swapped = calibration_health(_summary(**offsets([0.004, 0.0, -0.095], [-0.003, 0.002, 0.097])))
    assert not swapped["trustworthy"] and swapped["checks"]["swapped_markers"]["swapped"] == [["ank", "mank"]]
    assert "ank and mank (each moved 95 / 97 mm onto the other's site, 100 mm apart)" in swapped["problems"][0]
    assert swapped["checks"]["offset_box"]["ok"]
    for a, b, sigma in (([0.0, 0.0, -0.04], [0.0, 0.0, 0.04], 0.005), ([0.0, 0.0, -0.1], [0.0, 0.0, 0.0], 0.005),
                        ([0.004, 0.0, -0.095], [-0.003, 0.002, 0.097], 0.04)):
        health = calibration_health(_summary(**offsets(a, b, sigma)))
        assert health["checks"]["swapped_markers"] == {"ok": True, "swapped": []}, (a, b, sigma)


def test_left_and_right_labels_swapped_are_not_trustworthy(shared, tmp_path):
    """Every R./L. label of the walk and the static swapped: the mirrored subject fits at a
    plausible marker error (13.4 mm with the default options), but only with offsets pushed to
    their box."""
    case = lambda name: shared("gait2392", name)  # noqa: E731
    swapped = {}
    for name in ("subject01_walk1.trc", "subject01_static.trc"):
        trial = read_trc(case(name))
        names = tuple(n.replace("R.", "#").replace("L.", "R.").replace("#", "L.") for n in trial.names)
        write_trc(tmp_path / name, dataclasses.replace(trial, names=names))
        swapped[name] = tmp_path / name
    model = load_model(case("gait2392_simbody.osim"), markers=case("gait2392_Scale_MarkerSet.xml"))
    result = calibrate(model, [swapped["subject01_walk1.trc"]], static=swapped["subject01_static.trc"], height=1.80,
                       options=CalibrationOptions(frames=10, polish_frames=20))
    write_calibration(result, tmp_path / "out", inputs={"options": _BOUNDS})
    health = json.loads((tmp_path / "out" / "calibration.json").read_text())["health"]
    assert not health["trustworthy"]
    assert not health["checks"]["offset_box"]["ok"], health["checks"]["offset_box"]


def test_one_factor_at_its_bound_is_a_caution():
    health = calibration_health(_summary(factors={"hand": 0.8, "b": 1.0}))
    assert health["trustworthy"] and "hand" in health["cautions"][0]
    tied = calibration_health(_summary(factors={"tibia": 1.2, "calcn": 1.2, "toes": 1.2, "b": 1.0},
                                       segment_lengths_m={"tibia->calcn": 0.05, "calcn->toes": 0.1}))
    assert tied["trustworthy"], "bodies tied to one factor count once"


def test_root_tilt_is_the_root_body_s_angle_from_its_default_pose(shared, arm26):
    model = load_model(shared("gait2392", "gait2392_simbody.osim"))
    q = np.repeat(model.default_q[None], 3, axis=0)
    q[1, model.coordinate_index("pelvis_list")] = np.radians(90)
    q[2, model.coordinate_index("pelvis_tilt")] = np.radians(-30)
    q[2, model.coordinate_index("pelvis_rotation")] = np.radians(70)  # about the vertical: no tilt
    body, tilt = root_tilt(model, q)
    assert body == "pelvis"
    np.testing.assert_allclose(tilt, [0, 90, 30], atol=1e-9)
    body, tilt = root_tilt(arm26[0], arm26[0].default_q[None] + 0.5)  # root welded to ground
    np.testing.assert_allclose(tilt, 0, atol=1e-9)


def test_a_z_up_trial_read_as_y_up_lays_the_model_down(shared):
    """A Z-up lab's trial given to a Y-up model without its rotation: IK and calibration fit
    (the markers are matched), the model lies down, and the verdict says so; the trial as
    recorded (Y up) stands."""
    case = lambda name: shared("gait2392", name)  # noqa: E731
    model = load_model(case("gait2392_simbody.osim"), markers=case("gait2392_Scale_MarkerSet.xml"))
    walk = read_markers(case("subject01_walk1.trc")).between(0.6, 1.0)
    in_zup_lab = walk.rotated(lab_rotation("zup").T)
    upright = inverse_kinematics(model, walk, quiet=True).health
    assert upright["checks"]["upright"]["ok"] and upright["checks"]["upright"]["tilt_deg"] < 20
    with pytest.warns(OsimcalWarning, match="Z looks vertical"):  # said before the run, too
        lying = inverse_kinematics(model, in_zup_lab).health
    assert not lying["trustworthy"] and not lying["checks"]["upright"]["ok"]
    assert 80 < lying["checks"]["upright"]["tilt_deg"] < 100
    assert "check --rotate" in lying["problems"][0]
    with pytest.warns(OsimcalWarning, match="Z looks vertical"):
        result = calibrate(model, {"walk": in_zup_lab}, height=1.80, options=CalibrationOptions(frames=5, polish_frames=0))
    health = calibration_health(result_summary(result))
    assert not health["checks"]["upright"]["ok"] and "lies down" in health["problems"][0], health


def _walk_and_static(walk_m=0.0107, static_m=0.0032):
    return {"walk": {"frames": 151, "failed_frames": 0, "mean_marker_distance_m": walk_m, "static": False},
            "static": {"frames": 300, "failed_frames": 0, "mean_marker_distance_m": static_m, "static": True}}


def test_the_headline_error_is_the_motion_trials_not_the_static_frames():
    """qa21 7: 300 frames of one standing pose outweighed 151 walk frames in the every-frame mean, so
    a calibration whose walk error doubled read better. The headline is the motion trials'."""
    from osimcal.health import final_errors

    polished = {"iteration": "polish", "mean_error_m": 0.00534, "calibration_frames_error_m": 0.00484, "frames": 60}
    errors = final_errors(_walk_and_static(), [{"mean_error_m": 0.0234}, polished])
    assert errors["motion_m"] == pytest.approx(0.0107) and errors["static_m"] == pytest.approx(0.0032)
    assert errors["static"] == "static" and errors["motion_trials"] == ["walk"]
    assert errors["every_frame_m"] == pytest.approx((151 * 0.0107 + 300 * 0.0032) / 451)
    far = _walk_and_static(walk_m=0.035, static_m=0.004)  # above the 30 mm limit, the every-frame mean below it
    health = calibration_health(_summary(ik=far, iterations=[{"mean_error_m": 0.05}, dict(polished, mean_error_m=0.0143)]))
    assert not health["checks"]["mean_error"]["ok"] and "motion trials" in health["problems"][0]


def test_a_stage_on_too_few_motion_frames_is_a_caution():
    stage = {"loop_motion_frames": 2, "loop_frames": 7, "unknowns_per_segment": 19, "segment": "pelvis",
             "polish_motion_frames": 40, "polish_frames": 60}
    polished = {"iteration": "polish", "mean_error_m": 0.00534, "calibration_frames_error_m": 0.00484}
    health = calibration_health(_summary(ik=_walk_and_static(), stage_frames=stage,
                                         iterations=[{"mean_error_m": 0.0234}, polished]))
    assert health["trustworthy"]
    caution = health["checks"]["stage_frames"]["caution"]
    assert "the calibration loop fitted on 2 motion frames, fewer than the 19 unknowns" in caution and "pelvis" in caution
    assert "the polish" not in caution  # 40 motion frames
    assert "the motion trials fit to 10.7 mm, far above the 4.8 mm of the calibration frames" in caution
    sound = dict(stage, loop_motion_frames=30)
    health = calibration_health(_summary(ik=_walk_and_static(walk_m=0.0057, static_m=0.0082), stage_frames=sound,
                                         iterations=[{"mean_error_m": 0.0234}, dict(polished, calibration_frames_error_m=0.0063)]))
    assert "caution" not in health["checks"]["stage_frames"]


@pytest.mark.parametrize("walk_m,static_m,level", [
    (0.0057, 0.0082, None),  # gait2392 walk1 + static (measured): 1.43 times, +2.5 mm
    (0.0179, 0.0514, "caution"),  # gait10dof18musc walk + static: 2.86 times, +33 mm (the 30 mm limit fails it)
    (0.00001, 0.0117, "problem"),  # qa21 18: a static of another subject beside a motion fitted to 0.0 mm
    (0.0030, 0.0075, None),  # 2.5 times, but only 4.5 mm more
    (0.0030, 0.0090, "caution"),  # 3 times and 6 mm more
])
def test_a_trial_that_fits_far_worse_than_the_others_is_named(walk_m, static_m, level):
    health = calibration_health(_summary(ik=_walk_and_static(walk_m, static_m),
                                         iterations=[{"mean_error_m": 0.05}, {"mean_error_m": 0.004}]))
    check = health["checks"]["trial_agreement"]
    if static_m > REJECT_MEAN_ERROR_M:  # the motion's 17.9 mm headline passes, the static's 51.4 mm does not
        assert not health["checks"]["mean_error"]["ok"] and "trial static 51.4 mm is above 30 mm" in health["problems"][0]
    if level is None:
        assert check["ok"] and "caution" not in check
        return
    words = f"trial static fits to {1000 * static_m:.1f} mm against {1000 * walk_m:.1f} mm for the other trials"
    if level == "problem":
        assert not check["ok"] and words in check["problem"] and not health["trustworthy"]
    else:
        assert check["ok"] and words in check["caution"]


@pytest.mark.parametrize("start_m,final_m,worse", [
    (3.8e-9, 7.7e-9, False),  # qa21 11: a perfect start and a perfect result, nanometres apart
    (0.00800, 0.00801, False),  # a good start kept
    (0.00800, 0.00850, False),  # within 1 mm
    (0.02000, 0.02200, True),  # 10 % and 2 mm worse
])
def test_the_worse_than_start_warning_and_the_verdict_share_one_rule(start_m, final_m, worse):
    """qa21 11: the warning 'do not use it' came at nanometre differences beside a clean verdict."""
    from osimcal.calibration.calibrate import _worse_than_start

    polished = {"iteration": "polish", "mean_error_m": final_m, "calibration_frames_error_m": final_m}
    health = calibration_health(_summary(iterations=[{"mean_error_m": start_m}, polished]))
    assert health["checks"]["improvement"]["ok"] is not worse
    assert bool(_worse_than_start(start_m, final_m)) is worse
