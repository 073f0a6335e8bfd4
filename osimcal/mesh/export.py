"""File-level conversions of models behind ``osimcal convert MODEL.osim -o OUT``.

- ``.glb``/``.gltf``: the model posed at one frame of a motion (or its default pose), or the
  whole motion as a glTF animation, with model markers and optionally a trial's markers.
- ``.osim``: a 3.x model written in the 4.x format, and/or its meshes baked (scale factors
  multiplied into new mesh files in ``Geometry/`` beside the output).
"""

from __future__ import annotations

from pathlib import Path

from lxml import etree

from ..atomic import atomic_write, refuse_overwrite_input
from ..errors import ConfigError
from ..model.parse import _is_legacy, load_model, model_from_tree
from ..model.write import document_bytes

__all__ = ["export_scene", "convert_model"]


def export_scene(model_path, output, *, motion=None, frame: int | None = None, trial=None, marker_set=None,
                 geometry=(), allow_missing: bool = False, rotate=None) -> Path:
    """Write the model as glTF: posed at row `frame` of `motion` (default pose without one),
    or animated over the whole motion when `frame` is None. `trial` (.trc/.c3d, optionally
    rotated by `rotate`) adds measured markers: the frame nearest in time (or frame `frame`
    of the trial without a motion)."""
    import dataclasses

    import numpy as np

    from ..kinematics.motion import coordinates_from_motion
    from ..mocap import read_markers, read_motion
    from .gltf import motion_animation, nearest_frame, posed_scene, write_glb

    model = load_model(model_path, markers=marker_set)
    traj = read_markers(trial, rotate=rotate) if trial is not None else None
    inputs = [p for p in (model_path, motion, trial, marker_set) if p is not None]
    if motion is None:
        if frame is not None and traj is None:
            raise ConfigError("--frame needs --motion (a row of coordinates) or --markers (a trial frame)")
        q, time = model.default_q, None
        if traj is not None:
            k = 0 if frame is None else frame
            if not -traj.n_frames <= k < traj.n_frames:
                raise ConfigError(f"--frame {k}: {trial} has {traj.n_frames} frames (0..{traj.n_frames - 1})")
            time = traj.times[k]
        measured = None if traj is None else nearest_frame(traj, time)
        scene = posed_scene(model, q, measured=measured, search_paths=geometry, allow_missing=allow_missing)
        return write_glb(scene, output, inputs=inputs)
    table = read_motion(motion)
    Q = coordinates_from_motion(model, table)
    if frame is None:  # every measured marker gets a node (hidden by the animation while missing)
        measured = None
        if traj is not None:
            first = nearest_frame(traj, table.times[0])
            seen = np.isfinite(traj.positions).all(axis=2)
            fill = traj.positions[seen.argmax(axis=0), np.arange(traj.n_markers)]
            measured = dataclasses.replace(first, positions=np.where(np.isfinite(first.positions), first.positions, fill[None]))
        scene = posed_scene(model, Q[0], search_paths=geometry, allow_missing=allow_missing, measured=measured)
        return write_glb(scene, output, animation=motion_animation(model, table.times, Q, traj), inputs=inputs)
    if not -len(Q) <= frame < len(Q):
        raise ConfigError(f"--frame {frame}: {motion} has {len(Q)} rows (0..{len(Q) - 1})")
    measured = None if traj is None else nearest_frame(traj, float(np.asarray(table.times)[frame]))
    scene = posed_scene(model, Q[frame], measured=measured, search_paths=geometry, allow_missing=allow_missing)
    return write_glb(scene, output, inputs=inputs)


def convert_model(model_path, output, *, bake: str | None = None, geometry=(), allow_missing: bool = False) -> Path:
    """Write a 3.x model in the 4.x format (see `osimcal.model.convert`); with `bake`
    ('vtp'|'stl'|'obj') also bake its meshes into ``Geometry/`` beside `output`."""
    from ..model.convert import convert_to_4x
    from .bake import bake_meshes

    refuse_overwrite_input(output, [model_path])  # before any mesh is written
    model, output = load_model(model_path), Path(output)
    legacy = _is_legacy(model.document, model.path)
    if not legacy and bake is None:
        raise ConfigError(f"{model_path} is already in the 4.x format (Version {model.version}); "
                          "nothing to convert (use --bake-meshes to bake its meshes)")
    if bake is None:
        data = etree.tostring(convert_to_4x(model), xml_declaration=True, encoding="UTF-8") + b"\n"
    else:
        converted = model_from_tree(convert_to_4x(model), model.path) if legacy else model
        baked = bake_meshes(converted, output.parent / "Geometry", bake, geometry, allow_missing=allow_missing, model_path=output)
        data = document_bytes(baked)
    with atomic_write(output, "wb", inputs=[model_path]) as handle:
        handle.write(data)
    return output
