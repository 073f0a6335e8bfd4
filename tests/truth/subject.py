"""A synthetic subject made by OpenSim: the generic model scaled by known asymmetric per-segment
factors (OpenSim's Model.scale, as its ScaleTool applies them; see `_factors`), some markers moved
5-20 mm (along the model's declared free axes, if it has a sidecar), a static trial in the case's
static pose and a motion trial at the case's OpenSim coordinates, whose markers OpenSim computes
(Marker.getLocationInGround), written by OpenSim's TRCFileAdapter in mm, plus noise.

Noise, per marker, axis and trial (unless `noise=False`):
* skin artefact, `SKIN_RMS` per axis in the segment's frame, of two parts: 60 % of its variance a
  smooth function of the adjacent joints' angles (linear and quadratic in their change from the
  static pose, so it repeats with the pose, as soft tissue does, and is zero in the static pose),
  40 % white noise low-passed at `SKIN_LOWPASS_HZ` (zero-lag Butterworth);
* white noise, `WHITE_SD` per axis in ground.
Everything is drawn from one generator seeded by (seed, case), so a subject is the same on every
run and machine.
"""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import numpy as np
from scipy.signal import butter, filtfilt

from .cases import Case
from .opensim_io import (body_of_marker, coordinate_names, load, opensim, pose_frames, quiet_stdout, read_motion,
                         write_trc)
from .paths import resolve

__all__ = ["make_subject", "static_pose", "subject_height", "SKIN_RMS", "WHITE_SD", "SEGMENT_RANGE", "OFFSET_RANGE"]

SEGMENT_RANGE = (0.02, 0.10)  # |k - 1| per segment pair
SIDE_ASYMMETRY = 0.018  # each side: x (1 +- U(0, this))
OFFSET_RANGE = (0.005, 0.020)  # m, moved markers
SKIN_RMS = 0.003  # m per axis
POSE_SHARE = 0.6  # share of the skin artefact's variance that repeats with the pose
SKIN_LOWPASS_HZ = 2.0
WHITE_SD = 0.001  # m per axis
STATIC_FRAMES, STATIC_RATE = 30, 60.0


def _rng(case: Case, seed: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32(case.name.encode())])


def _side_stem(body: str) -> str:
    """The body's name without its side suffix ('femur_r' -> 'femur')."""
    return body[:-2] if body[-2:] in ("_r", "_l") else body


def _factors(model, case: Case, rng) -> dict:
    """{body: k}: each segment pair gets 1 +- U(SEGMENT_RANGE) (random sign), each side of it
    that times 1 + U(-SIDE_ASYMMETRY, SIDE_ASYMMETRY), so |k - 1| <= 12 % and left and right
    differ. A body no marker rides on takes its parent's factor (nothing in the data could tell
    the two apart, and the noiseless target needs a subject the model can represent), and so do
    the bodies of `case.shared_factors`."""
    bodies = [model.getBodySet().get(i).getName() for i in range(model.getBodySet().getSize())]
    stems = {}
    for stem in dict.fromkeys(_side_stem(b) for b in bodies):
        stems[stem] = 1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(*SEGMENT_RANGE)
    k = {b: stems[_side_stem(b)] * (1.0 + rng.uniform(-SIDE_ASYMMETRY, SIDE_ASYMMETRY)) for b in bodies}
    markers = model.getMarkerSet()
    carrying = {body_of_marker(model, markers.get(i)) for i in range(markers.getSize())
                if markers.get(i).getName() not in case.excluded}
    parents = _parents(model)
    follows = dict(case.shared_factors)
    follows.update({b: parents[b] for b in bodies if b not in carrying and parents.get(b, "ground") != "ground"})
    for body in _root_first(parents, bodies):
        if body in follows:
            k[body] = k[follows[body]]
    return k


def _parents(model) -> dict:
    """{child body: parent body (or 'ground')}."""
    joints = model.getJointSet()
    return {joints.get(i).getChildFrame().findBaseFrame().getName(): joints.get(i).getParentFrame().findBaseFrame().getName()
            for i in range(joints.getSize())}


def _root_first(parents: dict, bodies) -> list:
    depth = {}

    def level(b):
        if b not in depth:
            depth[b] = 0 if parents.get(b, "ground") == "ground" else level(parents[b]) + 1
        return depth[b]

    return sorted(bodies, key=level)


def _scale(model, state, factors: dict, mass: float):
    osim = opensim()
    scales = osim.ScaleSet()
    for body, k in factors.items():
        s = osim.Scale()
        s.setSegmentName(body)
        s.setScaleFactors(osim.Vec3(k, k, k))
        s.setApply(True)
        scales.cloneAndAppend(s)
    if not model.scale(state, scales, True, mass):
        raise RuntimeError("OpenSim's Model.scale failed")
    return model.initSystem()


