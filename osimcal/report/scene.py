"""The data of the report's 3D view: each calibrated model posed over its trials, read from the
output folder's files (the calibrated .osim and its Geometry/, each ``<trial>_ik.mot``, and the
measured trials that ``setup_calibrate.xml`` names).

Per calibration: the meshes in their body's frame (decimated to a budget of triangles); per
trial, at most `MAX_FRAMES` evenly spread frames of the IK motion (their rows of the .mot, which
the view's clock numbers them by, of its "motion_frames"): the body poses, the model's
markers, the measured markers nearest in time, and the skeleton (a line from each joint centre
to its child joints' centres). Numbers go to the page as base64 little-endian float32 / uint32
arrays (metres, OpenSim's Y-up ground frame), which `viewer.js` draws.
"""

from __future__ import annotations

import base64
import warnings
from pathlib import Path

import numpy as np

from ..errors import OsimcalError, OsimcalWarning

__all__ = ["scene_data", "MAX_FRAMES", "MAX_TRIANGLES"]

MAX_FRAMES = 120  # per trial
MAX_TRIANGLES = 60_000  # per calibration, after decimation


def _b64(array, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()).decode("ascii")


def decimate(vertices: np.ndarray, faces: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: vertices (V, 3) merged on a grid of `cell` (m), faces (F, 3) that
    collapse dropped. Returns (vertices, faces)."""
    keys = np.floor(vertices / cell).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse)
    merged = np.zeros((len(first), 3))
    np.add.at(merged, inverse, vertices)
    merged /= counts[:, None]
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return merged, f[keep]


def _meshes(model, problems: list, label: str) -> list:
    """[{"body", "color", "vertices", "faces"}] of the model's visible meshes, in body frames."""
    from ..mesh.gltf import mesh_items

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", OsimcalWarning)
        try:
            items = mesh_items(model, allow_missing=True)
        except (OsimcalError, OSError, ValueError) as exc:
            problems.append(f"{label}: 3D view without meshes: {exc}")
            return []
    if any(issubclass(w.category, OsimcalWarning) for w in caught):
        problems.append(f"{label}: 3D view: some mesh files of {Path(model.path).name} were not found beside it or in "
                        "Geometry/ (the view shows the skeleton and the markers without them)")
    parts = []
    for body, _, X_B_F, mesh in items:
        if body < 0:
            continue  # ground meshes (platforms) are left out of the view
        v = np.asarray(mesh.vertices, float) @ np.asarray(X_B_F)[:3, :3].T + np.asarray(X_B_F)[:3, 3]
        color = getattr(getattr(mesh.visual, "material", None), "baseColorFactor", None)
        rgb = [float(c) / 255 if max(color[:3]) > 1 else float(c) for c in color[:3]] if color is not None else [0.9, 0.88, 0.8]
        parts.append({"body": int(body), "color": rgb, "vertices": v, "faces": np.asarray(mesh.faces, np.int64)})
    total = sum(len(p["faces"]) for p in parts)
    cell = 0.002
    while total > MAX_TRIANGLES and cell < 0.05:
        for p in parts:
            p["vertices"], p["faces"] = decimate(p["vertices"], p["faces"], cell)
        total = sum(len(p["faces"]) for p in parts)
        cell *= 1.5
    return [{"body": p["body"], "color": p["color"], "vertices": _b64(p["vertices"], "f4"), "faces": _b64(p["faces"], "u4")}
            for p in parts if len(p["faces"])]


def _skeleton_pairs(model) -> list:
    """(parent joint index, joint index) for every joint whose parent body has a joint of its own."""
    return [(model.bodies[j.parent].joint, i) for i, j in enumerate(model.joints) if j.parent >= 0]


def _measured_trials(folder: Path, problems: list, label: str) -> dict:
    """{trial name: MarkerTrajectories (model axes, filtered)} named by the folder's setup_calibrate.xml."""
    from ..calibration.run import prepare_trial, static_name, trial_names
    from ..calibration.setup import read_setup

    path = folder / "setup_calibrate.xml"
    if not path.is_file():
        problems.append(f"{label}: 3D view without the measured markers: no setup_calibrate.xml in {folder}")
        return {}
    try:
        setup = read_setup(path)
    except (OsimcalError, OSError, ValueError) as exc:
        problems.append(f"{label}: 3D view without the measured markers: {exc}")
        return {}
    names = trial_names(setup.trial_files)
    sources = [(name, t, None) for name, t in zip(names, setup.trial_files)]
    if setup.static_file is not None:
        sources.append((static_name(setup.static_file, names), setup.static_file, setup.static_time_range))
    out = {}
    for name, source, time_range in sources:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", OsimcalWarning)
                out[name] = prepare_trial(source, rotate=setup.lab_axes, filter_hz=setup.filter_cutoff, time_range=time_range)
        except (OsimcalError, OSError, ValueError) as exc:
            problems.append(f"{label}: 3D view without the measured markers of {name}: {exc}")
    return out


def _trial_frames(model, all_times, all_q, measured, pairs):
    """One trial's view data (see the module docstring) from its motion (times (N,) s, coordinates
    (N, C)), or None when the motion has no frame."""
    if len(all_times) == 0:
        return None
    rows = np.unique(np.linspace(0, len(all_times) - 1, min(MAX_FRAMES, len(all_times))).round().astype(int))
    q, times = all_q[rows], all_times[rows]
    X = model.body_transforms(q)  # (N, B, 4, 4)
    centres = np.stack([X[:, j.child] @ np.asarray(j.X_B_M)[:, 3] for j in model.joints], axis=1)[..., :3]  # (N, J, 3)
    skeleton = np.stack([centres[:, [a for a, _ in pairs]], centres[:, [b for _, b in pairs]]], axis=2)  # (N, S, 2, 3)
    out = {"times": _b64(times, "f4"), "frames": int(len(rows)), "rows": rows.tolist(), "motion_frames": int(len(all_times)), "bodies": _b64(X[:, :, :3, :].transpose(0, 1, 3, 2), "f4"),
           "model_markers": _b64(model.marker_positions(q), "f4"), "skeleton": _b64(skeleton, "f4"), "segments": len(pairs)}
    if measured is not None:
        index = np.clip(np.searchsorted(measured.times, times), 0, measured.n_frames - 1)
        before = np.clip(index - 1, 0, measured.n_frames - 1)
        index = np.where(np.abs(measured.times[before] - times) < np.abs(measured.times[index] - times), before, index)
        out["measured"] = _b64(measured.positions[index], "f4")
        out["measured_names"] = list(measured.names)
    return out


def scene_data(results, problems: list) -> dict | None:
    """The 3D view's data for every calibration with a calibrated model and IK motions; None when
    there is nothing to show. What cannot be shown is added to `problems`, naming the file."""
    scenes = []
    for cal in results.calibrations:
        if cal.model_file is None or not cal.motions:
            continue
        label = f"calibration {cal.name}"
        model = cal.calibrated_model(problems)
        if model is None:
            continue
        measured = _measured_trials(cal.folder, problems, label)
        pairs = _skeleton_pairs(model)
        trials = []
        for trial in cal.motions:
            try:
                frames = _trial_frames(model, *cal.ik_motion(trial, problems), measured.get(trial), pairs)
            except (OsimcalError, OSError, ValueError) as exc:
                problems.append(f"{label}: no 3D view of {trial}: {exc}")
                continue
            if frames is not None:
                trials.append({"name": trial, **frames})
        if trials:
            scenes.append({"calibration": cal.name, "bodies": len(model.bodies), "marker_names": list(model.marker_names),
                           "meshes": _meshes(model, problems, label), "trials": trials})
    return {"scenes": scenes} if scenes else None
