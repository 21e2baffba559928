"""A route as the optimiser sees it: smooth speed limit and grade, and its phases.

The posted limit is piecewise constant and the elevation profile piecewise linear; the NLP
needs C¹ functions of position, so both become sums of ``tanh`` steps of width
``route.smoothing_m``. A limit *drop* is shifted ahead by six widths so that the smooth
limit never exceeds the posted one.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import casadi as ca
import numpy as np

from evplan.driving.rules import GradedRoad, on_road, reference_drive, reference_drive_lasting
from evplan.errors import InputError
from evplan.model.params import Vehicle
from evplan.model.simulate import simulate
from evplan.ocp.result import DEFAULT_COMFORT, OcpResult
from evplan.ocp.strategy import solve_trip
from evplan.ocp.trip import Comfort, Phase, Trip
from evplan.routes.route import Route

#: How many smoothing widths a limit change is moved onto the lower side: 6 leaves the
#: smooth limit at most 6e-6 × the change above the posted one (4 left 3.4e-4: 1.9e-3 m/s
#: over a 50 → 30 km/h drop, above the audit's 1e-3 m/s).
LIMIT_SHIFT_WIDTHS = 6.0


def smooth_limit(route: Route, s: ca.SX | ca.MX) -> ca.SX | ca.MX:
    """Smooth speed limit never above the posted one, at symbolic positions ``s`` [m/s]."""
    w = route.smoothing_m
    v = float(route.limit_at(0.0)) + 0 * s
    for x, before, after in route.limit_changes():
        shift = -LIMIT_SHIFT_WIDTHS * w if after < before else LIMIT_SHIFT_WIDTHS * w
        v = v + (after - before) * 0.5 * (1 + ca.tanh((s - x - shift) / w))
    return v


def _math(s):
    """The functions for ``s``: CasADi's for a symbol, NumPy's for numbers (a drive's
    samples: 0.1 s for 60 000 of them where a mapped CasADi Function took 1.4 s)."""
    return ca if isinstance(s, ca.SX | ca.MX) else np


def smooth_grade(route: Route, s):
    """Smooth grade of the elevation profile at positions ``s`` (symbolic or numbers) [-]."""
    d = np.asarray(route.elevation_distance_m)
    if d.size < 2:
        return 0 * s
    m = _math(s)
    g = np.diff(np.asarray(route.elevation_m)) / np.diff(d)
    w = route.smoothing_m
    out = g[0] + 0 * s
    for j in range(1, g.size):
        out = out + (g[j] - g[j - 1]) * 0.5 * (1 + m.tanh((s - d[j]) / w))
    return out


def _log_cosh(x):
    """``log(cosh(x))`` without overflow, symbolic or numeric (numbers: the correction
    to ``|x| − log 2`` only where it is above round-off, ``|x| < 20``)."""
    if _math(x) is ca:
        a = ca.fabs(x)
        return a + ca.log1p(ca.exp(-2 * a)) - np.log(2.0)
    a = np.atleast_1d(np.abs(np.asarray(x, dtype=float)))
    near = a < 20.0
    out = a - np.log(2.0)
    out[near] += np.log1p(np.exp(-2 * a[near]))
    return out.reshape(np.shape(x)) if np.ndim(x) else float(out[0])


def smooth_elevation(route: Route, s):
    """The elevation whose slope is :func:`smooth_grade` (from the route's first
    elevation point), at positions ``s`` (symbolic or numbers) [m]: the stage's grade
    over an interval is its rise over its run, so that a long interval climbs what the
    road climbs (the mean of its end grades does not)."""
    d = np.asarray(route.elevation_distance_m)
    if d.size < 2:
        return 0 * s
    z = np.asarray(route.elevation_m)
    g = np.diff(z) / np.diff(d)
    w = route.smoothing_m
    out = z[0] + g[0] * (s - d[0])
    for j in range(1, g.size):
        # the integral from d[0] of the tanh step at d[j]
        lc0 = float(_log_cosh((d[0] - d[j]) / w))
        step = 0.5 * ((s - d[0]) + w * (_log_cosh((s - d[j]) / w) - lc0))
        out = out + (g[j] - g[j - 1]) * step
    return out


#: Above this many elevation points a route's smooth elevation enters the NLP as a cubic
#: B-spline of itself on a grid of half its smoothing width (within 4e-5 m and 2e-5 of
#: grade): the sum of one term per point made the stage's compiled kernels grow with the
#: points (a 501-point profile: 56 s to compile, the spline 1 s).
SPLINE_ABOVE_POINTS = 32
#: The spline's knots at most: a finer grid than half the smoothing width where that
#: would take more (a 500-km route smoothed over 0.5 m: 2 million knots, over two minutes
#: to fit; 40 000 take 0.3 s).
SPLINE_MAX_KNOTS = 40_000


def road_elevation(route: Route) -> Callable:
    """The elevation [m] the optimiser and the re-simulation see, a function of the
    position [m]: :func:`smooth_elevation`, or its B-spline for a detailed profile
    (see :data:`SPLINE_ABOVE_POINTS`)."""
    if len(route.elevation_m) <= SPLINE_ABOVE_POINTS:
        return functools.partial(smooth_elevation, route)
    # (a few steps past both ends: CasADi's B-spline is zero at and beyond its last knot)
    step = max(0.5 * route.smoothing_m, route.length_m / (SPLINE_MAX_KNOTS - 10))
    grid = np.arange(-4 * step, route.length_m + 5 * step, step)
    return ca.interpolant("route_elevation", "bspline", [grid], smooth_elevation(route, grid))


def trip_from_route(
    route: Route,
    trip_time_s: float,
    *,
    spacing_m: float = 15.0,
    start_m: float = 0.0,
    min_intervals: int = 20,
    **start,
) -> tuple[Trip, ca.Function]:
    """Phases of a route and the numeric grade function.

    One phase per leg between stop signs and lights: a leg ends at rest at a stop sign
    (then dwells) and at speed at a light (its passing time is one of ``Trip.crossings``,
    windowed by :func:`evplan.ocp.lights.optimize_lights`). Without windows the lights are
    ignored. Each leg has one interval per ``spacing_m``, at least ``min_intervals``.

    ``start_m`` and ``start`` (``initial_speed_mps``, ``initial_acceleration_mps2``,
    ``initial_state``: see :class:`evplan.ocp.trip.Trip`): the rest of the route from a
    vehicle under way at ``start_m`` (the stop signs and lights behind it left out).
    """
    if not trip_time_s > 0:
        raise InputError(f"trip_time_s must be positive, got {trip_time_s}", source="trip_time_s")
    if not 0.0 <= start_m < route.length_m:
        raise InputError(
            f"must be in [0, {route.length_m:g}) m (the route's length), got {start_m!r}",
            source="start_m",
        )
    # phase ends: stop signs (at rest, then dwell), lights (passed at speed), the end
    ends = sorted(
        [(x, True, dw, "") for x, dw in route.stops if x > start_m]
        + [
            (lt.position_m, False, 0.0, lt.label())
            for lt in route.lights
            if lt.position_m > start_m
        ]
        + [(route.length_m, True, 0.0, "")]
    )
    elevation = road_elevation(route)
    phases, start_at = [], start_m
    for x, at_rest, dwell, _ in ends:
        dist = x - start_at
        n = int(np.clip(round(dist / spacing_m), min_intervals, 400))
        phases.append(
            Phase(
                distance_m=dist,
                n_intervals=n,
                duration_s=None,
                dwell_s=dwell,
                dwell_intervals=1 if dwell > 0 else 0,
                start_m=start_at,
                speed_limit_mps=functools.partial(smooth_limit, route),
                grade=functools.partial(smooth_grade, route),
                elevation_m=elevation,
                end_at_rest=at_rest,
            )
        )
        start_at = x
    trip = Trip(
        phases=phases,
        name=route.name,
        trip_time_limit_s=float(trip_time_s),
        position_dependent=True,
        net_elevation_change_m=_rise_m(route, start_m),
        max_abs_grade=route.max_abs_grade,
        crossings=tuple(label for _, at_rest, _, label in ends if not at_rest),
        posted_limit_mps=route.limit_at,
        **start,
    )
    road = GradedRoad(functools.partial(smooth_grade, route), elevation)
    return trip, road


def _rise_m(route: Route, start_m: float) -> float:
    """Elevation at the route's end minus at ``start_m`` [m]."""
    if not route.elevation_m:
        return 0.0
    d, e = route.elevation_distance_m, route.elevation_m
    return float(e[-1] - np.interp(start_m, d, e))


