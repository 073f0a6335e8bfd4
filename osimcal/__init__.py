"""osimcal: fit a generic OpenSim musculoskeletal model to one subject.

Conventions used throughout
---------------------------
- The first axis of every time-varying array is the frame: coordinates (N, n_coordinates),
  marker positions (N, M, 3), body poses (N, B, 4, 4).
- SI units inside: metres and radians. Degrees appear only in files OpenSim wants in degrees.
- Transforms are named X_A_B: the pose of frame B expressed in frame A, so that adjacent frames
  cancel: X_G_C = X_G_B @ X_B_C, and p_G = X_G_B @ p_B.

The public API (imported on first use, so that ``import osimcal`` stays fast):
`load_model`, `write_model`, `read_markers`, `inverse_kinematics`, `write_ik` (its .mot and
marker-error .sto, as the CLI's `ik` writes them), `scale` (per-body factors), `uniform_scale`,
`run_scale_setup`, `calibrate`, `write_calibration`.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "load_model": ("osimcal.model", "load_model"),
    "write_model": ("osimcal.model.write", "write_model"),
    "read_markers": ("osimcal.mocap", "read_markers"),
    "inverse_kinematics": ("osimcal.ik", "inverse_kinematics"),
    "write_ik": ("osimcal.ik", "write_ik_outputs"),
    "scale": ("osimcal.scaling", "scale_model"),
    "uniform_scale": ("osimcal.scaling", "uniform_scale"),
    "run_scale_setup": ("osimcal.scaling", "run_scale_setup"),
    "calibrate": ("osimcal.calibration", "calibrate"),
    "write_calibration": ("osimcal.calibration", "write_calibration"),
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name):
    if name in _EXPORTS:
        module, attribute = _EXPORTS[name]
        return getattr(importlib.import_module(module), attribute)
    raise AttributeError(f"module 'osimcal' has no attribute '{name}'")


def __dir__():
    return sorted(__all__)
