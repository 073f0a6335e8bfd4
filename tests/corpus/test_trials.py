"""Every .trc of ../shared/data and the corpus reads as OpenSim 4.6's TRCFileAdapter reads it:
the same names, frames and values (to 1e-9 m), a marker missing where OpenSim has a NaN."""

from __future__ import annotations

import pytest

from tests.conftest import shared_path
from tests.mocap.helpers import assert_reads_as_opensim

from .files import shared_files


@pytest.mark.parametrize("name", shared_files(".trc"))
def test_trial_reads_as_opensim_reads_it(osim, name):
    assert_reads_as_opensim(osim, shared_path(name), must_read=True)


def _vertical_messages(path, rotate):
    import warnings

    from osimcal.errors import MocapFormatError
    from osimcal.mocap import read_markers
    from osimcal.mocap.trajectories import check_vertical

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            trial = read_markers(path, rotate=rotate)
        except MocapFormatError:  # analog-only or rotation-only c3d files: no markers
            return None
        return check_vertical(trial, 1.75)


@pytest.mark.parametrize("rotate", [None, "zup"])
@pytest.mark.parametrize("name", shared_files(".trc") + shared_files(".c3d"))
def test_the_up_axis_advice_is_right(name, rotate):
    """Whatever the rotation given, the one the up-axis warning advises (or dropping it) makes the
    warning go, and the rotation given is never the advice (qa21 1, 8)."""
    import re

    messages = _vertical_messages(shared_path(name), rotate)
    advice = [m for m in messages or () if "looks vertical" in m]
    if not advice:
        return
    assert "rotate='" not in advice[0] and f"use --rotate {rotate}" not in advice[0]
    if advice[0].endswith("drop it"):
        assert _vertical_messages(shared_path(name), None) == []
    else:
        assert _vertical_messages(shared_path(name), re.search(r"use --rotate (\S+)$", advice[0]).group(1)) == []
