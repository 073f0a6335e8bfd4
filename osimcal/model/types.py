"""The kinematic model parsed from an .osim file: immutable records of small numpy arrays.

The records keep what kinematics, scaling and calibration need; everything else stays in the
parsed XML tree (`Model.document`), which a writer edits in place so that muscles, controllers
and anything osimcal does not model survive untouched.

Frame names follow Simbody: for a joint, F is the parent offset frame (fixed on the parent body)
and M the child offset frame (fixed on the child body); the joint moves M relative to F:
``X_G_B = X_G_P @ X_P_F @ X_F_M(q) @ inv(X_B_M)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

__all__ = [
    "Coordinate",
    "TransformAxis",
    "Joint",
    "Mesh",
    "Body",
    "Frame",
    "Marker",
    "Coupler",
    "PointConstraint",
    "Model",
    "GROUND",
    "DEFAULT_RANGE",
    "readonly",
]

GROUND = -1
"""Body index used for the ground (it is not in `Model.bodies`)."""

ROTATIONAL, TRANSLATIONAL, COUPLED = "rotational", "translational", "coupled"


def readonly(values, dtype=float) -> np.ndarray:
    """A read-only copy of `values` as a numpy array."""
    array = np.array(values, dtype=dtype)
    array.setflags(write=False)
    return array


DEFAULT_RANGE = (-10.0, 10.0)
"""A coordinate's range when its element gives none, as in OpenSim 4.6."""


@dataclass(frozen=True)
class Coordinate:
    """A generalised coordinate. Values in radians (rotational) or metres (translational)."""

    name: str
    joint: str
    default_value: float
    range: tuple[float, float]
    clamped: bool
    locked: bool
    motion_type: str  # "rotational" | "translational" | "coupled", as OpenSim decides it
    line: int | None = None


@dataclass(frozen=True, eq=False)
class TransformAxis:
    """One axis of a joint's spatial transform: value = function(q[coordinate]).

    kind: "rotation" (about `axis`, body-fixed, in order) or "translation" (along `axis`,
    expressed in the parent offset frame F). `coordinate` is the index of the driving coordinate
    in `Model.coordinates`, or -1 for an axis with no coordinate (a constant function).
    """

    kind: str
    axis: np.ndarray  # (3,) unit vector
    coordinate: int
    function: object  # osimcal.model.functions.Function


@dataclass(frozen=True, eq=False)
class Joint:
    """A joint as a spatial transform of three rotation and three translation axes.

    Every OpenSim joint type is expressed this way (PinJoint: rotation about Z, ...);
    `type` keeps the XML tag. `ellipsoid_radii` is set only for EllipsoidJoint and
    ScapulothoracicJoint, whose origin follows ``p = radii * (R @ e_z)``. `winging_origin` is set
    only for ScapulothoracicJoint: after those three rotations and that translation, its last
    rotation axis (the scapula's winging) turns about an axis through this point (m, in the
    frame the first three rotations and the translation give). `curve_length` is set only for
    ConstantCurvatureJoint: its origin is the end of a bent segment of this length (m) whose
    direction is the frame's y axis (`osimcal.kinematics.curvature`). See `osimcal.model.joints`.
    """

    name: str
    type: str
    parent: int  # body index, GROUND for the ground
    child: int
    X_P_F: np.ndarray  # (4, 4) parent offset frame in the parent body
    X_B_M: np.ndarray  # (4, 4) child offset frame in the child body
    axes: tuple[TransformAxis, ...]  # 3 rotations then 3 translations (then the winging rotation)
    coordinates: tuple[int, ...]
    parent_frame: str = ""
    child_frame: str = ""
    ellipsoid_radii: np.ndarray | None = None
    winging_origin: np.ndarray | None = None
    curve_length: float | None = None
    line: int | None = None


