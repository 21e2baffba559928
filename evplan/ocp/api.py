"""The planner's public entry points: one per job, the same answer the CLI gives.

* :func:`optimize`: the least-SOC drive of a cycle (same-schedule, same-stops), a route
  (speed limits, stops, grade), a route with traffic lights (window search) or a logged
  trip (its stops, dwells and grade; compared with the logged drive);
* :func:`pareto` (:mod:`evplan.ocp.pareto`) and :func:`replan` (:mod:`evplan.ocp.replan`).

Inputs may be given as objects or as names and paths (the loaders' one rule,
:func:`evplan.io.is_path`); every argument is checked before anything is built, with an
:class:`~evplan.errors.InputError` that names the argument.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from evplan.cycles import DriveCycle, load_cycle
from evplan.errors import InputError
from evplan.model.params import Vehicle, load_vehicle
from evplan.ocp.cycles import CYCLE_MODES, optimize_cycle
from evplan.ocp.lights import (
    DEFAULT_MARGIN_S,
    DEFAULT_MAX_SEQUENCES,
    LightsResult,
    optimize_lights,
)
from evplan.ocp.pareto import ParetoResult
from evplan.ocp.pareto import pareto as _pareto_job
from evplan.ocp.problem import check_solver
from evplan.ocp.replan import Disturbance, ReplanResult
from evplan.ocp.replan import replan as _replan_job
from evplan.ocp.result import DEFAULT_COMFORT, OcpResult
from evplan.ocp.road import optimize_route
from evplan.ocp.trip import Comfort
from evplan.routes import Route, is_log, load_logged_route, load_route
from evplan.validate import number, positive


def as_vehicle(vehicle: Vehicle | str | Path) -> Vehicle:
    """A :class:`Vehicle`, or one loaded by name or path."""
    if isinstance(vehicle, Vehicle):
        return vehicle
    if isinstance(vehicle, str | Path):
        return load_vehicle(vehicle)
    raise InputError(
        f"must be an evplan Vehicle, a packaged name or a TOML path, got {type(vehicle).__name__}",
        source="vehicle",
    )


def as_cycle(cycle: DriveCycle | str | Path) -> DriveCycle:
    """A :class:`DriveCycle`, or one loaded by name or path."""
    if isinstance(cycle, DriveCycle):
        return cycle
    if isinstance(cycle, str | Path):
        return load_cycle(cycle)
    raise InputError(
        f"must be an evplan DriveCycle, a packaged name or a CSV path, got {type(cycle).__name__}",
        source="cycle",
    )


def as_route(route: Route | str | Path, speed_limits: str | Path | None = None) -> Route:
    """A :class:`Route`: given, loaded by name or TOML path, or derived from a logged trip
    (a ``.gpx``/``.csv`` path, with an optional speed-limit table)."""
    if speed_limits is not None and not (isinstance(route, str | Path) and is_log(route)):
        raise InputError(
            "a speed-limit table applies to a route given as a GPX or CSV log",
            source="speed_limits",
        )
    if isinstance(route, Route):
        return route
    if isinstance(route, str | Path):
        if is_log(route):
            return load_logged_route(route, speed_limits=speed_limits)
        return load_route(route)
    raise InputError(
        f"must be an evplan Route, a packaged name, a route TOML path or a GPX/CSV log, got "
        f"{type(route).__name__}",
        source="route",
    )


def check_comfort(comfort: Comfort) -> Comfort:
    """``comfort`` if it is a :class:`Comfort`."""
    if not isinstance(comfort, Comfort):
        raise InputError(
            f"must be an evplan.ocp.Comfort, got {type(comfort).__name__}", source="comfort"
        )
    return comfort


def optimize(
    vehicle: Vehicle | str,
    *,
    cycle: DriveCycle | str | None = None,
    route: Route | str | None = None,
    mode: str | None = None,
    trip_time_s: float | None = None,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "ipopt",
    speed_limit_mps: float | None = None,
    speed_limits: str | Path | None = None,
    margin_s: float = DEFAULT_MARGIN_S,
    max_sequences: int = DEFAULT_MAX_SEQUENCES,
    progress: Callable[[str], None] | None = None,
) -> OcpResult | LightsResult:
    """The speed profile with the smallest SOC drop, for a cycle or a route.

    Parameters
    ----------
    vehicle : Vehicle or str
        The vehicle, or its packaged name or TOML path.
    cycle : DriveCycle or str, optional
        A reference cycle (name or CSV path): modes ``same-schedule`` and ``same-stops``.
    route : Route or str, optional
        A route (name, TOML path, or a GPX/CSV log of a trip). With traffic lights the
        plan passes every light on green (:func:`evplan.ocp.lights.optimize_lights`).
    mode : {"same-schedule", "same-stops"}, optional
        For cycles (default ``same-schedule``: every micro-trip keeps its distance and
        duration; ``same-stops``: stops and dwell times stay, the trip time is at most
        ``trip_time_s``, default the cycle's duration). A route always has free timing.
    trip_time_s : float, optional
        Trip-time limit [s]; needed for routes, except logged ones (default: the logged
        trip's time).
    comfort : Comfort
        Acceleration and jerk bounds, comfort weight.
    solver : {"ipopt"}
        See :func:`evplan.ocp.problem.check_solver`.
    speed_limit_mps : float, optional
        Speed cap for cycle modes (default: the cycle's maximum speed) [m/s].
    speed_limits : str or Path, optional
        A logged route's posted limits (CSV ``start_m, end_m, limit_kmh``).
    margin_s : float
        Routes with lights: pass this far inside every green window [s].
    max_sequences : int
        Routes with lights: window sequences solved exhaustively up to this count.
    progress : callable, optional
        Called with a short line about every second while IPOPT iterates.

    Returns
    -------
    OcpResult or LightsResult
        ``success = False`` with a reason when the problem is infeasible or the solver
        fails; never a silent profile.
    """
    if (cycle is None) == (route is None):
        raise InputError("give exactly one of cycle= or route=", source="cycle")
    vehicle = as_vehicle(vehicle)
    check_comfort(comfort)
    check_solver(solver)
    if trip_time_s is not None:
        trip_time_s = positive(trip_time_s, "trip_time_s", unit="s")
    if speed_limit_mps is not None:
        speed_limit_mps = positive(speed_limit_mps, "speed_limit_mps", unit="m/s")
    if route is not None:
        if mode is not None:
            raise InputError(
                "applies to cycles; a route always has free timing (give trip_time_s)",
                source="mode",
            )
        if speed_limit_mps is not None:
            raise InputError(
                "applies to cycles; a route has its own limits", source="speed_limit_mps"
            )
        route = as_route(route, speed_limits)
        if trip_time_s is None and route.logged is not None:
            trip_time_s = route.logged.duration_s  # the logged trip's time
        if trip_time_s is None:
            raise InputError("a route needs a trip-time limit", source="trip_time_s")
        if route.lights:
            return optimize_lights(
                vehicle,
                route,
                trip_time_s,
                comfort=comfort,
                margin_s=margin_s,
                max_sequences=max_sequences,
                progress=progress,
            )
        return optimize_route(
            vehicle, route, trip_time_s, comfort=comfort, solver=solver, progress=progress
        )
    if speed_limits is not None:
        raise InputError("applies to a route given as a GPX or CSV log", source="speed_limits")
    if mode is not None and mode not in CYCLE_MODES:
        raise InputError(f"must be one of {', '.join(CYCLE_MODES)}, got {mode!r}", source="mode")
    return optimize_cycle(
        vehicle,
        as_cycle(cycle),
        mode or "same-schedule",
        trip_time_s=trip_time_s,
        comfort=comfort,
        solver=solver,
        speed_limit_mps=speed_limit_mps,
        progress=progress,
    )


def pareto(
    vehicle: Vehicle | str,
    cycle: DriveCycle | str,
    trip_times_s=None,
    *,
    points: int = 10,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "ipopt",
    progress: Callable[[str], None] | None = None,
) -> ParetoResult:
    """SOC drop against the trip-time limit on a cycle (same stops); see
    :func:`evplan.ocp.pareto.pareto`. Names and paths are accepted as for :func:`optimize`."""
    vehicle, cycle = as_vehicle(vehicle), as_cycle(cycle)
    check_comfort(comfort)
    check_solver(solver)
    number(points, "points", lo=2, integer=True)
    return _pareto_job(
        vehicle,
        cycle,
        trip_times_s,
        points=points,
        comfort=comfort,
        solver=solver,
        progress=progress,
    )


def replan(
    vehicle: Vehicle | str,
    route: Route | str,
    trip_time_s: float,
    *,
    horizon_s: float = 30.0,
    step_s: float = 1.0,
    disturbances: tuple[Disturbance, ...] | list[Disturbance] = (),
    comfort: Comfort = DEFAULT_COMFORT,
    margin_s: float = DEFAULT_MARGIN_S,
    progress: Callable[[str], None] | None = None,
) -> ReplanResult:
    """Drive a route in closed loop, replanning a moving horizon; see
    :func:`evplan.ocp.replan.replan`. Names and paths are accepted as for :func:`optimize`."""
    return _replan_job(
        as_vehicle(vehicle),
        as_route(route),
        positive(trip_time_s, "trip_time_s", unit="s"),
        horizon_s=horizon_s,
        step_s=step_s,
        disturbances=disturbances,
        comfort=check_comfort(comfort),
        margin_s=margin_s,
        progress=progress,
    )


__all__ = ["as_cycle", "as_route", "as_vehicle", "optimize", "pareto", "replan"]
