"""Eco-driving optimal control: speed profiles with the smallest SOC drop.

The NLPs call the same CasADi model Functions as :func:`evplan.simulate`, on the same
discretisation; see ``docs/ocp_formulation.md``.
"""

from evplan.ocp.eco import (
    MODES,
    OcpResult,
    default_pareto_times,
    minimum_time,
    optimize,
    pareto,
    pareto_table,
    trip_from_cycle,
)
from evplan.ocp.lights import LightsResult, optimize_lights
from evplan.ocp.problem import Comfort, Phase, Trip, TripNLP

__all__ = [
    "MODES",
    "Comfort",
    "LightsResult",
    "OcpResult",
    "Phase",
    "Trip",
    "TripNLP",
    "default_pareto_times",
    "minimum_time",
    "optimize",
    "optimize_lights",
    "pareto",
    "pareto_table",
    "trip_from_cycle",
]
