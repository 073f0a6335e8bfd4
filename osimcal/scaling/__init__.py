"""osimcal.scaling: scale an OpenSim model to a subject exactly as OpenSim 4.6's ScaleTool does.

- `scale_model(model, factors, mass=, preserve_mass_distribution=)`: per-body (sx, sy, sz);
- `uniform_scale(model, height, mass=)`: one factor from the subject's height;
- `read_scale_setup(path)` / `run_scale_setup(setup, output_dir=)`: OpenSim ScaleTool setups
  (measurement factors, manual scales, marker placement on a static trial, output files).

Every function returns a new `Model`; the input model is never modified.
"""

from .placement import PlacementResult, place_markers
from .rules import scale_model
from .setup import ScaleSetup, read_scale_setup
from .tool import ScaleRun, run_scale_setup
from .uniform import model_height, uniform_scale

__all__ = ["scale_model", "uniform_scale", "model_height", "read_scale_setup", "run_scale_setup", "place_markers",
           "ScaleSetup", "ScaleRun", "PlacementResult"]
