"""The check every plan goes through before it is called a success: the re-simulated drive
against every constraint the user asked for.

A plan is a success only when the solver converged *and* its re-simulated drive (the
profile through :func:`evplan.simulate`, or the closed loop's trace) keeps every rule:

* the speed limit (the posted one on routes, the cap on cycles) at every sample;
* every stop sign: the drive stands there at least its dwell;
* every traffic light passed while green, ``margin_s`` inside the window (amber counts as
  red), or inside the passing-time window the plan chose;
* the trip-time limit;
* the battery: the SOC never reaches ``min_soc`` (the run would stop) and never passes
  ``max_soc`` (the simulator's BMS guarantees it; checked all the same);
* the comfort bounds on acceleration and on jerk within a drive;
* a thermal vehicle: the pack within its temperature limits, the HVAC within its
  electrical limits, and with a cabin band (the plan choosing the heating) the cabin
  within it from the warm-up time on.

Each violation is one line saying what, where and by how much; the tolerances are round-off
of the solver's bounds (:data:`TOLERANCES`), never a relaxation of the constraint.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from evplan.cycles import DriveCycle
from evplan.model.simulate import SimulationResult
from evplan.ocp.trip import Comfort, Trip
from evplan.routes.route import Route, TrafficLight
from evplan.routes.signals import crossings
from evplan.units import mps_to_kmh

#: What counts as round-off of the solver's bounds, per kind of constraint.
TOLERANCES = {
    "speed_mps": 1e-3,  # 0.0036 km/h
    "time_s": 1e-3,
    "acceleration_mps2": 1e-3,
    "jerk_mps3": 1e-3,
    "position_m": 0.05,
    "temperature_c": 0.01,
}
#: Below this speed the drive stands still [m/s].
AT_REST_MPS = 0.05


def speed_limit(cycle: DriveCycle, limit_mps: float | Callable) -> list[str]:
    """The drive above the limit (a number, or a function of position) anywhere."""
    v, s = cycle.speed_mps, cycle.distance_m
    lim = np.broadcast_to(limit_mps(s) if callable(limit_mps) else limit_mps, v.shape)
    over = v - lim
    k = int(np.argmax(over))
    if over[k] <= TOLERANCES["speed_mps"]:
        return []
    return [
        f"speed limit: {mps_to_kmh(v[k]):.2f} km/h at {s[k]:.0f} m (t = {cycle.time_s[k]:.1f} s) "
        f"where the limit is {mps_to_kmh(lim[k]):.1f} km/h"
    ]


def stop_signs(cycle: DriveCycle, stops) -> list[str]:
    """Every stop ``(position_m, dwell_s)``: the drive stands there at least the dwell."""
    out = []
    d, t, v = cycle.distance_m, cycle.time_s, cycle.speed_mps
    for x, dwell in stops:
        rest = np.abs(d - x) < TOLERANCES["position_m"]
        rest &= v < AT_REST_MPS
        stood = float(t[rest].max() - t[rest].min()) if rest.sum() >= 1 else None
        if stood is None:
            out.append(f"stop sign at {x:.0f} m: the drive does not stop there")
        elif stood < dwell - TOLERANCES["time_s"]:
            out.append(f"stop sign at {x:.0f} m: stands {stood:.2f} s of the {dwell:g} s dwell")
    return out


def lights(cycle: DriveCycle, route_lights: tuple[TrafficLight, ...], margin_s: float) -> list[str]:
    """Every light passed while green, at least ``margin_s`` inside its green window."""
    out = []
    for lt, row in zip(route_lights, crossings(cycle, route_lights).itertuples(), strict=True):
        t = row.passing_time_s
        if not np.isfinite(t):
            out.append(f"{lt.label()}: never reached")
            continue
        lo, hi = lt.green_at(t + 1e-6)  # a departure at the onset, to round-off, is green
        inside = min(t - lo, hi - t)
        if inside < -TOLERANCES["time_s"]:
            out.append(f"{lt.label()}: passed at {t:.2f} s on amber or red")
        elif inside < margin_s - TOLERANCES["time_s"]:
            out.append(
                f"{lt.label()}: passed at {t:.2f} s, {inside:.2f} s inside the green window "
                f"{lo:.0f}-{hi:.0f} s (the margin asked for is {margin_s:g} s)"
            )
    return out


def windows(cycle: DriveCycle, positions, names, bounds) -> list[str]:
    """The drive passes each position inside its chosen passing-time window."""
    out = []
    d, t = cycle.distance_m, cycle.time_s
    for x, name, (lo, hi) in zip(positions, names, bounds, strict=True):
        at = np.flatnonzero(np.abs(d - x) < TOLERANCES["position_m"])
        tp = float(t[at[-1]]) if at.size else float(np.interp(x, d, t))
        tol = TOLERANCES["time_s"]
        if not lo - tol <= tp <= hi + tol:
            out.append(f"{name}: passed at {tp:.2f} s, outside its window {lo:.2f}-{hi:.2f} s")
    return out


def trip_time(cycle: DriveCycle, limit_s: float | None) -> list[str]:
    """The drive within the trip-time limit."""
    if limit_s is None or cycle.duration_s <= limit_s * (1 + 1e-9) + TOLERANCES["time_s"]:
        return []
    return [
        f"trip-time limit: {cycle.duration_s:.1f} s, {cycle.duration_s - limit_s:.1f} s over "
        f"the {limit_s:g} s asked for"
    ]


def battery(sim: SimulationResult) -> list[str]:
    """The SOC within the battery's limits over the whole run."""
    s, out = sim.summary, []
    if s["depleted"]:
        out.append(
            f"SOC limit: the battery reaches min_soc {s['min_soc_limit']:g} at "
            f"t = {s['depleted_at_s']:.1f} s"
        )
    if s["max_soc"] > s["max_soc_limit"] + 1e-12:
        out.append(f"SOC limit: {s['max_soc']:.6f} above max_soc {s['max_soc_limit']:g}")
    return out


