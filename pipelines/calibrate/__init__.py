"""Calibrators: the paper's sequential campaign and a joint surrogate-based fit.

Public API
----------
calibrate_sequential, calibrate_joint, CalibrationResult, ParamEstimate,
write_calibration_json
"""
from .joint import calibrate_joint
from .result import CalibrationResult, ParamEstimate, write_calibration_json
from .sequential import calibrate_sequential

__all__ = ["calibrate_sequential", "calibrate_joint", "CalibrationResult", "ParamEstimate",
           "write_calibration_json"]
