"""The MAP problem's noise model: IK task weights are relative precisions, applied once."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from osimcal.calibration.noise import noise_array
from osimcal.calibration.stage1 import _mask


def test_a_weighted_markers_precision_is_its_weight_over_its_groups_variance():
    """A marker of weight w in a group of SD s (per unit weight) has SD s / sqrt(w): its residual
    scale squared is w / s^2 (it was w^2 / s^2 when the SDs were divided by sqrt(w) before the
    scale multiplied by it), and a frame that counts as omega of an observation scales it by omega."""
    s = 0.002
    groups = np.zeros((2, 3), dtype=int)
    problem = SimpleNamespace(targets=np.zeros((2, 3, 3)), weights=np.array([1.0, 10.0, 0.0]),
                              frame_weights=np.array([1.0, 0.5]), noise_sd=noise_array({0: s}, groups))
    present, sw = _mask(problem)
    expected = np.array([[1.0, 10.0, 0.0], [0.5, 5.0, 0.0]]) / s**2
    assert np.allclose(sw**2, expected, rtol=1e-12)
    assert present.tolist() == [[True, True, False]] * 2
