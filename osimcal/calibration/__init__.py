"""Calibration of segment lengths and marker placements (Muller et al., ISBS 2015)."""

from .calibrate import CalibrationOptions, CalibrationResult, calibrate_trials
from .output import write_calibration
from .run import calibrate, run_setup
from .setup import CalibrationSetup, read_setup, template, write_setup

__all__ = ["calibrate", "calibrate_trials", "CalibrationOptions", "CalibrationResult", "write_calibration", "run_setup",
           "CalibrationSetup", "read_setup", "write_setup", "template"]
