"""Calibration: estimate vehicle parameters from reported figures, on the model's Functions.

A consumer of :mod:`evplan.model` (see :mod:`evplan.calibration.fit` for the method).
"""

from evplan.calibration.fit import (
    DEFAULT_PARAMETERS,
    INTEGER_PARAMETERS,
    PLAUSIBLE_RANGES,
    SIGMA,
    TARGET_METRICS,
    CalibrationResult,
    Target,
    available_target_sets,
    calibrate,
    calibrated_vehicle_toml,
    constant_ocv,
    deviation_percent,
    implied_battery_model,
    load_targets,
)

__all__ = [
    "DEFAULT_PARAMETERS",
    "INTEGER_PARAMETERS",
    "PLAUSIBLE_RANGES",
    "SIGMA",
    "TARGET_METRICS",
    "CalibrationResult",
    "Target",
    "available_target_sets",
    "calibrate",
    "calibrated_vehicle_toml",
    "constant_ocv",
    "deviation_percent",
    "implied_battery_model",
    "load_targets",
]
