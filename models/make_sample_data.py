#!/usr/bin/env python
"""Make osimcal's synthetic sample data: four overhead throws of a known "true" subject.

    python models/make_sample_data.py            # writes models/sample/
    python models/make_sample_data.py --out DIR [--seed N]

The true subject is models/osim/wholebody.osim with every segment scaled isotropically about its
proximal joint centre by a factor drawn away from 1 (the child joint offsets, markers, centre of
mass by k, inertia by k^2, mass unchanged), and the uncertain markers moved along their free local
axes (wholebody_free_axes.json) before that scaling: location = k (generic + d). A right-handed
throwing motion (keyframes below, PCHIP-interpolated, varied per throw) is run through osimcal's
forward kinematics; smooth skin-motion noise and white noise are added; each throw is written as a
C3D in a Z-up lab frame (lab = (x, -z, y) of the model's Y-up ground, mm, 100 Hz).

Outputs: truth_subject.osim, throw1..4.c3d, throw1..4_truth.mot (the true coordinates, OpenSim
.mot, degrees) and truth.json (factors, marker offsets, true segment lengths, height, mass, noise
settings, seed). models/sample/README.md describes them.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

import ezc3d
import numpy as np
import trimesh
from lxml import etree
from scipy.interpolate import PchipInterpolator
from scipy.signal import butter, filtfilt

from osimcal.model import load_model

HERE = Path(__file__).resolve().parent
GENERIC = HERE / "osim" / "wholebody.osim"
FREE_AXES = HERE / "osim" / "wholebody_free_axes.json"
TIED = HERE / "osim" / "wholebody_tied.json"  # bodies the model ties to their parent's factor
OUT_DIR = HERE / "sample"

SEED = 20150907
N_THROWS = 4
RATE = 100.0  # Hz
DURATION = 3.0  # s (300 frames)
FACTOR_DEVIATION = (0.02, 0.08)  # |k - 1|, random sign: factors in 0.92-0.98 or 1.02-1.08
# Segments without markers and with only a short child offset: the data cannot identify their own
# factor, so (as osimcal's calibration ties them by default) they share their parent's.
FOLLOW_PARENT = {"talus_r": "tibia_r", "talus_l": "tibia_l", "ulna_r": "humerus_r", "ulna_l": "humerus_l"}
MARKER_OFFSET = (0.010, 0.025)  # |d| per free axis (m, generic scale), random sign
# The random, throw-to-throw part of the skin-motion artefact. Most of a real artefact repeats from
# trial to trial of one task, as a function of the pose (Leardini et al. 2005, Gait Posture 21:212).
# That part is not simulated: no calibration can tell it from the geometry, so it would bias the
# lengths against the truth the sample is scored on. Tried and not kept: 3 mm RMS per axis, linear
# in the adjacent joint angles, zero mean over the throw (seeds 1-3): per-throw lengths then missed
# the truth by up to 4.8 mm (upper arms, forearms), and the pelvis spread by 0.52 % from throw to
# throw. The spread grows with the random part (normalised SD across four throws, pooled over seeds
# 1-6, worst segment, the pelvis): 0.27 % at 1.5 mm, 0.35 % at 2 mm, 0.53 % at 3 mm.
SKIN_NOISE_RMS = 0.0015  # m per axis, smooth
SKIN_NOISE_CUTOFF = 2.0  # Hz, low-pass of the skin noise (correlated over ~0.2 s)
WHITE_NOISE_SD = 0.001  # m per axis (marker reconstruction noise)
KEYFRAME_JITTER_DEG = 4.0  # per throw, on every keyframe value (translations: 1 cm per 4 deg)
TIME_JITTER = 0.06  # s, per throw, on the inner keyframe times (at most 30 % of the gap to a neighbour)
START_SPREAD = 0.2  # m, per throw, start position on the floor
LAB_FROM_MODEL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # inverse of (x, z, -y)

# A right-handed overhead throw toward +x of the ground: side-on stance, wind-up with the lead (left)
# knee lift, stride, arm cocking to maximal external rotation, release, follow-through, recovery.
PHASES = (0.0, 0.6, 1.3, 1.9, 2.15, 2.28, 2.5, 3.0)  # s: stance, wind-up, knee lift, foot contact, max ER, release, follow-through, end
KEYFRAMES = {  # degrees (root translations in m, relative to the standing start)
    "pelvis_tilt": (0, 2, 5, 0, -5, -10, -15, -5),
    "pelvis_list": (0, -2, -6, 3, 6, 8, 5, 0),
    "pelvis_rotation": (-70, -75, -85, -50, -25, -5, 15, 20),
    "pelvis_tx": (0, -0.02, -0.08, 0.30, 0.40, 0.46, 0.55, 0.60),
    "pelvis_ty": (0, 0, 0, 0, 0, 0, 0, 0),  # replaced by the height that keeps the lower foot on the floor
    "pelvis_tz": (0, 0.0, 0.02, -0.02, -0.03, -0.04, -0.05, -0.03),
    "hip_flexion_r": (5, 10, 25, 25, 15, 5, -5, 10),
    "hip_adduction_r": (0, 2, 5, -10, -15, -12, -5, 0),
    "hip_rotation_r": (0, -5, -20, -10, 10, 25, 35, 10),
    "knee_angle_r": (5, 10, 25, 35, 30, 25, 20, 10),
    "ankle_angle_r": (0, 5, 15, 10, -10, -30, -40, -5),
    "subtalar_angle_r": (0, -3, -8, -5, 8, 12, 10, 0),
    "hip_flexion_l": (5, 10, 70, 35, 40, 45, 55, 20),
    "hip_adduction_l": (0, 0, 10, -15, -12, -10, -8, -3),
    "hip_rotation_l": (0, 0, 10, -10, 5, 15, 25, 5),
    "knee_angle_l": (5, 10, 85, 30, 35, 38, 40, 15),
    "ankle_angle_l": (0, -5, -30, 5, 10, 12, 10, 0),
    "subtalar_angle_l": (0, 2, 10, -5, -8, -8, -5, 0),
    "lumbar_extension": (0, 5, 10, 15, 10, -10, -35, -5),
    "lumbar_bending": (0, 3, 8, 5, -10, -20, -25, -5),
    "lumbar_rotation": (0, -5, -15, -30, -15, 5, 20, 5),
    "neck_extension": (0, 0, 5, 10, 5, -5, -15, 0),
    "neck_bending": (0, 5, 8, 5, -5, -10, -8, 0),
    "neck_rotation": (60, 65, 75, 70, 35, 0, -30, -20),
    "arm_add_r": (-10, -20, -60, -90, -95, -95, -70, -20),
    "arm_flex_r": (5, -10, -40, -25, -10, 10, 45, 10),
    "arm_rot_r": (0, -10, -40, -100, -150, -70, 20, 0),
    "elbow_flex_r": (10, 30, 40, 90, 95, 25, 35, 15),
    "pro_sup_r": (0, -10, -40, -30, -20, 20, 60, 10),
    "wrist_flex_r": (0, -10, -20, -40, -50, 10, 35, 5),
    "wrist_dev_r": (0, 5, 10, -5, -10, 10, 20, 0),
    "arm_add_l": (-10, -20, -70, -90, -80, -50, -30, -15),
    "arm_flex_l": (5, 20, 60, 70, 50, 10, -20, 5),
    "arm_rot_l": (0, 5, 10, 10, 20, 30, 35, 5),
    "elbow_flex_l": (10, 20, 30, 50, 90, 100, 90, 20),
    "pro_sup_l": (0, 10, 40, 60, 30, 0, -10, 0),
    "wrist_flex_l": (0, 5, 10, 10, 15, 20, 10, 0),
    "wrist_dev_l": (0, 5, 10, 15, 5, -5, -10, 0),
}
RANGE_MARGIN_DEG = 2.0  # keyframes stay this far inside the coordinate ranges
FLOOR_CONTACT_LOWPASS = 3.0  # Hz: the pelvis height follows the lower foot's sole, smoothed


# ------------------------------------------------------------------------------------------------
# The true subject
# ------------------------------------------------------------------------------------------------
def draw_truth(rng, body_names, free_axes: dict, tied: dict) -> tuple[dict, dict]:
    """Segment factors (bodies in `tied` take their parent's) and marker offsets."""
    factors = {}
    for name in body_names:
        factors[name] = 1.0 + rng.choice((-1.0, 1.0)) * rng.uniform(*FACTOR_DEVIATION)
    for name, parent in {**FOLLOW_PARENT, **tied}.items():
        factors[name] = factors[parent]
    offsets = {}
    for marker, axes in free_axes.items():
        d = np.zeros(3)
        for axis in axes:
            d["xyz".index(axis)] = rng.choice((-1.0, 1.0)) * rng.uniform(*MARKER_OFFSET)
        offsets[marker] = d
    return factors, offsets


def _floats(element) -> np.ndarray:
    return np.array(element.text.split(), dtype=float)


def _set(element, values) -> None:
    element.text = " ".join(f"{float(v):.12g}" for v in values)


def scaled_model(tree, factors: dict, offsets: dict):
    """A copy of the model document scaled per body about its origin, markers moved then scaled."""
    tree = copy.deepcopy(tree)
    model = tree.getroot().find("Model")
    model.set("name", "truth_subject")
    for body in model.find("BodySet/objects"):
        k = factors[body.get("name")]
        _set(body.find("mass_center"), k * _floats(body.find("mass_center")))
        inertia = _floats(body.find("inertia"))
        _set(body.find("inertia"), k * k * inertia)
        for mesh in body.iter("Mesh"):
            _set(mesh.find("scale_factors"), k * _floats(mesh.find("scale_factors")))
    for frame in model.find("JointSet/objects").iter("PhysicalOffsetFrame"):
        parent = frame.find("socket_parent").text
        if parent.startswith("/bodyset/"):
            _set(frame.find("translation"), factors[parent.removeprefix("/bodyset/")] * _floats(frame.find("translation")))
    for marker in model.find("MarkerSet/objects"):
        k = factors[marker.find("socket_parent_frame").text.removeprefix("/bodyset/")]
        _set(marker.find("location"), k * (_floats(marker.find("location")) + offsets[marker.get("name")]))
    tree.getroot()[0].text = (" osimcal sample data: the true subject of models/sample (wholebody.osim scaled per segment, "
                              "uncertain markers moved); written by models/make_sample_data.py ")
    return tree


def segment_lengths(tree, generic_tree) -> list[dict]:
    """Distance from each body's proximal joint centre (its origin) to each of its child joint centres."""
    def rows(t):
        model = t.getroot().find("Model")
        joints = list(model.find("JointSet/objects"))
        proximal = {j.find("frames")[1].find("socket_parent").text.removeprefix("/bodyset/"): j.get("name") for j in joints}
        out = []
        for j in joints:
            parent_frame, child_frame = j.find("frames")
            assert not np.any(_floats(child_frame.find("translation"))), "child offsets must be zero"
            parent = parent_frame.find("socket_parent").text
            if parent.startswith("/bodyset/"):
                body = parent.removeprefix("/bodyset/")
                out.append(dict(segment=body, proximal_joint=proximal[body], distal_joint=j.get("name"),
                                length_m=float(np.linalg.norm(_floats(parent_frame.find("translation"))))))
        return out

    generic = {r["distal_joint"]: r["length_m"] for r in rows(generic_tree)}
    return [dict(r, generic_length_m=generic[r["distal_joint"]]) for r in rows(tree)]


def standing_extent(model_path: Path, geometry: Path) -> tuple[float, float]:
    """(lowest, highest) y of the model's meshes in the default pose: the sole and the vertex."""
    model = load_model(model_path)
    transforms = model.body_transforms(np.zeros((1, len(model.coordinates))))[0]
    lo, hi = np.inf, -np.inf
    for i, body in enumerate(model.bodies):
        for mesh in body.meshes:
            vertices = trimesh.load(geometry / mesh.mesh_file).vertices * mesh.scale_factors
            y = (transforms[i] @ mesh.X_B_F @ np.c_[vertices, np.ones(len(vertices))].T)[1]
            lo, hi = min(lo, y.min()), max(hi, y.max())
    return float(lo), float(hi)


# ------------------------------------------------------------------------------------------------
# The motion
# ------------------------------------------------------------------------------------------------
def sole_points(model, geometry: Path) -> dict:
    """Foot body index -> its mesh vertices (foot frame, scaled), the points that can touch the floor."""
    out = {}
    for i, body in enumerate(model.bodies):
        if body.name.startswith("foot_"):
            mesh = body.meshes[0]
            vertices = trimesh.load(geometry / mesh.mesh_file).vertices * mesh.scale_factors
            out[i] = (mesh.X_B_F @ np.c_[vertices, np.ones(len(vertices))].T)
    return out


def keep_on_floor(model, q: np.ndarray, soles: dict) -> np.ndarray:
    """Shift pelvis_ty so that the lowest sole point of either foot stays at y = 0 (smoothed)."""
    transforms = model.body_transforms(q)
    lowest = np.min([(transforms[:, i] @ points)[:, 1].min(axis=1) for i, points in soles.items()], axis=0)
    b, a = butter(2, FLOOR_CONTACT_LOWPASS / (RATE / 2))
    q = q.copy()
    q[:, model.coordinate_index("pelvis_ty")] -= filtfilt(b, a, lowest)
    return q


def throw_coordinates(rng, model, standing_pelvis_height: float) -> tuple[np.ndarray, np.ndarray, dict]:
    """(time (N,), q (N, n_coordinates) in rad / m, the per-throw variation) of one throw, before the floor contact."""
    time = np.arange(round(DURATION * RATE)) / RATE
    knots = np.array(PHASES)
    room = 0.3 * np.minimum(np.diff(knots)[:-1], np.diff(knots)[1:])  # shifts keep the phases in order
    phases = knots.copy()
    phases[1:-1] += rng.uniform(-1.0, 1.0, len(room)) * np.minimum(TIME_JITTER, room)
    start = np.array([rng.uniform(-START_SPREAD, START_SPREAD), 0.0, rng.uniform(-START_SPREAD, START_SPREAD)])
    q = np.zeros((len(time), len(model.coordinates)))
    for i, c in enumerate(model.coordinates):
        values = np.array(KEYFRAMES[c.name], dtype=float)
        if c.motion_type == "translational":
            values = values + rng.normal(0.0, KEYFRAME_JITTER_DEG / 400.0, len(values))
            values += start["xyz".index(c.name[-1])] + (standing_pelvis_height if c.name == "pelvis_ty" else 0.0)
        else:
            values = np.radians(values + rng.normal(0.0, KEYFRAME_JITTER_DEG, len(values)))
            margin = np.radians(RANGE_MARGIN_DEG)
            values = np.clip(values, c.range[0] + margin, c.range[1] - margin)
        q[:, i] = PchipInterpolator(phases, values)(time)
    return time, q, dict(phase_times_s=phases.tolist(), start_position_m=start.tolist())


def skin_noise(rng, shape) -> np.ndarray:
    """Smooth noise (low-passed white noise, RMS SKIN_NOISE_RMS per axis) plus white noise; shape (N, M, 3)."""
    b, a = butter(2, SKIN_NOISE_CUTOFF / (RATE / 2))
    pad = int(RATE)  # one second either side, cropped: no filter start-up at the ends
    smooth = filtfilt(b, a, rng.normal(size=(shape[0] + 2 * pad,) + tuple(shape[1:])), axis=0)[pad:-pad]
    smooth *= SKIN_NOISE_RMS / np.sqrt(np.mean(smooth**2, axis=0, keepdims=True))
    return smooth + rng.normal(0.0, WHITE_NOISE_SD, shape)


def write_c3d(path: Path, labels, positions_model: np.ndarray) -> None:
    """positions (N, M, 3) in the model's Y-up ground (m) -> a Z-up lab C3D in mm."""
    lab = positions_model @ LAB_FROM_MODEL.T * 1000.0
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [RATE]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    points = np.ones((4, lab.shape[1], lab.shape[0]))
    points[:3] = lab.transpose(2, 1, 0)
    c3d["data"]["points"] = points
    c3d.write(str(path))


def write_mot(path: Path, time, q, model) -> None:
    values = np.where(model.rotational, np.degrees(q), q)
    header = f"{path.stem}\nversion=1\nnRows={len(time)}\nnColumns={len(model.coordinates) + 1}\ninDegrees=yes\nendheader\n"
    lines = ["\t".join(["time"] + model.coordinate_names)]
    lines += ["\t".join([f"{t:.2f}"] + [f"{v:.5f}" for v in row]) for t, row in zip(time, values)]
    path.write_text(header + "\n".join(lines) + "\n")


# ------------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT_DIR)
    parser.add_argument("--seed", type=int, default=SEED, help="another subject, motions and noise (the shipped sample uses the default)")
    args = parser.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    generic_tree = etree.parse(str(GENERIC), etree.XMLParser(remove_blank_text=True))
    generic = load_model(GENERIC)
    free_axes = json.loads(FREE_AXES.read_text())
    parent_of = {b.name: generic.bodies[b.parent].name for b in generic.bodies if b.parent >= 0}
    tied = {name: parent_of[name] for name in json.loads(TIED.read_text())}
    factors, offsets = draw_truth(rng, generic.body_names, free_axes, tied)

    truth_path = out / "truth_subject.osim"
    truth_tree = scaled_model(generic_tree, factors, offsets)
    etree.indent(truth_tree, space="  ")
    truth_path.write_bytes(etree.tostring(truth_tree, pretty_print=True, xml_declaration=True, encoding="UTF-8"))
    truth = load_model(truth_path)
    sole, vertex = standing_extent(truth_path, GENERIC.parent / "Geometry")
    soles = sole_points(truth, GENERIC.parent / "Geometry")

    throws = []
    for n in range(1, N_THROWS + 1):
        time, q, variation = throw_coordinates(rng, truth, -sole)
        q = keep_on_floor(truth, q, soles)
        positions = truth.marker_positions(q)
        positions = positions + skin_noise(rng, positions.shape)
        write_c3d(out / f"throw{n}.c3d", truth.marker_names, positions)
        write_mot(out / f"throw{n}_truth.mot", time, q, truth)
        throws.append(dict(c3d=f"throw{n}.c3d", coordinates=f"throw{n}_truth.mot", frames=len(time), **variation))

    lengths = segment_lengths(truth_tree, generic_tree)
    locations = {m.name: m.location for m in truth.markers}
    record = {
        "description": "Synthetic overhead throws of a known subject: wholebody.osim with per-segment factors and moved uncertain markers.",
        "generator": "models/make_sample_data.py",
        "seed": args.seed,
        "generic_model": "../osim/wholebody.osim",
        "true_model": truth_path.name,
        "rate_hz": RATE,
        "lab_from_model": LAB_FROM_MODEL.tolist(),
        "subject": {"height_m": vertex - sole, "mass_kg": sum(b.mass for b in generic.bodies),
                    "ground_y_in_model_at_default_pose_m": sole},
        "segment_factors": factors,
        "marker_offsets": {name: {"body": truth.bodies[truth.markers[truth.marker_index(name)].body].name, "free_axes": free_axes[name],
                                  "offset_m": offsets[name].tolist(), "true_location_m": locations[name].tolist()}
                           for name in truth.marker_names},
        "marker_offset_convention": "true location = k_segment * (generic location + offset_m); offset_m in the segment frame, generic scale",
        "segment_lengths": lengths,
        "noise": {"skin_rms_m_per_axis": SKIN_NOISE_RMS, "skin_lowpass_hz": SKIN_NOISE_CUTOFF, "white_sd_m_per_axis": WHITE_NOISE_SD,
                  "independent_per_marker_and_throw": True},
        "motion": {"phases_s": list(PHASES), "keyframe_jitter_deg": KEYFRAME_JITTER_DEG, "time_jitter_s": TIME_JITTER,
                   "interpolation": "PCHIP", "throws": throws},
    }
    (out / "truth.json").write_text(json.dumps(record, indent=1) + "\n")
    print(f"{out}: {N_THROWS} throws, true factors {min(factors.values()):.3f}-{max(factors.values()):.3f}, "
          f"height {vertex - sole:.4f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