def comfort_bounds(
    cycle: DriveCycle, comfort: Comfort, exempt: Callable | None = None
) -> list[str]:
    """Acceleration within its bounds everywhere; jerk within its bound between intervals of
    one drive (not across a stop, where the held vehicle's acceleration steps to zero).
    ``exempt(t)``: True where traffic, not the plan, sets the speed (a slower vehicle
    ahead): the driver brakes as it must there."""
    out, tol = [], TOLERANCES["acceleration_mps2"]
    t, a = cycle.time_s, cycle.acceleration_mps2[1:].copy()
    free = np.ones(a.size, dtype=bool) if exempt is None else ~exempt(t[1:])
    a_check = np.where(free, a, 0.0)
    k = int(np.argmax(a_check)) if a.size else 0
    if a.size and a_check[k] > comfort.max_acceleration_mps2 + tol:
        out.append(
            f"comfort: acceleration {a[k]:.3f} m/s² at t = {t[k + 1]:.1f} s, above the "
            f"{comfort.max_acceleration_mps2:g} m/s² bound"
        )
    k = int(np.argmin(a_check)) if a.size else 0
    if a.size and -a_check[k] > comfort.max_deceleration_mps2 + tol:
        out.append(
            f"comfort: deceleration {-a[k]:.3f} m/s² at t = {t[k + 1]:.1f} s, above the "
            f"{comfort.max_deceleration_mps2:g} m/s² bound"
        )
    if comfort.max_jerk_mps3 is not None and a.size > 1:
        v = cycle.speed_mps
        moving = v[1:-1] > AT_REST_MPS  # the sample between the two intervals
        jerk = np.diff(a) / cycle.dt_s[1:]
        jerk = np.where(moving & free[1:] & free[:-1], jerk, 0.0)
        k = int(np.argmax(np.abs(jerk)))
        if abs(jerk[k]) > comfort.max_jerk_mps3 + TOLERANCES["jerk_mps3"]:
            out.append(
                f"comfort: jerk {jerk[k]:+.3f} m/s³ at t = {t[k + 1]:.1f} s, beyond the "
                f"±{comfort.max_jerk_mps3:g} m/s³ bound"
            )
    return out


