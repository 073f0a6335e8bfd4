"""Every .mot and .sto of ../shared/data and the corpus reads as OpenSim 4.6's STOFileAdapter
(TimeSeriesTable) reads it: the same columns, times and values; degrees or radians as its Storage
reads them."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from osimcal.mocap.motion import read_motion
from tests.conftest import shared_path

from .files import shared_files

MOTIONS = sorted(shared_files(".mot") + shared_files(".sto"))


@pytest.mark.parametrize("name", MOTIONS)
def test_motion_reads_as_opensim_reads_it(osim, name):
    path = shared_path(name)
    theirs = osim.TimeSeriesTable(str(path))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # nRows / nColumns that disagree with the file: tested in tests/mocap
        ours = read_motion(path)
    assert ours.columns == tuple(theirs.getColumnLabels())
    np.testing.assert_array_equal(ours.times, np.array(theirs.getIndependentColumn()))
    np.testing.assert_array_equal(ours.values, theirs.getMatrix().to_numpy())
    assert ours.in_degrees == osim.Storage(str(path)).isInDegrees()
