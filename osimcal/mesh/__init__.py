"""osimcal.mesh: model geometry.

- `vtp`: our own VTK XML PolyData reader and writer (ascii / binary / appended, zlib, both byte
  orders), `read_vtp` -> trimesh.Trimesh.
- `lookup`: find a model's mesh files as OpenSim does (model folder, its Geometry/, then the
  caller's search paths) and load .vtp/.stl/.obj/.ply.
- `bake`: write meshes scaled by their scale_factors and a model that points at them.
- `gltf`: the model posed (or animated over a motion) as a glTF scene with its markers.
"""

from __future__ import annotations

from .bake import bake_meshes
from .gltf import motion_animation, nearest_frame, posed_scene, write_glb
from .lookup import MeshNotFoundError, find_mesh, find_model_meshes, load_mesh
from .vtp import MeshFormatError, read_vtp, read_vtp_arrays, write_vtp

__all__ = [
    "MeshFormatError",
    "MeshNotFoundError",
    "read_vtp",
    "read_vtp_arrays",
    "write_vtp",
    "find_mesh",
    "find_model_meshes",
    "load_mesh",
    "bake_meshes",
    "posed_scene",
    "motion_animation",
    "nearest_frame",
    "write_glb",
]
