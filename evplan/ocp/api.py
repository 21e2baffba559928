"""The planner's public entry points: one per job, the same answer the CLI gives.

* :func:`optimize`: the least-SOC drive of a cycle (same-schedule, same-stops), a route
  (speed limits, stops, grade), a route with traffic lights (window search) or a logged
  trip (its stops, dwells and grade; compared with the logged drive);
* :func:`pareto` (:mod:`evplan.ocp.pareto`) and :func:`replan` (:mod:`evplan.ocp.replan`),
  which take names and paths the same way.

Inputs may be given as objects or as names and paths (the loaders' one rule,
:func:`evplan.io.is_path`); every argument is checked before anything is built, with an
:class:`~evplan.errors.InputError` that names the argument.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from evplan.cycles import DriveCycle
from evplan.errors import InputError
from evplan.model.params import Vehicle
from evplan.model.simulate import weather
from evplan.ocp.cycles import CYCLE_MODES, optimize_cycle
from evplan.ocp.inputs import as_cycle, as_route, as_vehicle, check_comfort
from evplan.ocp.lights import (
    DEFAULT_MARGIN_S,
    DEFAULT_MAX_SEQUENCES,
    LightsResult,
    optimize_lights,
)
from evplan.ocp.pareto import pareto
from evplan.ocp.problem import check_solver
from evplan.ocp.replan import replan
from evplan.ocp.result import DEFAULT_COMFORT, OcpResult
from evplan.ocp.road import optimize_route
from evplan.ocp.trip import Comfort, check_trip_time
from evplan.routes import Route
from evplan.validate import positive


def optimize(
    vehicle: Vehicle | str,
    *,
    cycle: DriveCycle | str | None = None,
    route: Route | str | None = None,
    mode: str | None = None,
    trip_time_s: float | None = None,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "auto",
    speed_limit_mps: float | None = None,
    speed_limits: str | Path | None = None,
    margin_s: float = DEFAULT_MARGIN_S,
    max_sequences: int = DEFAULT_MAX_SEQUENCES,
    window_search: str = "bound",
    progress: Callable[[str], None] | None = None,
    ambient_temp_c: float | None = None,
    cabin_start_c: float | None = None,
    pack_start_c: float | None = None,
    precondition_min: float | None = None,
    precondition_kw: float | None = None,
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
    solver : {"auto", "ipopt", "fatrop"}
        See :func:`evplan.ocp.problem.check_solver` (``"auto"``, the default: IPOPT for
        these whole-trip NLPs).
    speed_limit_mps : float, optional
        Speed cap for cycle modes (default: the cycle's maximum speed) [m/s].
    speed_limits : str or Path, optional
        A logged route's posted limits (CSV ``start_m, end_m, limit_kmh``).
    margin_s : float
        Routes with lights: pass this far inside every green window [s].
    max_sequences : int
        Routes with lights, ``window_search="nearest"`` (or after the bound search's
        cap): window sequences solved exhaustively up to this count, else the nearest.
    window_search : {"bound", "nearest"}
        Routes with lights: how the green windows are chosen (see
        :func:`evplan.ocp.lights.optimize_lights`).
    progress : callable, optional
        Called with a short line about every second while IPOPT iterates.
    ambient_temp_c, cabin_start_c, pack_start_c : float, optional
        A thermal vehicle: the ambient and the start temperatures [°C] (see
        :func:`evplan.model.simulate.weather`). With ``comfort.cabin_band_k`` the plan
        chooses the heating too.
    precondition_min, precondition_kw : float, optional
        Preconditioning from the grid before departure (see
        :func:`evplan.model.simulate.weather`): the plan starts where it leaves cabin and
        pack; its grid energy is reported apart from the battery's.

    Returns
    -------
    OcpResult or LightsResult
        ``success = False`` with a reason when the problem is infeasible or the solver
        fails; never a silent profile.
    """
    if (cycle is None) == (route is None):
        raise InputError("give exactly one of cycle= or route=", source="cycle")
    vehicle, _ = weather(
        as_vehicle(vehicle),
        ambient_temp_c,
        cabin_start_c,
        pack_start_c,
        precondition_min,
        precondition_kw,
    )
    check_comfort(comfort)
    if comfort.cabin_band_k is not None and not vehicle.thermal:
        raise InputError(
            f"{vehicle.name} has no thermal model: planning the heating needs [cabin], [hvac] "
            "and [battery_thermal] (e.g. fastsim_chevrolet_bolt_ev_2020_thermal)",
            source="cabin_band_k",
        )
    check_solver(solver)
    if trip_time_s is not None:
        trip_time_s = check_trip_time(trip_time_s)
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
                window_search=window_search,
                progress=progress,
                solver=solver,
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


__all__ = ["optimize", "pareto", "replan"]
