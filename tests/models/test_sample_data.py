"""The synthetic sample throws (models/sample): C3D format, the truth record, and their consistency."""

from __future__ import annotations

import json

import ezc3d
import numpy as np
import pytest

from osimcal.model import load_model
from tests.models.helpers import SAMPLE, read_mot

THROWS = [SAMPLE / f"throw{n}.c3d" for n in range(1, 5)]


@pytest.fixture(scope="module")
def truth():
    return json.loads((SAMPLE / "truth.json").read_text())


@pytest.fixture(scope="module")
def true_model():
    return load_model(SAMPLE / "truth_subject.osim")


@pytest.mark.parametrize("path", THROWS, ids=lambda p: p.name)
def test_c3d_reads_with_40_labelled_markers_at_100_hz_in_mm(path, whole):
    c3d = ezc3d.c3d(str(path))
    point = c3d["parameters"]["POINT"]
    labels = point["LABELS"]["value"]
    assert len(labels) == 40 and sorted(labels) == sorted(whole.marker_names)
    assert point["RATE"]["value"][0] == 100.0 and point["UNITS"]["value"][0] == "mm"
    xyz = c3d["data"]["points"][:3]
    assert xyz.shape == (3, 40, 300) and np.isfinite(xyz).all()
    assert 0 < np.median(xyz[2]) < 2000 and xyz[2].max() < 2300, "Z-up lab frame in mm"


def test_files_are_small():
    assert sum(p.stat().st_size for p in SAMPLE.iterdir()) < 3e6


def test_truth_lengths_are_the_joint_centre_distances(truth, true_model):
    q = np.random.default_rng(5).uniform(-0.5, 0.5, (3, len(true_model.coordinates)))
    origins = true_model.body_transforms(q)[:, :, :3, 3]  # a body's origin is its proximal joint centre
    joint_of = {j.name: j for j in true_model.joints}
    assert len(truth["segment_lengths"]) == 20
    for row in truth["segment_lengths"]:
        joint = joint_of[row["distal_joint"]]
        assert true_model.bodies[joint.parent].name == row["segment"]
        assert true_model.joints[true_model.bodies[joint.parent].joint].name == row["proximal_joint"]
        distance = np.linalg.norm(origins[:, joint.child] - origins[:, joint.parent], axis=1)
        np.testing.assert_allclose(distance, row["length_m"], atol=1e-9)


def test_true_model_is_the_generic_one_scaled_with_moved_markers(truth, true_model, whole):
    factors = truth["segment_factors"]
    assert sorted(factors) == sorted(whole.body_names)
    moved = [k for name, k in factors.items() if name not in ("talus_r", "talus_l", "ulna_r", "ulna_l")]
    assert all(0.92 <= k <= 1.08 and abs(k - 1) >= 0.02 for k in moved)
    for m in whole.markers:
        body = whole.bodies[m.body].name
        record = truth["marker_offsets"][m.name]
        d = np.array(record["offset_m"])
        assert record["body"] == body
        free = ["xyz".index(a) for a in record["free_axes"]]
        assert np.all(d[[i for i in range(3) if i not in free]] == 0)
        assert np.all((0.01 <= np.abs(d[free])) & (np.abs(d[free]) <= 0.025))
        expected = factors[body] * (m.location_in_body + d)
        np.testing.assert_allclose(true_model.markers[true_model.marker_index(m.name)].location_in_body, expected, atol=1e-9)
        np.testing.assert_allclose(record["true_location_m"], expected, atol=1e-8)
    for b_true, b in zip(true_model.bodies, whole.bodies):
        np.testing.assert_allclose(b_true.mass_center, factors[b.name] * b.mass_center, atol=1e-9)
        assert b_true.mass == b.mass
    assert truth["subject"]["mass_kg"] == pytest.approx(75.0)
    assert 1.70 < truth["subject"]["height_m"] < 1.95


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_markers_are_the_true_motion_plus_noise(n, truth, true_model):
    names, values = read_mot(SAMPLE / f"throw{n}_truth.mot")
    assert names == true_model.coordinate_names
    q = np.where(true_model.rotational, np.radians(values), values)
    lo, hi = np.array([c.range for c in true_model.coordinates]).T
    assert np.all((q >= lo - 1e-6) & (q <= hi + 1e-6))
    moving = np.ptp(q, axis=0)[true_model.rotational]
    assert np.all(moving > np.radians(10)), "every joint moves through a real range"
    c3d = ezc3d.c3d(str(SAMPLE / f"throw{n}.c3d"))
    labels = c3d["parameters"]["POINT"]["LABELS"]["value"]
    lab = c3d["data"]["points"][:3].transpose(2, 1, 0) / 1000.0  # (N, M, 3)
    R = np.array(truth["lab_from_model"])
    model_frame = lab @ R  # inverse rotation: lab = R @ model
    expected = true_model.marker_positions(q)[:, [true_model.marker_index(name) for name in labels]]
    error = np.linalg.norm(model_frame - expected, axis=2)
    rms = np.sqrt(np.mean(error**2))
    assert 0.003 < rms < 0.008 and error.max() < 0.03
    sole = min(lab[:, :, 2].min(axis=1))
    assert -0.03 < sole < 0.06, "the lowest marker stays near the floor"


def test_throws_differ(truth):
    q = [read_mot(SAMPLE / f"throw{n}_truth.mot")[1] for n in range(1, 5)]
    for a in range(4):
        for b in range(a + 1, 4):
            assert np.abs(q[a] - q[b]).max() > 5.0
    assert len({tuple(t["phase_times_s"]) for t in truth["motion"]["throws"]}) == 4


def test_bodies_the_model_ties_share_their_parents_factor(truth, whole):
    """The truth follows the ties the calibration applies (models/osim/wholebody_tied.json)."""
    tied = json.loads((SAMPLE.parent / "osim" / "wholebody_tied.json").read_text())
    factors = truth["segment_factors"]
    assert tied
    for name in tied:
        parent = whole.bodies[whole.bodies[whole.body_index(name)].parent].name
        assert factors[name] == factors[parent], name
    assert len(set(factors.values())) > 10  # the others were drawn on their own
