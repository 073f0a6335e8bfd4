"""What a calibration optimises: segment length factors (with ties) and marker displacements.

Factor groups: every segment whose factor moves a tracked marker gets one, unless it is tied:
segments without tracked markers of their own follow their parent (option), mirrored left /
right segments share one (option), and segments the data cannot determine are tied to their
parent (with a warning). Displacements: the uncertain markers' free local axes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, did_you_mean
from ..model.types import GROUND

__all__ = ["Parameters", "build_parameters", "mirror_name", "AXES"]

AXES = "xyz"


def mirror_name(name: str) -> str | None:
    """The left/right counterpart of a body name (femur_r <-> femur_l, r_humerus <-> l_humerus,
    LeftThigh <-> RightThigh)."""
    for pattern, repl in ((r"_r$", "_l"), (r"_l$", "_r"), (r"^r_", "l_"), (r"^l_", "r_"), (r"_R$", "_L"), (r"_L$", "_R"),
                          (r"Left", "Right"), (r"Right", "Left"), (r"left", "right"), (r"right", "left"), (r"^R", "L"), (r"^L", "R")):
        if re.search(pattern, name):
            return re.sub(pattern, repl, name)
    return None


@dataclass(frozen=True)
class Parameters:
    """Parameter layout.

    groups : per factor group, the body indices it scales.
    follows : (B,) for each body the factor group driving it, or -1 (factor fixed at 1).
    displacements : (D, 2) (marker index, axis 0..2) of each displacement parameter.
    per_axis : one factor per group and body axis (x, y, z) instead of one per group.
    """

    groups: tuple
    follows: np.ndarray
    displacements: np.ndarray
    body_names: tuple
    marker_names: tuple
    per_axis: bool = False

    @property
    def n_factors(self) -> int:
        return len(self.groups) * (3 if self.per_axis else 1)

    @property
    def n(self) -> int:
        return self.n_factors + len(self.displacements)

    def group_names(self) -> list[str]:
        return ["+".join(self.body_names[b] for b in g) for g in self.groups]

    def factor_names(self) -> list[str]:
        names = self.group_names()
        return [f"{n}.{a}" for n in names for a in AXES] if self.per_axis else names

    def displacement_names(self) -> list[str]:
        return [f"{self.marker_names[m]}.{AXES[a]}" for m, a in self.displacements]

    def tie_matrix(self) -> np.ndarray:
        """T (3B, n_factors): the factor of body b on axis a is row 3b + a of T @ kappa (a row
        of zeros: no parameter drives it, it keeps the base factor)."""
        T = np.zeros((3 * len(self.body_names), self.n_factors))
        for b, g in enumerate(self.follows):
            if g >= 0:
                for a in range(3):
                    T[3 * b + a, 3 * g + a if self.per_axis else g] = 1.0
        return T

    def split(self, theta):
        """(kappa (n_factors,), d (M, 3)) from a parameter vector."""
        kappa = np.asarray(theta[: self.n_factors], dtype=float)
        d = np.zeros((len(self.marker_names), 3))
        if len(self.displacements):
            d[self.displacements[:, 0], self.displacements[:, 1]] = theta[self.n_factors :]
        return kappa, d


def _moves_markers(model, tracked_bodies: set) -> set:
    """Bodies whose factor moves a tracked marker: those with tracked markers, and ancestors of
    those (through their child joints' offsets)."""
    moving = set()
    for b in tracked_bodies:
        while b != GROUND:
            moving.add(b)
            b = model.bodies[b].parent
    return moving


def build_parameters(model, tracked: list[int], *, uncertain=None, follow_parent=True, symmetric=False,
                     tied=(), per_axis: bool = False) -> Parameters:
    """Parameter layout for a model and its tracked markers (indices into model.markers).

    uncertain : {marker name: axes string such as "xz"}; None means every tracked marker whose
        ``fixed`` is false, all three axes.
    tied : body names forced to follow their parent (a tied root body keeps the uniform factor).
    """
    B = len(model.bodies)
    tracked_bodies = {model.markers[m].body for m in tracked} - {GROUND}
    moving = _moves_markers(model, tracked_bodies)
    owner = np.full(B, -1)
    for b in range(B):  # topological order: parents first
        parent = model.bodies[b].parent
        if b not in moving:
            owner[b] = owner[parent] if parent != GROUND else -1
            continue
        needs_own = b in tracked_bodies or not follow_parent
        if model.bodies[b].name in tied:
            owner[b] = owner[parent] if parent != GROUND else -1  # a tied root keeps the uniform factor
        elif not needs_own and parent != GROUND:
            owner[b] = owner[parent] if owner[parent] >= 0 else b
        else:
            owner[b] = b
    if symmetric:
        names = [b.name for b in model.bodies]
        for b in range(B):
            mirror = mirror_name(names[b])
            if mirror in names:
                m = names.index(mirror)
                if owner[b] >= 0 and owner[m] >= 0 and owner[m] != owner[b]:
                    keep, drop = sorted((owner[b], owner[m]))
                    owner[owner == drop] = keep
    roots = sorted({int(o) for o in owner if o >= 0})
    follows = np.array([roots.index(int(o)) if o >= 0 else -1 for o in owner], dtype=int)
    groups = tuple(tuple(int(b) for b in np.flatnonzero(follows == g)) for g in range(len(roots)))
    displacements = []
    names = model.marker_names
    if uncertain is None:
        chosen = {names[m]: AXES for m in tracked if not model.markers[m].fixed}
    else:
        unknown = [n for n in uncertain if n not in names]
        if unknown:
            raise ConfigError("uncertain markers not in the model: " + ", ".join(n + did_you_mean(n, names) for n in unknown))
        chosen = {}
        for name, axes in uncertain.items():
            bad = set(axes) - set(AXES)
            if bad:
                raise ConfigError(f"marker '{name}': free axes must be letters of 'xyz', got '{axes}'")
            chosen[name] = axes
    for m in tracked:
        for a, letter in enumerate(AXES):
            if letter in chosen.get(names[m], ""):
                displacements.append((m, a))
    return Parameters(groups, follows, np.array(displacements, dtype=int).reshape(-1, 2),
                      tuple(model.body_names), tuple(names), per_axis)
