"""evplan: battery-electric vehicle energy simulation and eco-driving planning.

The public contract, one entry point per job::

    import evplan
    vehicle = evplan.load_vehicle("nissan_leaf_30kwh")
    cycle = evplan.load_cycle("udds")
    result = evplan.simulate(vehicle, cycle)          # time series, summary, energy audit
    evplan.estimate_range(vehicle, cycle)             # km until empty
    evplan.optimize(vehicle, cycle=cycle)             # eco-driving (cycles, routes, lights, logs)
    evplan.pareto(vehicle, cycle)                     # SOC drop against trip time
    evplan.replan(vehicle, "three_lights", 300)       # receding horizon in closed loop
    evplan.sweep("study.toml", "out")                 # studies on Dask

Names are loaded on first use, so ``import evplan`` (and ``evplan --version``) stays fast.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_EXPORTS = {
    "BatteryPowerError": "evplan.errors",
    "EvplanError": "evplan.errors",
    "InputError": "evplan.errors",
    "InfeasibleError": "evplan.errors",
    "DriveCycle": "evplan.cycles",
    "load_cycle": "evplan.cycles",
    "SimulationResult": "evplan.model",
    "Vehicle": "evplan.model",
    "load_vehicle": "evplan.model",
    "simulate": "evplan.model",
    "simulate_batch": "evplan.model",
    "estimate_range": "evplan.model.range",
    "Route": "evplan.routes",
    "load_route": "evplan.routes",
    "Comfort": "evplan.ocp",
    "optimize": "evplan.ocp",
    "pareto": "evplan.ocp",
    "replan": "evplan.ocp",
    "plan_trip": "evplan.ocp.charging",
    "sweep": "evplan.studies.sweep",
}

__all__ = [
    "BatteryPowerError",
    "Comfort",
    "DriveCycle",
    "EvplanError",
    "InfeasibleError",
    "InputError",
    "Route",
    "SimulationResult",
    "Vehicle",
    "__version__",
    "estimate_range",
    "load_cycle",
    "load_route",
    "load_vehicle",
    "optimize",
    "pareto",
    "plan_trip",
    "replan",
    "simulate",
    "simulate_batch",
    "sweep",
]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'evplan' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, imported eagerly
    from evplan.cycles import DriveCycle, load_cycle
    from evplan.errors import BatteryPowerError, EvplanError, InfeasibleError, InputError
    from evplan.model import SimulationResult, Vehicle, load_vehicle, simulate, simulate_batch
    from evplan.model.range import estimate_range
    from evplan.ocp import Comfort, optimize, pareto, replan
    from evplan.ocp.charging import plan_trip
    from evplan.routes import Route, load_route
    from evplan.studies.sweep import sweep
