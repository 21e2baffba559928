"""Eco-driving optimal control: speed profiles with the smallest SOC drop.

By concept: the problem statement (:mod:`~evplan.ocp.trip`), the stage with its named
layout (:mod:`~evplan.ocp.stage`), the one transcription every NLP is built with
(:mod:`~evplan.ocp.transcription`, derivatives assembled by :mod:`~evplan.ocp.blocks`),
the full-trip NLP (:mod:`~evplan.ocp.problem`) and how it is solved
(:mod:`~evplan.ocp.strategy`), the jobs (cycles, routes and their lights, Pareto fronts,
receding-horizon replanning), one result base (:mod:`~evplan.ocp.result`) and the public
entry points (:mod:`~evplan.ocp.api`). See ``docs/ocp_formulation.md``.
"""

from evplan.ocp.api import optimize, pareto, replan
from evplan.ocp.cycles import CYCLE_MODES, optimize_cycle, trip_from_cycle
from evplan.ocp.lights import LightsResult, optimize_lights
from evplan.ocp.pareto import ParetoResult, default_pareto_times, pareto_front, pareto_table
from evplan.ocp.problem import TripNLP
from evplan.ocp.replan import Disturbance, ReplanResult
from evplan.ocp.result import OcpResult, PlanResult
from evplan.ocp.road import optimize_route, trip_from_route
from evplan.ocp.strategy import minimum_time
from evplan.ocp.trip import Comfort, Phase, Trip

__all__ = [
    "CYCLE_MODES",
    "Comfort",
    "Disturbance",
    "LightsResult",
    "OcpResult",
    "ParetoResult",
    "Phase",
    "PlanResult",
    "ReplanResult",
    "Trip",
    "TripNLP",
    "default_pareto_times",
    "minimum_time",
    "optimize",
    "optimize_cycle",
    "optimize_lights",
    "optimize_route",
    "pareto",
    "pareto_front",
    "pareto_table",
    "replan",
    "trip_from_cycle",
    "trip_from_route",
]