def thermal(sim: SimulationResult, comfort: Comfort | None) -> list[str]:
    """A thermal vehicle's drive: the pack within its limits, the HVAC within its
    electrical limits, and with a cabin band the cabin within it from the warm-up on."""
    v = sim.vehicle
    if not v.thermal:
        return []
    ts = sim.timeseries
    t, out = ts["time_s"].to_numpy(), []
    tol = TOLERANCES["temperature_c"]
    pack = ts["pack_temp_c"].to_numpy()
    bt = v.battery_thermal
    for k, bad in (
        (int(np.argmin(pack)), pack.min() < bt.min_temp_c - tol),
        (int(np.argmax(pack)), pack.max() > bt.max_temp_c + tol),
    ):
        if bad:
            out.append(
                f"pack temperature {pack[k]:.2f} °C at t = {t[k]:.1f} s, outside its "
                f"[{bt.min_temp_c:g}, {bt.max_temp_c:g}] °C limits"
            )
    cap = v.hvac.max_electrical_power_w + v.hvac.pack_max_electrical_power_w
    el = ts["hvac_power_w"].to_numpy()
    if el.size and el.max() > cap * (1 + 1e-3):
        k = int(np.argmax(el))
        out.append(
            f"HVAC: {el[k]:.0f} W at t = {t[k]:.1f} s, above its {cap:.0f} W electrical limit"
        )
    if comfort is not None and comfort.cabin_band_k is not None:
        cab = ts["cabin_temp_c"].to_numpy()
        set_c, band = v.hvac.set_point_c, comfort.cabin_band_k
        on = t >= comfort.cabin_warmup_s
        dev = np.where(on, np.abs(cab - set_c) - band, -np.inf)
        k = int(np.argmax(dev))
        if dev[k] > tol:
            out.append(
                f"cabin: {cab[k]:.2f} °C at t = {t[k]:.1f} s, outside the {set_c:g} ± {band:g} °C "
                f"band that holds from {comfort.cabin_warmup_s:g} s"
            )
    return out


def audit_trip(
    sim: SimulationResult,
    trip: Trip,
    comfort: Comfort,
    passing_windows: list[tuple[float, float]] | None = None,
    trip_time_limit_s: float | None = None,
) -> list[str]:
    """Every constraint of a trip NLP on its re-simulated drive (see the module docstring)."""
    cyc = sim.cycle
    out = battery(sim) + trip_time(cyc, trip_time_limit_s)
    if trip.posted_limit_mps is not None:
        out += speed_limit(cyc, trip.posted_limit_mps)
    out += stop_signs(cyc, trip.stops())
    if passing_windows is not None:
        out += windows(cyc, trip.crossing_positions(), trip.crossings, passing_windows)
    out += comfort_bounds(cyc, comfort)
    out += thermal(sim, comfort)
    return out


def audit_route_drive(
    sim: SimulationResult,
    route: Route,
    *,
    trip_time_limit_s: float | None = None,
    margin_s: float | None = None,
    comfort: Comfort | None = None,
    exempt: Callable | None = None,
) -> list[str]:
    """A drive of a route (a closed loop, a baseline) against the route's rules: the posted
    limits, the stop signs, the lights (with ``margin_s``; None: not checked), the trip
    time and, when given, the comfort bounds."""
    cyc = sim.cycle
    out = battery(sim) + trip_time(cyc, trip_time_limit_s) + speed_limit(cyc, route.limit_at)
    out += stop_signs(cyc, route.stops)
    if margin_s is not None and route.lights:
        out += lights(cyc, route.lights, margin_s)
    if comfort is not None:
        out += comfort_bounds(cyc, comfort, exempt)
    out += thermal(sim, comfort)
    return out


__all__ = ["TOLERANCES", "audit_route_drive", "audit_trip"]
