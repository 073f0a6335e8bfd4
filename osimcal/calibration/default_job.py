"""The default job: the shipped whole-body model calibrated on the shipped synthetic throws.

`osimcal calibrate` with no arguments runs it (the README's first command). The sample's truth
(`models/sample/truth.json`) is known, so the run can print its lengths against the truth.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ConfigError, did_you_mean
from .calibrate import CalibrationOptions
from .setup import CalibrationSetup

__all__ = ["models_folder", "free_axes", "declared_ties", "default_setup", "truth_lengths", "OUTPUT"]

OUTPUT = Path("osimcal_output") / "sample_calibration"


def models_folder() -> Path:
    """The shipped models and sample data: the copy an installed package carries
    (``osimcal/shipped``, see setup.py), else the source tree's `models/` (a clone, or an
    editable install)."""
    package = Path(__file__).resolve().parents[1]
    for candidate in (package / "shipped", package.parent / "models"):
        if (candidate / "osim" / "wholebody.osim").is_file() and (candidate / "sample" / "truth.json").is_file():
            return candidate
    raise ConfigError(f"the shipped models and sample data were not found (looked in {package / 'shipped'} and "
                      f"{package.parent / 'models'}): reinstall osimcal ('pip install .' from a clone of the repository)")


def free_axes(model_file, marker_names=None) -> dict | None:
    """The uncertain markers and their free axes declared beside a model, as
    ``<model stem>_free_axes.json`` ({marker: ["x", "z"] or "xz", ...}), each marker checked
    against `marker_names` when given; None when there is no such file. ConfigError naming the
    file and the entry otherwise."""
    path = Path(model_file).with_name(Path(model_file).stem + "_free_axes.json")
    if not path.exists():
        return None
    try:
        table = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read the free-axes table: {exc}") from None
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: expected an object {{marker: free axes such as [\"x\", \"z\"] or \"xz\"}}")
    out = {}
    for name, axes in table.items():
        if marker_names is not None and name not in marker_names:
            raise ConfigError(f"{path}: entry '{name}': no marker of that name in the model{did_you_mean(name, marker_names)}")
        letters = "".join(axes) if isinstance(axes, (str, list)) and all(isinstance(a, str) for a in axes) else None
        if letters is None or set(letters) - set("xyz"):
            raise ConfigError(f"{path}: entry '{name}': free axes must be letters of 'xyz' "
                              f"(\"xz\" or [\"x\", \"z\"]), got {json.dumps(axes)}")
        if letters:
            out[name] = letters
    return out


def declared_ties(model_file, body_names=None) -> tuple:
    """The bodies a model declares tied to their parent's factor, as ``<model stem>_tied.json``
    (a list of body names, checked against `body_names` when given); () when there is no such file."""
    path = Path(model_file).with_name(Path(model_file).stem + "_tied.json")
    if not path.exists():
        return ()
    try:
        names = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read the tied bodies: {exc}") from None
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"{path}: expected a list of body names")
    unknown = sorted(set(names) - set(body_names)) if body_names is not None else []
    if unknown:
        raise ConfigError(f"{path}: no body named {', '.join(unknown)} in the model")
    return tuple(names)


def default_setup() -> CalibrationSetup:
    """Calibrate models/osim/wholebody.osim on models/sample/throw1..4.c3d (Z-up lab, 5 Hz)."""
    models = models_folder()
    model = models / "osim" / "wholebody.osim"
    truth = json.loads((models / "sample" / "truth.json").read_text())
    trials = tuple(sorted((models / "sample").glob("throw*.c3d")))
    return CalibrationSetup(
        model_file=model,
        trial_files=trials,
        height=float(truth["subject"]["height_m"]),
        mass=float(truth["subject"]["mass_kg"]),
        lab_axes="zup",
        filter_cutoff=5.0,
        results_directory=OUTPUT,
        options=CalibrationOptions(uncertain=free_axes(model), bootstrap=20),
    )


def truth_lengths(model) -> dict:
    """The sample subject's true segment lengths, keyed as `segment_lengths` keys them."""
    truth = json.loads((models_folder() / "sample" / "truth.json").read_text())
    child_of = {j.name: model.bodies[j.child].name for j in model.joints}
    return {f"{e['segment']}->{child_of[e['distal_joint']]}": float(e["length_m"]) for e in truth["segment_lengths"]
            if e["distal_joint"] in child_of}
