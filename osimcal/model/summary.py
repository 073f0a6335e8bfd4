"""A model's contents as plain data (for `osimcal info --json`) and as readable text."""

from __future__ import annotations

import numpy as np

from .types import GROUND, Model

__all__ = ["model_summary", "format_summary"]


def model_summary(model: Model) -> dict:
    """Bodies, joints, coordinates, markers, DoF and the body tree of a model, as plain data."""
    dependent = {c.dependent: c for c in model.couplers}
    parent_name = lambda i: "ground" if i == GROUND else model.bodies[i].name  # noqa: E731
    return {
        "name": model.name,
        "file": str(model.path) if model.path else None,
        "format_version": model.version,
        "dof": model.n_dof,
        "bodies": [
            {"name": b.name, "parent": parent_name(b.parent), "joint": model.joints[b.joint].name, "mass_kg": b.mass,
             "meshes": [m.mesh_file for m in b.meshes]}
            for b in model.bodies
        ],
        "joints": [
            {"name": j.name, "type": j.type, "parent": parent_name(j.parent), "child": parent_name(j.child),
             "coordinates": [model.coordinates[i].name for i in j.coordinates]}
            for j in model.joints
        ],
        "coordinates": [
            {"name": c.name, "joint": c.joint, "motion_type": c.motion_type, "default": c.default_value,
             "range": list(c.range), "clamped": c.clamped, "locked": c.locked,
             "independent": i not in dependent,
             "coupled_to": model.coordinates[dependent[i].independent].name if i in dependent else None}
            for i, c in enumerate(model.coordinates)
        ],
        "markers": [
            {"name": m.name, "frame": m.frame, "body": parent_name(m.body), "location": [float(v) for v in m.location], "fixed": m.fixed}
            for m in model.markers
        ],
    }


def _tree_lines(summary: dict) -> list[str]:
    children: dict[str, list[dict]] = {}
    for b in summary["bodies"]:
        children.setdefault(b["parent"], []).append(b)
    joints = {j["name"]: j for j in summary["joints"]}
    lines: list[str] = ["ground"]

    def walk(name: str, prefix: str) -> None:
        kids = children.get(name, [])
        for k, b in enumerate(kids):
            last = k == len(kids) - 1
            j = joints[b["joint"]]
            coords = ", ".join(j["coordinates"]) or "fixed"
            lines.append(f"{prefix}{'`-- ' if last else '|-- '}{b['name']}  [{j['name']}: {j['type']}; {coords}]")
            walk(b["name"], prefix + ("    " if last else "|   "))

    walk("ground", "")
    return lines


def format_summary(summary: dict) -> str:
    """Human-readable text of `model_summary`: counts, the body tree, coordinates, markers."""
    n_ind = sum(c["independent"] for c in summary["coordinates"])
    out = [
        f"model {summary['name']!r} ({summary['file']}, format {summary['format_version']})",
        f"  {len(summary['bodies'])} bodies, {len(summary['joints'])} joints, "
        f"{len(summary['coordinates'])} coordinates ({n_ind} independent, {summary['dof']} DoF unlocked), "
        f"{len(summary['markers'])} markers",
        "",
        "body tree:",
        *("  " + line for line in _tree_lines(summary)),
        "",
        "coordinates:",
    ]
    for c in summary["coordinates"]:
        lo, hi = c["range"]
        if c["motion_type"] == "rotational":
            rng = f"[{np.degrees(lo):8.2f}, {np.degrees(hi):8.2f}] deg"
        else:
            rng = f"[{lo:8.4f}, {hi:8.4f}] {'m' if c['motion_type'] == 'translational' else ''}"
        flags = [f for f, on in (("clamped", c["clamped"]), ("locked", c["locked"])) if on]
        if not c["independent"]:
            flags.append(f"coupled to {c['coupled_to']}")
        out.append(f"  {c['name']:<24} {c['joint']:<16} {c['motion_type']:<13} {rng}  {' '.join(flags)}")
    out += ["", "markers:"]
    for m in summary["markers"]:
        x, y, z = m["location"]
        out.append(f"  {m['name']:<20} on {m['body']:<14} ({x: .4f}, {y: .4f}, {z: .4f}) m{'' if m['fixed'] else '  (free)'}")
    return "\n".join(out)
