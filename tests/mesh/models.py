"""4.x test models with meshes: `tests.builders.two_body_model` plus attached geometry on a
body, on an offset frame of that body and on the ground."""

from __future__ import annotations

from tests.builders import two_body_model


def mesh_xml(name: str, mesh_file: str, scale=(1, 1, 1), visible: bool = True, color=(1, 1, 1)) -> str:
    s = " ".join(repr(float(v)) for v in scale)
    c = " ".join(repr(float(v)) for v in color)
    return (f'<Mesh name="{name}"><socket_frame>..</socket_frame><scale_factors>{s}</scale_factors>'
            f"<Appearance><visible>{'true' if visible else 'false'}</visible><color>{c}</color></Appearance>"
            f"<mesh_file>{mesh_file}</mesh_file></Mesh>")


def mesh_model(b1="", extra="", ground="", b2="") -> str:
    """two_body_model('PinJoint') with these Mesh elements (XML) attached to b1, its offset
    frame 'extra', the ground and b2."""
    text = two_body_model("PinJoint")
    for old, meshes in (('<Body name="b1">', b1), ('<PhysicalOffsetFrame name="extra">', extra), ('<Body name="b2">', b2)):
        assert old in text
        text = text.replace(old, f"{old}<attached_geometry>{meshes}</attached_geometry>", 1)
    return text.replace('<Ground name="ground"/>', f'<Ground name="ground"><attached_geometry>{ground}</attached_geometry></Ground>')
