"""Fixtures of the model tests: the shipped whole-body model, parsed once."""

from __future__ import annotations

import pytest

from osimcal.model import load_model
from tests.models.helpers import OSIM


@pytest.fixture(scope="session")
def whole():
    """models/osim/wholebody.osim read by osimcal."""
    return load_model(OSIM / "wholebody.osim")