def _free_axes(case: Case) -> dict:
    return json.loads(resolve(case.free_axes_file).read_text()) if case.free_axes_file else {}


def _move_markers(model, case: Case, rng) -> dict:
    """Move `case.moved` by OFFSET_RANGE in a random direction (within the model's declared free
    axes, if any); returns {marker: offset (3,) m in its body frame}."""
    osim = opensim()
    axes = _free_axes(case)
    offsets = {}
    for name in case.moved:
        mask = np.array([a in axes[name] for a in "xyz"], float) if name in axes else np.ones(3)
        direction = rng.normal(size=3) * mask
        offset = direction / np.linalg.norm(direction) * rng.uniform(*OFFSET_RANGE)
        marker = model.getMarkerSet().get(name)
        marker.set_location(osim.Vec3(*(marker.get_location().to_numpy() + offset)))
        offsets[name] = offset
    return offsets


def static_pose(case: Case, model, cache: Path) -> np.ndarray:
    """The static pose (C,) in the model's coordinate order (see `Case.static`)."""
    kind = case.static[0]
    if kind == "default":
        coords = model.getCoordinateSet()
        return np.array([coords.get(i).getDefaultValue() for i in range(coords.getSize())])
    if kind == "motion":
        times, q = read_motion(model, resolve(case.static[1]))
        return q[int(np.argmin(np.abs(times - case.static[2])))]
    out = cache / f"{case.name}_static_ik.mot"
    if not out.exists():
        _static_ik(case, out)
    return read_motion(model, out)[1].mean(axis=0)


def _static_ik(case: Case, out: Path) -> None:
    """OpenSim's IK of the real static trial on OpenSim's reference model of that subject."""
    osim = opensim()
    _, trc, reference, (t0, t1) = case.static
    tool = osim.InverseKinematicsTool(str(resolve(case.ik_setup)))
    tool.set_model_file(str(resolve(reference)))
    tool.setMarkerDataFileName(str(resolve(trc)))
    tool.setStartTime(t0)
    tool.setEndTime(t1)
    tool.set_report_errors(False)
    tool.set_results_directory(str(out.parent))
    tool.setOutputMotionFileName(str(out))
    with quiet_stdout():
        ok = tool.run()
    if not ok:
        raise RuntimeError("OpenSim's IK of the static trial failed")


def _adjacent_coordinates(model, body: str) -> list[int]:
    """Indices of the rotational coordinates of the joints next to `body` (its own joint unless it
    hangs from ground, and its children's)."""
    osim = opensim()
    names = coordinate_names(model)
    out = []
    joints = model.getJointSet()
    for i in range(joints.getSize()):
        joint = joints.get(i)
        parent = joint.getParentFrame().findBaseFrame().getName()
        child = joint.getChildFrame().findBaseFrame().getName()
        if child == body and parent != "ground" or parent == body:
            for c in range(joint.numCoordinates()):
                coord = joint.get_coordinates(c)
                if coord.getMotionType() != osim.Coordinate.Translational:
                    out.append(names.index(coord.getName()))
    return out


def _lowpassed(rng, shape, rate: float) -> np.ndarray:
    """White noise low-passed at SKIN_LOWPASS_HZ along axis 0, scaled to unit RMS."""
    white = rng.normal(size=shape)
    if shape[0] > 12:
        b, a = butter(2, SKIN_LOWPASS_HZ / (rate / 2))
        white = filtfilt(b, a, white, axis=0)
    return white / np.sqrt(np.mean(white**2))


