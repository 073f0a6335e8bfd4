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

The extent is a height only if the model is a standing body (`standing_problem`): it lies within
`STATURE_RANGE_M` and the model's root body (the one joined to the ground that carries the most
bodies: the pelvis) has legs below it and a trunk and head above it, its origin between
`ROOT_BAND` of the extent above the lowest point, and its highest point is on the head (a mesh,
or a marker `HEAD_MARKER` names: an extent that ends at C7 misses the head). An arm, a leg or a
shoulder model, or one measured to its shoulders, is refused
(`ConfigError`: arm26 measures 0.57 m from its markers, a factor 3.14 for 1.80 m); give the stature
of the person it was built from (``model_height_m=`` / ``--model-height``), which is never checked.
"""

from __future__ import annotations

import re
import warnings

import numpy as np

from ..errors import ConfigError, OsimcalWarning
from ..kinematics.forward import kinematic_state
from ..model.types import GROUND
from ..validate import check_height, check_mass
from .rules import positive, scale_model

__all__ = ["model_height", "measure_height", "height_measure", "default_pose_extent", "standing_problem", "uniform_scale",
           "check_height", "STATURE_RANGE_M", "ROOT_BAND", "HEAD_MARKER"]

STATURE_RANGE_M = (0.9, 2.2)
"""A standing body's height (m) measured on a generic model: from a toddler (WHO Child Growth
Standards 2006: median height at 24 months 0.87 m) to beyond the tallest adults (NCD Risk Factor
Collaboration, eLife 2016: the tallest national mean, Dutch men, 1.825 m; 2.2 m is over 5 SD of
about 7 cm above it). An extent outside it is a partial model (arm26 0.57 m) or a wrong unit."""
ROOT_BAND = (0.35, 0.70)
"""Where a standing body's root body origin lies in its height, as a fraction above the lowest
point: the hip joint stands at 0.530 of the stature (Drillis & Contini 1966, in Winter,
Biomechanics and Motor Control of Human Movement, 4th ed., fig. 4.1), so the legs are about half
the height below the pelvis and the trunk and head the rest above it. The 17 whole-body models in
../shared/data and models/ put it at 0.51-0.66; legs-only models at 0.86-0.92 (no trunk or head
above), arm and shoulder models at 0.73-1.0 or 0.04-0.38 (no legs below)."""


HEAD_MARKER = re.compile(r"head|hd|vertex|skull|crown|glab|nose|eye|ear|tragus", re.IGNORECASE)
"""A marker named as one on the head (Top.Head, Head, RFHD/LFHD/RBHD/LBHD, Vertex, ...): without a
mesh above it, the extent of a standing body ends at the head only at such a marker. One that
ends at C7 or the shoulders misses the head and neck, some 15 % of the stature (the shoulder
stands at 0.818 of it, Drillis & Contini): OpenCap's LaiArnold2017 markers span 1.645 m, its
meshes 1.898 m."""


def _up(model) -> np.ndarray:
    g = np.array([0.0, -9.80665, 0.0]) if model.gravity is None else np.asarray(model.gravity, dtype=float)
    n = np.linalg.norm(g)
    return np.array([0.0, 1.0, 0.0]) if n == 0 else -g / n


def model_height(model, *, search_paths=(), meshes: bool = True, subject_height: float | None = None) -> float:
    """The model's height in m: the default-pose extent along -gravity of the body meshes'
    vertices, the markers and the body origins (see module docstring). `subject_height` (m), if
    given, only makes a refusal name the factor it would have given."""
    return measure_height(model, search_paths=search_paths, meshes=meshes, subject_height=subject_height)[0]


def measure_height(model, *, search_paths=(), meshes: bool = True, subject_height: float | None = None) -> tuple[float, str]:
    """(`model_height`, a note saying what it was measured from); warns when meshes are missing
    or the model has none (the height then comes from markers and body origins only), and raises
    `ConfigError` when only body origins are left (no mesh found and no markers) or the model is
    not a standing body (`standing_problem`)."""
    height, what, used, missing = height_measure(model, search_paths=search_paths, meshes=meshes,
                                                 subject_height=subject_height)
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


def height_measure(model, *, search_paths=(), meshes: bool = True, subject_height: float | None = None) -> tuple[float, str, int, list]:
    """(height m, what it was measured from, meshes used, mesh files not found), without warnings;
    raises `ConfigError` when the model is not a standing body (`standing_problem`; the message
    names the factor `subject_height` / height when the subject height is given)."""
    heights, top, root_up, used, missing = _heights_up(model, search_paths, meshes)
    what = f"{used} body meshes, {len(model.markers)} markers and {len(model.bodies)} body origins"
    problem = standing_problem(model, heights, root_up) or _headless(model, heights, top) if used or model.markers else ""
    if problem:
        raise ConfigError(_not_standing(model, problem, float(heights.max() - heights.min()), what, missing, subject_height))
    return float(heights.max() - heights.min()), what, used, missing


def default_pose_extent(model, *, search_paths=(), meshes: bool = True) -> float:
    """The extent (m) along -gravity of the body origins, markers and meshes found in the default
    pose, not checked to be a stature (`height_measure` checks it)."""
    heights = _heights_up(model, search_paths, meshes)[0]
    return float(heights.max() - heights.min())


def standing_problem(model, heights: np.ndarray, root_up: float) -> str:
    """Why points at `heights` (m along up) with the root body's origin at `root_up` are not a
    standing body ('' if they are): an extent outside `STATURE_RANGE_M`, or a root outside
    `ROOT_BAND` of it."""
    lo, hi = float(np.min(heights)), float(np.max(heights))
    s_lo, s_hi = STATURE_RANGE_M
    if not s_lo <= hi - lo <= s_hi:
        return f"{hi - lo:.3f} m outside the {s_lo:g}-{s_hi:g} m of a standing person"
    where = (root_up - lo) / (hi - lo)
    b_lo, b_hi = ROOT_BAND
    if not b_lo <= where <= b_hi:
        root = model.bodies[_root(model)].name
        lacks = "too little below it for legs" if where < b_lo else "too little above it for a trunk and head"
        return (f"its root body '{root}' at {100 * where:.0f} % of the extent above the lowest point, {lacks} "
                f"(a standing person's pelvis is at {100 * b_lo:.0f}-{100 * b_hi:.0f} %)")
    return ""


def _headless(model, heights: np.ndarray, top: str | None) -> str:
    """Why the extent of a standing body misses its head ('' if it does not): its highest point is
    a marker not named as a head marker (`HEAD_MARKER`; `top` the highest point's marker name, None
    when a mesh vertex or body origin)."""
    if top is None or HEAD_MARKER.search(top):
        return ""
    return (f"its highest point the marker '{top}' ({float(np.max(heights) - np.min(heights)):.3f} m above the lowest), "
            "not a head marker, and no mesh above it: the extent misses the head")


def _not_standing(model, problem: str, extent: float, what: str, missing: list, subject_height) -> str:
    """The refusal of a model extent that is no stature: model, extent, how measured, factor, override."""
    where = model.path if model.path is not None else f"model '{model.name}'"
    factor = f"; the height factor would be {subject_height / extent:.3f} ({subject_height:g} m / {extent:.3f} m)" \
        if subject_height is not None and extent > 0 else ""
    meshes = f" ({len(missing)} mesh file(s) not found: if it is a whole body, give {GIVE_MESHES})" if missing else ""
    return (f"{where}: not a standing body, so its extent is no height to scale by: {extent:.3f} m along -gravity in its "
            f"default pose, measured from {what}{meshes}, with {problem}{factor}; give {GIVE_HEIGHT}: the stature of "
            "the person the model was built from")


def _root(model) -> int:
    """Index of the body joined to the ground that carries the most bodies."""
    carried = np.zeros(len(model.bodies), dtype=int)
    for i in range(len(model.bodies) - 1, -1, -1):  # topological order: children after parents
        if model.bodies[i].parent != GROUND:
            carried[model.bodies[i].parent] += 1 + carried[i]
    roots = [i for i, b in enumerate(model.bodies) if b.parent == GROUND]
    return max(roots, key=lambda i: carried[i]) if roots else 0


def _heights_up(model, search_paths, meshes: bool) -> tuple[np.ndarray, str | None, float, int, list]:
    """(heights m along up of the body origins, markers and mesh vertices in the default pose,
    the name of the marker that is the highest point (None: a mesh vertex or body origin is), the
    root body's origin's height, meshes used, mesh files not found)."""
    from ..mesh.lookup import find_mesh, load_mesh

    state = kinematic_state(model, model.default_q[None])
    up = _up(model)
    heights = [state.p[0, :-1] @ up]
    top_marker, marker_top = None, -np.inf
    if model.markers:
        markers = model.marker_positions(model.default_q[None])[0] @ up
        heights.append(markers)
        top_marker, marker_top = model.markers[int(np.argmax(markers))].name, float(markers.max())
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
    heights = np.concatenate(heights)
    top = top_marker if marker_top >= heights.max() else None
    return heights, top, float(state.p[0, _root(model)] @ up), used, missing


def uniform_scale(model, height: float, mass=None, *, model_height_m: float | None = None, search_paths=()):
    """`model` scaled by one factor, subject height / model height (both in m), on every body.

    mass : subject mass in kg (every body mass and inertia x mass / total), or None.
    model_height_m : the model's height if known, checked as a height in m (otherwise measured, see
        `model_height`).
    Returns the new Model (OpenSim's rules, `osimcal.scaling.rules.scale_model`).
    """
    h = check_height(height)
    check_mass(mass)
    if model_height_m is None:
        ref = positive(model_height(model, search_paths=search_paths, subject_height=h), f"model '{model.name}' height", "m")
    else:
        ref = check_height(model_height_m, "model height")
    factor = h / ref
    return scale_model(model, {b.name: factor for b in model.bodies}, mass=mass)
