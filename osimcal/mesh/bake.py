"""Bake mesh scale factors into new mesh files: the model then uses scale_factors 1 1 1.

OpenSim never rewrites mesh files (scaling multiplies ``Mesh/scale_factors``); baking is for
tools that ignore scale factors, or to ship a subject's model with its own Geometry folder.
A .vtp source baked to .vtp keeps its polygons, strips and (correctly transformed) normals; .vtp
is written as ASCII, the only encoding Simbody's reader (which OpenSim uses) accepts.
"""

from __future__ import annotations

import copy
import os
import re
from pathlib import Path

import numpy as np
from lxml import etree

from ..atomic import atomic_write
from ..errors import ConfigError
from ..model.convert import model_4x
from ..model.parse import model_from_tree
from ..model.xmlutil import child, floats_of
from .lookup import load_mesh, mesh_elements, require_meshes
from .vtp import read_vtp_arrays, triangulate, write_vtp

__all__ = ["bake_meshes", "scaled_mesh", "BAKE_FORMATS"]

BAKE_FORMATS = ("vtp", "stl", "obj")


def scaled_mesh(path, scale):
    """The mesh file at `path` with vertices multiplied by `scale` (3,), as a trimesh.Trimesh
    (faces flipped when the scale mirrors, so that normals still point outwards)."""
    mesh = load_mesh(path).copy()
    scale = np.asarray(scale, float)
    mesh.vertices = np.asarray(mesh.vertices) * scale
    if np.prod(scale) < 0:
        mesh.faces = np.asarray(mesh.faces)[:, ::-1]
    return mesh


def _scaled_arrays(path, scale) -> dict:
    arrays = read_vtp_arrays(path)
    arrays["points"] = arrays["points"] * scale
    if arrays["normals"] is not None:  # normals transform with the inverse transpose
        n = arrays["normals"] / np.where(scale == 0, 1.0, scale)
        arrays["normals"] = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    if np.prod(scale) < 0:  # mirrored: flip the winding (strips become triangles)
        faces = triangulate(arrays.pop("polygons"), arrays.pop("strips"))[:, ::-1]
        arrays["faces"] = faces
    return arrays


def _write(source: Path, scale, target: Path, fmt: str, inputs) -> None:
    if fmt == "vtp" and source.suffix.lower() == ".vtp":
        write_vtp(target, _scaled_arrays(source, scale), "ascii", inputs=inputs)
        return
    mesh = scaled_mesh(source, scale)
    if fmt == "vtp":  # ascii: Simbody's (OpenSim's) .vtp reader reads no other encoding
        write_vtp(target, mesh, "ascii", inputs=inputs)
        return
    data = mesh.export(file_type=fmt)
    with atomic_write(target, "wb", inputs=inputs) as handle:
        handle.write(data.encode() if isinstance(data, str) else data)


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "model"


def bake_meshes(model, out_dir, fmt: str = "vtp", search_paths=(), *, allow_missing: bool = False, model_path=None):
    """Write each mesh (of the bodies and the ground) scaled by its scale_factors into `out_dir`;
    return the new Model.

    The returned model (a deep copy of the document, re-parsed; a 3.x model is converted to 4.x
    first) has its Mesh elements pointing at the new files, relative to the folder of
    `model_path` (where the caller will write the model; default ``out_dir/<model file name>``),
    with scale_factors ``1 1 1``. Files are named ``<mesh>_<model name>.<fmt>`` (plus the frame
    name when one file is used with different scales). Missing meshes raise MeshNotFoundError,
    or with `allow_missing` warn and are removed from the model. Source meshes are never
    overwritten.
    """
    if fmt not in BAKE_FORMATS:
        raise ConfigError(f"unknown mesh format '{fmt}' (one of {', '.join(BAKE_FORMATS)})")
    model = model_4x(model)
    out_dir = Path(out_dir)
    model_path = Path(model_path) if model_path is not None else out_dir / (model.path.name if model.path else f"{_safe(model.name)}.osim")
    tree = copy.deepcopy(model.document)
    meshes = [m for m in mesh_elements(tree) if m[2]]
    found = require_meshes(model, search_paths, allow_missing, mesh_files=[m[2] for m in meshes])
    written: dict = {}  # (source, scale) -> file name
    used: set = set()
    sources = [p for p in found.values() if p is not None]  # never written over
    for frame, el, mesh_file in meshes:
        source = found[mesh_file]
        if source is None:
            el.getparent().remove(el)
            continue
        scale = floats_of(el, "scale_factors", 3, [1, 1, 1], model.path)
        key = (source.resolve(), tuple(scale))
        if key not in written:
            stem, owner = f"{Path(mesh_file).stem}_{_safe(model.name)}", _safe(frame.rsplit("/", 1)[-1])
            name, k = f"{stem}.{fmt}", 2
            while name in used:
                name, k = f"{stem}_{owner}{'' if k == 2 else k}.{fmt}", k + 1
            used.add(name)
            _write(source, scale, out_dir / name, fmt, sources)
            written[key] = name
        child(el, "mesh_file").text = Path(os.path.relpath(out_dir / written[key], model_path.parent)).as_posix()
        scale_el = child(el, "scale_factors")
        if scale_el is None:
            scale_el = etree.SubElement(el, "scale_factors")
        scale_el.text = "1 1 1"
    return model_from_tree(tree, model_path)

