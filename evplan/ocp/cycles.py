"""Eco-driving on a drive cycle: its micro-trips as phases, in two modes.

* ``same-schedule``: every micro-trip keeps its distance and its duration;
* ``same-stops``: the stops and dwell times stay, the trip time (dwell included) is at
  most a limit (default: the cycle's duration).

The baseline is the cycle itself, simulated.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import casadi as ca
import numpy as np

from evplan.cycles import DriveCycle
from evplan.errors import InputError
from evplan.model.params import Vehicle
from evplan.model.simulate import simulate
from evplan.ocp.problem import Solution, TripNLP
from evplan.ocp.result import DEFAULT_COMFORT, OcpResult
from evplan.ocp.strategy import solve_trip
from evplan.ocp.trip import Comfort, Phase, Trip

#: The cycle modes.
CYCLE_MODES = ("same-schedule", "same-stops")


def check_cycle(cycle: DriveCycle) -> None:
    """Refuse a cycle the planner cannot take (it must start and end at rest, no wind)."""
    if not cycle.microtrip_bounds():
        raise InputError(
            f"cycle {cycle.name!r} never moves: there is no drive to optimise", source="cycle"
        )
    if cycle.speed_mps[0] > 1e-9 or cycle.speed_mps[-1] > 1e-9:
        raise InputError(
            f"cycle {cycle.name!r} must start and end at rest for eco-driving", source="cycle"
        )
    if np.any(cycle.wind_speed_mps != 0):
        raise InputError(
            "eco-driving with wind is not supported yet; use a cycle without wind",
            source="cycle",
        )


#: Spacing of the grade spline of a graded cycle in the optimiser [m].
GRADE_GRID_M = 25.0


def trip_from_cycle(
    cycle: DriveCycle,
    mode: str,
    *,
    trip_time_s: float | None = None,
    speed_limit_mps: float | None = None,
) -> tuple[Trip, list[np.ndarray]]:
    """Phases of a cycle (one per micro-trip) and the cycle's speeds as initial guess.

    ``same-schedule`` fixes each micro-trip's duration; ``same-stops`` frees them, with the
    total (dwell included) at most ``trip_time_s`` (default: the cycle's duration).
    """
    check_cycle(cycle)
    if mode not in CYCLE_MODES:
        raise InputError(f"must be 'same-schedule' or 'same-stops', got {mode!r}", source="mode")
    bounds = cycle.microtrip_bounds()
    t, v = cycle.time_s, cycle.speed_mps
    cap = speed_limit_mps or float(v.max())
    grade_fn = None
    if np.any(cycle.grade != 0):
        # grade against distance, one value per position (at rest the distance stands),
        # on a 25-m grid as a cubic B-spline: the optimiser needs a C² road (a linear
        # table of a logged, noisy profile stalls IPOPT)
        d, first = np.unique(cycle.distance_m, return_index=True)
        g = np.asarray(cycle.grade)[first]
        grid = np.linspace(0.0, max(d[-1], 1.0), max(int(d[-1] // GRADE_GRID_M), 4) + 1)
        grade_fn = ca.interpolant("cycle_grade", "bspline", [grid], np.interp(grid, d, g))
    phases, guesses = [], []
    for i, (s, e) in enumerate(bounds):
        nxt = bounds[i + 1][0] if i + 1 < len(bounds) else cycle.n_samples - 1
        seg = v[s : e + 1]
        dist = float(cycle.distance_m[e] - cycle.distance_m[s])
        phases.append(
            Phase(
                distance_m=dist,
                n_intervals=e - s,
                duration_s=float(t[e] - t[s]) if mode == "same-schedule" else None,
                dwell_s=float(t[nxt] - t[e]),
                dwell_intervals=max(nxt - e, 1) if t[nxt] > t[e] else 0,
                start_m=float(cycle.distance_m[s]),
                speed_limit_mps=cap,
                grade=grade_fn if grade_fn is not None else 0.0,
            )
        )
        guesses.append(seg.copy())
    limit = None
    if mode == "same-stops":
        limit = float(trip_time_s if trip_time_s is not None else cycle.duration_s)
    trip = Trip(
        phases=phases,
        name=cycle.name,
        trip_time_limit_s=limit,
        initial_dwell_s=float(t[bounds[0][0]] - t[0]) if bounds else 0.0,
        initial_dwell_intervals=max(bounds[0][0], 1) if bounds else 1,
        position_dependent=grade_fn is not None,
        net_elevation_change_m=float(np.diff(cycle.road_elevation_m()[[0, -1]])[0]),
        max_abs_grade=float(np.max(np.abs(cycle.interval_grade), initial=0.0)),
        posted_limit_mps=cap,
    )
    return trip, guesses


def optimize_cycle(
    vehicle: Vehicle,
    cycle: DriveCycle,
    mode: str = "same-schedule",
    *,
    trip_time_s: float | None = None,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "ipopt",
    speed_limit_mps: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> OcpResult:
    """The least-SOC speed profile on a cycle in one of :data:`CYCLE_MODES` (arguments as
    for :func:`evplan.optimize`, checked there)."""
    changed = trip_time_s is not None and abs(trip_time_s - cycle.duration_s) > 1e-6
    if mode == "same-schedule" and changed:
        raise InputError(
            "same-schedule keeps the cycle's timing; use mode same-stops to change the trip time",
            source="trip_time_s",
        )
    trip, guesses = trip_from_cycle(
        cycle, mode, trip_time_s=trip_time_s, speed_limit_mps=speed_limit_mps
    )
    baseline = simulate(vehicle, cycle)
    grade_fn = trip.phases[0].grade if trip.position_dependent else None
    res, nlp, _ = solve_trip(
        vehicle,
        trip,
        mode=mode,
        comfort=comfort,
        solver=solver,
        guesses=guesses,
        baseline=baseline,
        grade_fn=grade_fn,
        progress=progress,
    )
    if mode == "same-stops" and res.failure == "stalled":
        # IPOPT is sensitive to the start: from the cycle's own trace it sometimes stalls
        # (NEDC), from the same-schedule optimum sometimes (UDDS). Try the other one.
        sched = optimize_cycle(
            vehicle,
            cycle,
            "same-schedule",
            comfort=comfort,
            solver=solver,
            speed_limit_mps=speed_limit_mps,
        )
        if sched.success:
            prof = sched.as_cycle()  # on the cycle's own time grid
            starts = [b[0] for b in cycle.microtrip_bounds()]
            seeds = [
                prof.speed_mps[k : k + ph.n_intervals + 1]
                for k, ph in zip(starts, trip.phases, strict=True)
            ]
            first = res
            res, _, _ = _retry_from(
                vehicle,
                trip,
                nlp,
                first,
                seeds,
                comfort=comfort,
                solver=solver,
                baseline=baseline,
                grade_fn=grade_fn,
            )
            res = dataclasses.replace(
                res,
                initial_guess=(
                    f"same-schedule optimum (from the cycle: {first.status}, "
                    f"{first.iterations} iterations, {first.solve_time_s:.1f} s)"
                ),
                solve_time_s=res.solve_time_s + sched.solve_time_s,
            )
    return res


def _retry_from(
    vehicle,
    trip,
    nlp,
    first: OcpResult,
    seeds,
    *,
    comfort,
    solver,
    baseline,
    grade_fn=None,
    trip_time_s=None,
) -> tuple[OcpResult, TripNLP, Solution]:
    """Solve ``nlp`` again from the speed samples ``seeds``; account for the failed try."""
    nlp.set_initial_speeds(seeds, [float(ph.n_intervals) for ph in trip.phases])
    res, nlp, sol = solve_trip(
        vehicle,
        trip,
        mode=first.mode,
        comfort=comfort,
        solver=solver,
        baseline=baseline,
        grade_fn=grade_fn,
        nlp=nlp,
        trip_time_s=trip_time_s,
    )
    res = dataclasses.replace(
        res,
        solve_time_s=res.solve_time_s + first.solve_time_s,
        iterations=res.iterations + first.iterations,
    )
    return res, nlp, sol


def _stalled(res: OcpResult) -> bool:
    """Failed for a numerical reason (not because the time limit is infeasible)."""
    return res.failure == "stalled"
