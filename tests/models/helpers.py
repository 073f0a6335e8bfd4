"""Paths of the shipped models and sample data, and small readers the model tests share."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import trimesh

REPO = Path(__file__).resolve().parents[2]
MODELS = REPO / "models"
OSIM = MODELS / "osim"
SAMPLE = MODELS / "sample"
GEOMETRY = OSIM / "Geometry"
SHIPPED = ["wholebody.osim", "wholebody_legs.osim", "wholebody_trunk.osim", "wholebody_arms.osim"]
VARIANTS = ["wholebody_sc.osim"]  # generated from the tables, not assembled from the parts
SHIPPED_PATHS = [OSIM / name for name in SHIPPED + VARIANTS] + [SAMPLE / "truth_subject.osim"]


def documented_counts() -> dict:
    """file -> (bodies, joints, coordinates, markers) from the counts table of models/osim/README.md."""
    rows = {}
    for line in (OSIM / "README.md").read_text().splitlines():
        m = re.match(r"\|\s*`?([\w.]+\.osim)`?\s*\|\s*(\d+)\s*\|\s*(\d+)\s*\|\s*(\d+)\s*\|\s*(\d+)\s*\|", line)
        if m:
            rows[m.group(1)] = tuple(int(v) for v in m.groups()[1:])
    return rows


def mesh_points(model, q) -> list[tuple[str, np.ndarray]]:
    """(body name, mesh vertices in ground (V, 3)) for every mesh of the model at coordinates q (n,)."""
    transforms = model.body_transforms(np.asarray(q, float)[None])[0]
    out = []
    for i, body in enumerate(model.bodies):
        for mesh in body.meshes:
            vertices = trimesh.load(GEOMETRY / mesh.mesh_file).vertices * mesh.scale_factors
            X = transforms[i] @ mesh.X_B_F
            out.append((body.name, vertices @ X[:3, :3].T + X[:3, 3]))
    return out


def read_mot(path: Path) -> tuple[list[str], np.ndarray]:
    """(column names without time, values (N, n)) of a .mot file."""
    text = path.read_text().split("endheader\n", 1)[1].strip().splitlines()
    names = text[0].split("\t")
    return names[1:], np.array([row.split("\t") for row in text[1:]], dtype=float)[:, 1:]