@dataclass(frozen=True, eq=False)
class Mesh:
    """Geometry attached to a body (directly or on one of its offset frames)."""

    name: str
    mesh_file: str
    scale_factors: np.ndarray  # (3,)
    frame: str  # component path of the frame it is attached to
    X_B_F: np.ndarray  # (4, 4) that frame in the body


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid body: mass (kg), centre of mass (m, body frame), inertia about the COM."""

    name: str
    mass: float
    mass_center: np.ndarray  # (3,)
    inertia: np.ndarray  # (6,) Ixx Iyy Izz Ixy Ixz Iyz, kg m^2
    parent: int  # parent body index or GROUND
    joint: int  # index of the joint whose child this body is
    meshes: tuple[Mesh, ...] = ()
    line: int | None = None


@dataclass(frozen=True, eq=False)
class Frame:
    """A physical frame (ground, body or offset frame) resolved to its base body."""

    path: str
    body: int  # GROUND or body index
    X_B_F: np.ndarray  # (4, 4) pose of the frame in its base body
    scaling: np.ndarray | None = None
    """(3, 3) T: the frame's translation in its base body once the body is scaled by factors s
    (3,) is T @ s, as OpenSim scales each offset frame's own translation, in its parent frame's
    axes (for a chain of offset frames, T = sum over the chain of R_B_parent diag(translation)).
    None: diag of the translation (a frame directly on its body)."""


@dataclass(frozen=True, eq=False)
class Marker:
    """A model marker: `location` in its parent frame, `location_in_body` in the base body."""

    name: str
    frame: str
    body: int
    location: np.ndarray  # (3,) m, in `frame`
    location_in_body: np.ndarray  # (3,) m, in the base body
    fixed: bool
    line: int | None = None


@dataclass(frozen=True, eq=False)
class Coupler:
    """CoordinateCouplerConstraint: q[dependent] = scale_factor * function(q[independent])."""

    name: str
    dependent: int
    independent: int
    function: object
    scale_factor: float = 1.0


@dataclass(frozen=True, eq=False)
class PointConstraint:
    """PointConstraint: a point fixed on body_1 and one fixed on body_2 coincide (locations in
    their base bodies, m)."""

    name: str
    body_1: int
    location_1: np.ndarray
    body_2: int
    location_2: np.ndarray


@dataclass(frozen=True, eq=False, repr=False)  # its own __repr__
class Model:
    """An OpenSim model: kinematic records plus the parsed XML document.

    Bodies are topologically ordered (a body's parent has a smaller index). Coordinates are in
    the order OpenSim lists them (joint-set order, then the joint's coordinate order).
    """

    name: str
    path: Path | None
    version: int
    document: object  # lxml ElementTree, owned by this model: copy before editing
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    coordinates: tuple[Coordinate, ...]
    markers: tuple[Marker, ...]
    couplers: tuple[Coupler, ...] = ()
    frames: dict = field(default_factory=dict)  # path -> Frame
    length_units: str = "meters"
    gravity: np.ndarray | None = None
    point_constraints: tuple[PointConstraint, ...] = ()
    marker_set_file: Path | None = None  # the MarkerSet .xml `load_model` attached, if any

    # --- names -----------------------------------------------------------------------------
    @property
    def body_names(self) -> list[str]:
        return [b.name for b in self.bodies]

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def coordinate_names(self) -> list[str]:
        return [c.name for c in self.coordinates]

    @property
    def marker_names(self) -> list[str]:
        return [m.name for m in self.markers]

    @cached_property
    def independent(self) -> np.ndarray:
        """Indices of the coordinates that no enforced coupler constrains (n_independent,), read-only."""
        dependent = {c.dependent for c in self.couplers}
        out = np.array([i for i in range(len(self.coordinates)) if i not in dependent], dtype=int)
        out.flags.writeable = False
        return out

    @property
    def independent_names(self) -> list[str]:
        return [self.coordinates[i].name for i in self.independent]

    @property
    def n_dof(self) -> int:
        """Degrees of freedom: independent coordinates that are not locked."""
        return int(sum(not self.coordinates[i].locked for i in self.independent))

    def coordinate_index(self, name: str) -> int:
        for i, c in enumerate(self.coordinates):
            if c.name == name:
                return i
        raise KeyError(f"model '{self.name}' has no coordinate '{name}'")

    def body_index(self, name: str) -> int:
        if name == "ground":
            return GROUND
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise KeyError(f"model '{self.name}' has no body '{name}'")

    def marker_index(self, name: str) -> int:
        for i, m in enumerate(self.markers):
            if m.name == name:
                return i
        raise KeyError(f"model '{self.name}' has no marker '{name}'")

    @property
    def default_q(self) -> np.ndarray:
        """Default coordinate values (n_coordinates,), couplers applied."""
        from ..kinematics.forward import apply_couplers

        q = np.array([c.default_value for c in self.coordinates], dtype=float)
        return apply_couplers(self, q[None])[0]

    @property
    def rotational(self) -> np.ndarray:
        """Boolean mask (n_coordinates,): coordinates OpenSim writes in degrees."""
        return np.array([c.motion_type == ROTATIONAL for c in self.coordinates], dtype=bool)

    # --- kinematics (thin wrappers over osimcal.kinematics) ---------------------------------
    @cached_property
    def kinematic_plan(self):
        """Precomputed per-joint evaluation plans (see osimcal.kinematics.forward.build_plan)."""
        from ..kinematics.forward import build_plan

        return build_plan(self)

    def body_transforms(self, q) -> np.ndarray:
        """Body poses in ground, (N, B, 4, 4), for coordinates q (N, n_coordinates)."""
        from ..kinematics.forward import body_transforms

        return body_transforms(self, q)

    def marker_positions(self, q) -> np.ndarray:
        """Marker positions in ground, (N, M, 3), for coordinates q (N, n_coordinates)."""
        from ..kinematics.forward import marker_positions

        return marker_positions(self, q)

    def marker_jacobian(self, q):
        """(positions (N, M, 3), d positions / d q_independent (N, M, 3, n_independent))."""
        from ..kinematics.forward import marker_jacobian

        return marker_jacobian(self, q)

    def write(self, path, *, inputs=()):
        """Write the model's .osim document to `path` (atomically; never over its source file)."""
        from .write import write_model

        return write_model(self, path, inputs=inputs)

    def __repr__(self) -> str:
        return (
            f"<Model '{self.name}': {len(self.bodies)} bodies, {len(self.joints)} joints, "
            f"{len(self.coordinates)} coordinates ({self.n_dof} DoF), {len(self.markers)} markers>"
        )
