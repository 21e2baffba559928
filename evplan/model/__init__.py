"""The vehicle model: parameters, the symbolic CasADi equations and the simulator."""

from evplan.model.equations import ModelFunctions, model_functions
from evplan.model.params import (
    PARAMETER_NAMES,
    Auxiliaries,
    Battery,
    Body,
    Driveline,
    Environment,
    Motor,
    Vehicle,
    available_vehicles,
    load_vehicle,
    vehicle_from_dict,
    vehicle_from_toml,
    vehicle_to_toml,
)
from evplan.model.simulate import SimulationResult, simulate, simulate_batch

__all__ = [
    "PARAMETER_NAMES",
    "Auxiliaries",
    "Battery",
    "Body",
    "Driveline",
    "Environment",
    "ModelFunctions",
    "Motor",
    "SimulationResult",
    "Vehicle",
    "available_vehicles",
    "load_vehicle",
    "model_functions",
    "simulate",
    "simulate_batch",
    "vehicle_from_dict",
    "vehicle_from_toml",
    "vehicle_to_toml",
]