def solve_route(
    vehicle: Vehicle,
    route: Route,
    trip,
    grade_fn,
    *,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "ipopt",
    progress: Callable[[str], None] | None = None,
    baseline=None,
    warm=None,
    nlp=None,
):
    """The optimum of a route's trip (:func:`trip_from_route`), on ``nlp`` (built here when
    not given), warm-started from ``warm`` (a solution of an NLP with the same variables)
    when given: the result, and its solution (None when it failed)."""
    res, _, sol = solve_trip(
        vehicle,
        trip,
        mode="route",
        comfort=comfort,
        solver=solver,
        grade_fn=grade_fn,
        progress=progress,
        baseline=baseline,
        warm=warm,
        nlp=nlp,
    )
    if route.logged is not None:
        res = dataclasses.replace(res, baseline_label="logged drive", route_toml=route.toml)
    return res, (sol if res.success else None)


def optimize_route(
    vehicle: Vehicle,
    route: Route,
    trip_time_s: float,
    *,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "ipopt",
    baseline: bool = True,
    progress: Callable[[str], None] | None = None,
) -> OcpResult:
    """The least-SOC drive of a route within ``trip_time_s``, ignoring its traffic lights
    (:func:`evplan.optimize` takes them into account). The baseline is the logged drive of
    a route derived from a log, else the rule driver's :func:`reference_drive`, both on the
    road the optimiser sees."""
    trip, grade_fn = trip_from_route(route, trip_time_s)
    reference = None
    if baseline and route.logged is not None:
        reference = simulate(vehicle, on_road(route.logged, grade_fn))
    elif baseline:
        reference = simulate(vehicle, reference_drive(route, grade_fn=grade_fn))
    res, _ = solve_route(
        vehicle,
        route,
        trip,
        grade_fn,
        comfort=comfort,
        solver=solver,
        progress=progress,
        baseline=reference,
    )
    if res.success and reference is not None and not res.same_time_as_baseline:
        same = reference_drive_lasting(route, res.duration_s, grade_fn=grade_fn)
        if same is not None:  # the saving at the optimum's own trip time
            res = dataclasses.replace(res, same_time_baseline=simulate(vehicle, same))
    return res
