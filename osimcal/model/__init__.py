"""The .osim document and the kinematic model parsed from it."""

from .parse import load_model
from .types import GROUND, Body, Coordinate, Coupler, Joint, Marker, Mesh, Model, TransformAxis

__all__ = ["load_model", "Model", "Body", "Joint", "Coordinate", "Marker", "Mesh", "Coupler", "TransformAxis", "GROUND"]