def _skin(rng, q_walk, q_static, coordinate_sets, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Skin artefacts in each marker's segment frame, (F, M, 3) for the walk and (S, M, 3) for
    the static trial (see module docstring)."""
    F, M = len(q_walk), len(coordinate_sets)
    walk, static = np.zeros((F, M, 3)), np.zeros((STATIC_FRAMES, M, 3))
    for m, coords in enumerate(coordinate_sets):
        pose = np.zeros((F, 3))
        if coords:
            dq = q_walk[:, coords] - q_static[coords]
            features = np.hstack([dq, dq**2])
            pose = features @ rng.normal(size=(features.shape[1], 3))
            pose *= np.sqrt(POSE_SHARE) * SKIN_RMS / max(np.sqrt(np.mean(pose**2)), 1e-12)
        share = np.sqrt(1.0 - POSE_SHARE) if coords else 1.0
        walk[:, m] = pose + share * SKIN_RMS * _lowpassed(rng, (F, 3), rate)
        static[:, m] = share * SKIN_RMS * _lowpassed(rng, (STATIC_FRAMES, 3), STATIC_RATE)
    return walk, static


def _in_ground(local, rotations, bodies) -> np.ndarray:
    return np.stack([np.einsum("fij,fj->fi", rotations[b], local[:, m]) for m, b in enumerate(bodies)], axis=1)


def subject_height(case: Case, truth_model) -> float:
    """The subject's standing height (m), as a stadiometer would give it: the default-pose extent
    of the true model's scaled meshes (and markers), measured by `osimcal.scaling.uniform.model_height`
    with the case's mesh folder. A case without meshes takes the extent of its markers and body
    origins, unchecked (`default_pose_extent`: LaiArnold2017's end at C7, below the head), and the
    calibration is given the generic model's, measured alike (`tools.model_height_args`), so the
    height factor is the true one. It is an input of the calibration (its uniform start and the
    anthropometric prior), not a figure the suite scores."""
    import warnings  # noqa: PLC0415

    from osimcal.model import load_model  # noqa: PLC0415
    from osimcal.scaling.uniform import default_pose_extent, model_height  # noqa: PLC0415

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_model(truth_model)
        if case.geometry is None:
            return default_pose_extent(model, meshes=False)
        return model_height(model, search_paths=[resolve(case.geometry)])


def make_subject(case: Case, seed: int, folder, *, noise: bool = True, frames: int | None = None, cache=None) -> dict:
    """Write a synthetic subject into `folder`: truth.osim, static.trc, walk.trc and truth.json.

    frames : motion frames kept (evenly spread over the case's range; None: all).
    cache : folder for what does not depend on the seed (the static IK); default `folder`.
    Returns truth.json's content."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = _rng(case, seed)
    model, state = load(resolve(case.model), case.marker_set and resolve(case.marker_set))
    q_static = static_pose(case, model, Path(cache or folder))
    factors = _factors(model, case, rng)
    state = _scale(model, state, factors, case.mass)
    offsets = _move_markers(model, case, rng)
    state = model.initSystem()
    model.printToXML(str(folder / "truth.osim"))

    times, q = read_motion(model, resolve(case.motion), case.motion_range)
    if frames is not None and frames < len(times):
        rows = np.unique(np.linspace(0, len(times) - 1, frames).round().astype(int))
        times, q = times[rows], q[rows]
    marker_set = model.getMarkerSet()
    names = [marker_set.get(i).getName() for i in range(marker_set.getSize()) if marker_set.get(i).getName() not in case.excluded]
    bodies = [body_of_marker(model, marker_set.get(n)) for n in names]
    x_walk, rot_walk = pose_frames(model, state, q, names, sorted(set(bodies)))
    x_static, rot_static = pose_frames(model, state, np.repeat(q_static[None], STATIC_FRAMES, axis=0), names, sorted(set(bodies)))
    rate = 1.0 / float(np.median(np.diff(times)))
    if noise:
        skin_walk, skin_static = _skin(rng, q, q_static, [_adjacent_coordinates(model, b) for b in bodies], rate)
        x_walk = x_walk + _in_ground(skin_walk, rot_walk, bodies) + rng.normal(scale=WHITE_SD, size=x_walk.shape)
        x_static = x_static + _in_ground(skin_static, rot_static, bodies) + rng.normal(scale=WHITE_SD, size=x_static.shape)
    walk_names = [n for n in names if n not in case.dynamic_only_absent]
    walk_cols = [names.index(n) for n in walk_names]
    write_trc(folder / "walk.trc", times, walk_names, x_walk[:, walk_cols])
    write_trc(folder / "static.trc", np.arange(STATIC_FRAMES) / STATIC_RATE, names, x_static)

    truth = {
        "case": case.name, "seed": int(seed), "noise": noise,
        "noise_model": {"skin_rms_m_per_axis": SKIN_RMS, "pose_share": POSE_SHARE, "skin_lowpass_hz": SKIN_LOWPASS_HZ,
                        "white_sd_m_per_axis": WHITE_SD} if noise else None,
        "factors": factors,
        "moved_markers": {n: [float(v) for v in o] for n, o in offsets.items()},
        "walk_markers": walk_names, "static_markers": names,
        "marker_bodies": dict(zip(names, bodies)),
        "frames": len(times), "mass_kg": case.mass, "height_m": subject_height(case, folder / "truth.osim"),
    }
    (folder / "truth.json").write_text(json.dumps(truth, indent=1))
    return truth
