"""osimcal: fit a generic OpenSim musculoskeletal model to one subject.

Conventions used throughout
---------------------------
- The first axis of every time-varying array is the frame: coordinates (N, n_coordinates),
  marker positions (N, M, 3), body poses (N, B, 4, 4).
- SI units inside: metres and radians. Degrees appear only in files OpenSim wants in degrees.
- Transforms are named X_A_B: the pose of frame B expressed in frame A, so that adjacent frames
  cancel: X_G_C = X_G_B @ X_B_C, and p_G = X_G_B @ p_B.
"""

__version__ = "0.1.0"

from .model import load_model  # noqa: E402

__all__ = ["load_model", "__version__"]
