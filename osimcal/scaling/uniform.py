"""Uniform scaling to a subject's height: one factor = subject height / model height.

The model height is a measure taken from the model itself, in its default pose: the extent along
"up" (minus gravity) of everything that has a position on the bodies, i.e. the vertices of the
bodies' meshes (each scaled by its ``scale_factors``) together with the model markers and the
body origins. With all meshes found (model folder, its ``Geometry/``, then `search_paths`) this
is the standing height from the sole of the foot to the top of the skull (gait2392: 1.685 m;
from its 39 scale-set markers and body origins alone: 1.674 m). When meshes are missing the markers and body origins are used and a warning says so:
markers usually sit a few centimetres inside that envelope (heel and head markers), so give
the model height (``model_height_m=`` / ``--model-height``) if no mesh is available. Body origins
alone (no mesh found, no markers) are no height: joint centres miss the feet and the head
(gait2392: 1.017 m for 1.685 m), so that is refused (`ConfigError`).
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import ConfigError, OsimcalWarning
from ..kinematics.forward import kinematic_state
from ..validate import check_height, check_mass
from .rules import positive, scale_model

__all__ = ["model_height", "measure_height", "height_measure", "uniform_scale", "check_height"]


def _up(model) -> np.ndarray:
    g = np.array([0.0, -9.80665, 0.0]) if model.gravity is None else np.asarray(model.gravity, dtype=float)
    n = np.linalg.norm(g)
    return np.array([0.0, 1.0, 0.0]) if n == 0 else -g / n


def model_height(model, *, search_paths=(), meshes: bool = True) -> float:
    """The model's height in m: the default-pose extent along -gravity of the body meshes'
    vertices, the markers and the body origins (see module docstring)."""
    return measure_height(model, search_paths=search_paths, meshes=meshes)[0]


def measure_height(model, *, search_paths=(), meshes: bool = True) -> tuple[float, str]:
    """(`model_height`, a note saying what it was measured from); warns when meshes are missing
    or the model has none (the height then comes from markers and body origins only), and raises
    `ConfigError` when only body origins are left (no mesh found and no markers)."""
    height, what, used, missing = height_measure(model, search_paths=search_paths, meshes=meshes)
    if not used and not model.markers:
        raise ConfigError(_origins_only(model, search_paths, meshes, missing))
    if missing:
        shown = ", ".join(missing[:6]) + (", ..." if len(missing) > 6 else "")
        warnings.warn(f"model '{model.name}': height measured without {len(missing)} mesh(es) not found ({shown}); "
                      f"it may be underestimated: give {GIVE_HEIGHT} or {GIVE_MESHES}", OsimcalWarning, stacklevel=4)
    elif meshes and not used:
        warnings.warn(f"model '{model.name}' has no meshes: its height ({height:.3f} m) is measured from {what}, which "
                      f"usually falls a few cm short of the standing height: give {GIVE_HEIGHT}", OsimcalWarning, stacklevel=4)
    return height, what


# how to give what the measure lacks, in the Python API's and the CLI's words (the text is shared)
GIVE_HEIGHT = "the model height (model_height_m= / --model-height H)"
GIVE_MESHES = "the mesh folder (search_paths= / --geometry DIR)"
GIVE_MARKERS = "markers (load_model(markers=) / --markers SET.xml)"


def _origins_only(model, search_paths, meshes: bool, missing: list) -> str:
    """Why a height from body origins alone is refused, and what to give instead."""
    from ..mesh.lookup import search_dirs

    if not meshes:
        no_mesh = "meshes not used"
    elif missing:
        dirs = ", ".join(str(d) for d in search_dirs(model.path, search_paths)) or "no folders"
        no_mesh = f"none of its {len(missing)} mesh file(s) found (looked in {dirs})"
    else:
        no_mesh = "it has no meshes"
    where = model.path if model.path is not None else f"model '{model.name}'"
    return (f"{where}: no standing height to scale by: {no_mesh} and it has no markers, so only its "
            f"{len(model.bodies)} body origins are left (joint centres, which miss the feet and the head); "
            f"give {GIVE_HEIGHT}, {GIVE_MESHES} or {GIVE_MARKERS}")


def height_measure(model, *, search_paths=(), meshes: bool = True) -> tuple[float, str, int, list]:
    """(height m, what it was measured from, meshes used, mesh files not found), without warnings."""
    from ..mesh.lookup import find_mesh, load_mesh

    state = kinematic_state(model, model.default_q[None])
    up = _up(model)
    heights = [state.p[0, :-1] @ up]
    if model.markers:
        heights.append(model.marker_positions(model.default_q[None])[0] @ up)
    used, missing = 0, []
    if meshes:
        for b, body in enumerate(model.bodies):
            for mesh in body.meshes:
                path = find_mesh(mesh.mesh_file, model.path, search_paths) if mesh.mesh_file else None
                if path is None:
                    missing.append(mesh.mesh_file)
                    continue
                local = np.asarray(load_mesh(path).vertices, dtype=float) * mesh.scale_factors
                in_body = local @ mesh.X_B_F[:3, :3].T + mesh.X_B_F[:3, 3]
                heights.append((in_body @ state.R[0, b].T + state.p[0, b]) @ up)
                used += 1
    h = np.concatenate(heights)
    what = f"{used} body meshes, {len(model.markers)} markers and {len(model.bodies)} body origins"
    return float(h.max() - h.min()), what, used, missing


def uniform_scale(model, height: float, mass=None, *, model_height_m: float | None = None, search_paths=()):
    """`model` scaled by one factor, subject height / model height (both in m), on every body.

    mass : subject mass in kg (every body mass and inertia x mass / total), or None.
    model_height_m : the model's height if known (otherwise measured, see `model_height`).
    Returns the new Model (OpenSim's rules, `osimcal.scaling.rules.scale_model`).
    """
    h = check_height(height)
    check_mass(mass)
    ref = model_height(model, search_paths=search_paths) if model_height_m is None else model_height_m
    ref = positive(ref, f"model '{model.name}' height", "m")
    factor = h / ref
    return scale_model(model, {b.name: factor for b in model.bodies}, mass=mass)
