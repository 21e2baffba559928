"""Trips across charges: where to charge, how long, and how fast to drive (``evplan trip``).

A long route has DC chargers (``[[charger]]``) and the vehicle a DC charging curve
(``[charging]``). The plan chooses, as one problem, which chargers to stop at, the SOC to
charge to at each, and a cruise speed for every leg between chargers, to arrive soonest:

* **Legs on the vehicle model.** A leg's drive at cruise speed ``v`` is the rule driver's
  (:func:`drive`: the posted limit capped at ``v``, a typical driver's accelerations),
  simulated with :func:`evplan.simulate` on the route's elevation, through a charger it
  passes and at rest where it stops. A leg's table holds, at each speed of
  :data:`CRUISE_SPEEDS_KMH`, the time and the SOC drop driving through (from three start
  SOCs: a lower SOC has a lower OCV, so the same energy takes more charge) and what
  stopping at either end adds (braking to rest, accelerating again).
* **Charging on the battery model.** The time to charge from one SOC to another at a
  charger is the integral of ``dt = dSOC / rate(SOC)``, the rate from the catalogue's
  battery Function at the power the charger and the car's curve allow
  (:func:`charge_time_table`), checked against a time integration of each charge.
* **A dynamic program bounds the plan.** Over (stop, SOC on a :data:`SOC_STEP` grid,
  whether the car stopped there): at each charger drive through or stop and charge to any
  grid SOC up to the charge limit; then drive the next leg at any tabulated speed.
  Arrival SOCs are rounded *down* to the grid, so the DP's plan is feasible for its
  tables, and optimal for its grid and speed set.
* **The plan** refines the DP's choice of stops continuously (a small NLP in the cruise
  speed of every leg and the SOC charged to at every stop, the tables interpolated): it is
  never slower than the DP's plan it starts from.
* **Every plan is re-simulated** from its start in one drive per stretch between stops:
  the SOC never goes below the reserve (else the stretch's legs get a margin and the DP
  and the refinement run again).

Baselines on the same route and tables: the rule planner (drive at the limits, stop only
when the next charger or the destination is out of reach, charge to 80 %) and a fixed
cruise at 100 km/h charging only what the next leg needs.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.errors import InfeasibleError, InputError
from evplan.model.equations import BATTERY_OUTPUTS, model_functions
from evplan.model.params import Vehicle
from evplan.model.simulate import SimulationResult, simulate
from evplan.ocp.result import PlanResult, clean
from evplan.routes.route import Charger, Route
from evplan.units import kmh_to_mps, m_to_km, mps_to_kmh, w_to_kw, wh_to_kwh
from evplan.validate import number

#: Cruise speeds a leg is tabulated at [km/h] (capped by the driver's maximum).
CRUISE_SPEEDS_KMH = (60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0)
#: The SOC grid of the dynamic program [-].
SOC_STEP = 0.005
#: Defaults: SOC kept in reserve on arrival at every charger and at the destination, the
#: highest SOC a stop charges to, the rule planner's charge target [-].
DEFAULT_RESERVE_SOC = 0.10
DEFAULT_MAX_CHARGE_SOC = 0.90
RULE_CHARGE_SOC = 0.80
#: The fixed-cruise baseline's speed [km/h].
FIXED_CRUISE_KMH = 100.0
#: The rule driver's accelerations on a leg [m/s²] and the leg grid [m].
LEG_ACCELERATION_MPS2 = 1.0
LEG_DECELERATION_MPS2 = 1.0
LEG_GRID_M = 10.0
#: Re-simulation rounds: a stretch that falls below the reserve gets a margin, and again.
MAX_TIGHTENINGS = 4


# ------------------------------------------------------------------------- the legs
def drive(
    route: Route,
    start_m: float,
    end_m: float,
    caps: Sequence[tuple[float, float, float]],
    *,
    rest_start: bool = True,
    rest_end: bool = True,
) -> DriveCycle:
    """A drive from ``start_m`` to ``end_m``: the posted limit capped by the cruise speed
    of each piece ``(from_m, to_m, cruise_mps)`` of ``caps``, accelerating and braking at
    :data:`LEG_ACCELERATION_MPS2`, at rest at an end where ``rest_*`` (else through it at
    speed), on the route's elevation. Built on a :data:`LEG_GRID_M` grid in closed form:
    the forward and backward passes are cumulative minima of ``v² ∓ 2as``."""
    n = max(2, math.ceil((end_m - start_m) / LEG_GRID_M) + 1)
    s = np.linspace(start_m, end_m, n)
    cruise = np.full(n, np.inf)
    for a, b, v in caps:
        cruise = np.where((s >= a - 1e-6) & (s <= b + 1e-6), np.minimum(cruise, v), cruise)
    u_cap = np.minimum(route.limit_at(s), cruise) ** 2
    if rest_start:
        u_cap[0] = 0.0
    if rest_end:
        u_cap[-1] = 0.0
    acc, dec = 2 * LEG_ACCELERATION_MPS2, 2 * LEG_DECELERATION_MPS2
    u = np.minimum(u_cap, acc * s + np.minimum.accumulate(u_cap - acc * s))
    u = np.minimum(u, -dec * s + np.minimum.accumulate((u + dec * s)[::-1])[::-1])
    v = np.sqrt(np.maximum(u, 0.0))
    dt = 2 * np.diff(s) / np.maximum(v[1:] + v[:-1], 1e-9)
    elevation = None
    if len(route.elevation_m) > 1:
        elevation = np.interp(s, route.elevation_distance_m, route.elevation_m)
    speeds = ", ".join(f"{mps_to_kmh(v):.0f}" for _, _, v in caps)
    return DriveCycle(
        name=f"{route.name}_{m_to_km(start_m):.0f}-{m_to_km(end_m):.0f}km",
        time_s=np.r_[0.0, np.cumsum(dt)],
        speed_mps=v,
        elevation_m=elevation,
        provenance=(
            f"{m_to_km(start_m):.1f}-{m_to_km(end_m):.1f} km of route {route.name} at up to "
            f"{speeds} km/h"
        ),
    )


def _run(vehicle: Vehicle, cycle: DriveCycle, soc0: float) -> SimulationResult:
    b = vehicle.battery
    soc0 = float(soc0)
    if b.min_soc - 1e-6 <= soc0 <= b.max_soc + 1e-6:  # a charge to max_soc (its tolerance)
        soc0 = min(max(soc0, b.min_soc), b.max_soc)
    return simulate(vehicle.replace(**{"battery.initial_soc": soc0}), cycle)


@dataclass(frozen=True)
class LegTable:
    """One leg (between consecutive stops) at each cruise speed ``k``.

    Driving through both ends: ``time_s[k]``, and from each departure SOC of
    :attr:`start_soc` the SOC drop and the peak drop (the most the SOC falls below its
    start on the way); linear in the departure SOC between them (a start the battery
    cannot finish from is extrapolated from the others: :func:`_extrapolate`).
    Stopping at the start (``end = 0``) or the end (``end = 1``) adds ``stop_time_s[k,
    end]`` and ``stop_drop[k, end]``. The trip's start and destination are always stops
    and already in the drive-through figures (their additions are zero).
    """

    start_m: float
    end_m: float
    speeds_mps: np.ndarray  # (K,)
    time_s: np.ndarray  # (K,)
    start_soc: np.ndarray  # (S,), ascending
    soc_drop: np.ndarray  # (K, S)
    peak_drop: np.ndarray  # (K, S)
    stop_time_s: np.ndarray  # (K, 2)
    stop_drop: np.ndarray  # (K, 2)
    energy_wh: np.ndarray  # (K,) at the battery terminals, driving through
    stop_energy_wh: np.ndarray  # (K, 2)

    def energy(self, v: float, stop_start: bool, stop_end: bool) -> float:
        """Energy at the battery terminals at cruise speed ``v`` [Wh] (linear in ``v``)."""
        ok = self.feasible
        sp = self.speeds_mps[ok]
        e = np.interp(v, sp, self.energy_wh[ok])
        e += stop_start * np.interp(v, sp, self.stop_energy_wh[ok, 0])
        return float(e + stop_end * np.interp(v, sp, self.stop_energy_wh[ok, 1]))

    @property
    def feasible(self) -> np.ndarray:
        return np.isfinite(self.time_s)

    def cost(self, v: float, soc: float, stop_start: bool, stop_end: bool):
        """Time, SOC drop and peak drop at cruise speed ``v`` leaving with ``soc``,
        stopping at the start and the end as given (linear in ``v`` and ``soc``)."""
        ok = self.feasible
        sp = self.speeds_mps[ok]

        def at(y):
            return float(np.interp(v, sp, y[ok]))

        drops = np.array([np.interp(soc, self.start_soc, row) for row in self.soc_drop])
        peaks = np.array([np.interp(soc, self.start_soc, row) for row in self.peak_drop])
        t = at(self.time_s) + stop_start * at(self.stop_time_s[:, 0])
        t += stop_end * at(self.stop_time_s[:, 1])
        ds, de = at(self.stop_drop[:, 0]), at(self.stop_drop[:, 1])
        drop = at(drops) + stop_start * ds + stop_end * de
        peak = max(at(peaks) + stop_start * max(ds, 0.0), drop)
        return t, drop, peak


def _extrapolate(starts: np.ndarray, drops: np.ndarray, peaks: np.ndarray) -> None:
    """Fill the drops of start SOCs the simulation could not finish from (the battery
    empties: the leg needs more than that start holds) by extrapolating the ones it
    could, linearly in the start SOC (constant from a single one), in place; the
    arrival-SOC condition then makes those starts infeasible by itself."""
    done = drops < 2.0
    if done.all() or not done.any():
        return
    x = starts[done]
    for y in (drops, peaks):
        if x.size >= 2:
            slope = (y[done][-1] - y[done][-2]) / (x[-1] - x[-2])
            y[~done] = y[done][0] + slope * (starts[~done] - x[0])
        else:
            y[~done] = y[done][0]


def leg_tables(vehicle: Vehicle, route: Route, stops_m: list[float], speeds_mps) -> list[LegTable]:
    """The table of every leg between consecutive stop positions (see :class:`LegTable`)."""
    b = vehicle.battery
    starts = np.linspace(min(b.min_soc + 0.2, b.max_soc), b.max_soc, 3)
    top = 2  # the start SOC the time, energy and stop additions are taken at (the highest)
    ends = (0.0, route.length_m)
    out = []
    for a, e in itertools.pairwise(stops_m):
        at_start, at_end = a == ends[0], e == ends[1]
        k_n = len(speeds_mps)
        times = np.full(k_n, np.inf)
        drops, peaks = np.full((k_n, starts.size), 2.0), np.full((k_n, starts.size), 2.0)
        stop_t, stop_d = np.zeros((k_n, 2)), np.zeros((k_n, 2))
        energy, stop_e = np.full(k_n, np.inf), np.zeros((k_n, 2))
        for k, v in enumerate(speeds_mps):
            caps = [(a, e, v)]
            through = drive(route, a, e, caps, rest_start=at_start, rest_end=at_end)
            base = None
            for j, soc0 in enumerate(starts):
                r = _run(vehicle, through, soc0)
                if r.summary["depleted"]:
                    continue
                soc = r.timeseries["soc"].to_numpy()
                drops[k, j], peaks[k, j] = r.summary["soc_drop"], float(soc[0] - soc.min())
                times[k] = r.summary["duration_s"]
                if j == top:
                    base = r.summary
                    energy[k] = base["battery_energy_wh"]
            if base is None:
                times[k] = np.inf
                continue
            _extrapolate(starts, drops[k], peaks[k])
            for end, flag in ((0, at_start), (1, at_end)):
                if flag:
                    continue  # already at rest in the drive-through figures
                kw = {"rest_start": True if end == 0 else at_start}
                kw["rest_end"] = True if end == 1 else at_end
                r = _run(vehicle, drive(route, a, e, caps, **kw), starts[top]).summary
                stop_t[k, end] = r["duration_s"] - base["duration_s"]
                stop_d[k, end] = r["soc_drop"] - base["soc_drop"]
                stop_e[k, end] = r["battery_energy_wh"] - base["battery_energy_wh"]
        sp = np.asarray(speeds_mps, float)
        out.append(LegTable(a, e, sp, times, starts, drops, peaks, stop_t, stop_d, energy, stop_e))
    return out


# ------------------------------------------------------------------------ charging
@dataclass(frozen=True)
class ChargeTable:
    """Cumulative charging time from SOC 0 at one charger: ``time_s[i]`` to reach
    ``soc[i]``; a charge from ``a`` to ``b`` takes ``T(b) − T(a)`` (interpolated)."""

    soc: np.ndarray
    time_s: np.ndarray
    grid_energy_wh: np.ndarray  # drawn from the charger, cumulative

    def duration_s(self, a: float, b: float) -> float:
        return float(np.interp(b, self.soc, self.time_s) - np.interp(a, self.soc, self.time_s))

    def energy_wh(self, a: float, b: float) -> float:
        e = self.grid_energy_wh
        return float(np.interp(b, self.soc, e) - np.interp(a, self.soc, e))


def charger_power_w(vehicle: Vehicle, charger: Charger, soc) -> np.ndarray:
    """What flows from the charger at ``soc``: the charger's maximum or the car's curve,
    the lower [W]."""
    return np.minimum(charger.max_power_w, vehicle.charging.dc_power_at(soc))


def charge_time_table(vehicle: Vehicle, charger: Charger, step: float = 0.001) -> ChargeTable:
    """:class:`ChargeTable` of a charger: ``dt = dSOC / rate``, the rate from the
    catalogue's battery Function at the battery power ``η · P_charger(SOC)`` (charging),
    trapezoidal in SOC up to the battery's ``max_soc``."""
    b = vehicle.battery
    soc = np.arange(0.0, b.max_soc + step / 2, step)
    soc[-1] = min(soc[-1], b.max_soc)
    p_charger = charger_power_w(vehicle, charger, soc)
    p_batt = -vehicle.charging.charging_efficiency * p_charger
    f = model_functions(vehicle).battery.map(soc.size)
    out = f(soc.reshape(1, -1), p_batt.reshape(1, -1), vehicle.parameter_vector())
    rate = np.asarray(out[BATTERY_OUTPUTS.index("soc_rate_per_s")], float).ravel()
    if np.any(rate <= 0):
        raise InputError(
            f"{charger.label()}: the battery does not charge at {w_to_kw(p_charger.min()):.0f} "
            "kW (check [charging] and the battery's limits)",
            source=vehicle.name,
        )
    dt = np.diff(soc) * 0.5 * (1 / rate[1:] + 1 / rate[:-1])
    t = np.r_[0.0, np.cumsum(dt)]
    e = np.r_[0.0, np.cumsum(dt * 0.5 * (p_charger[1:] + p_charger[:-1]))] / 3600.0
    return ChargeTable(soc, t, e)


def integrate_charge(
    vehicle: Vehicle, charger: Charger, soc_from: float, soc_to: float, dt_s: float = 5.0
) -> tuple[float, float]:
    """A charge integrated in time (explicit steps of the catalogue's battery step
    Function): the time to go from ``soc_from`` to ``soc_to`` [s] and the energy drawn
    from the charger [Wh]. An independent check of :func:`charge_time_table`."""
    mf = model_functions(vehicle)
    p = vehicle.parameter_vector()
    i_rate = BATTERY_OUTPUTS.index("soc_rate_per_s")
    soc, t, e = float(soc_from), 0.0, 0.0
    while soc < soc_to - 1e-12:
        pc = float(charger_power_w(vehicle, charger, soc))
        rate = float(mf.battery(soc, -vehicle.charging.charging_efficiency * pc, p)[i_rate])
        h = min(dt_s, (soc_to - soc) / rate)
        # midpoint rule: the rate at the half step
        mid = soc + 0.5 * h * rate
        pm = float(charger_power_w(vehicle, charger, mid))
        rate_m = float(mf.battery(mid, -vehicle.charging.charging_efficiency * pm, p)[i_rate])
        h = min(h, (soc_to - soc) / rate_m)
        soc += h * rate_m
        t += h
        e += h * pm / 3600.0
    return t, e


# --------------------------------------------------------------------- the planning
@dataclass(frozen=True)
class Stop:
    """A place a plan passes: the start, a charger, or the destination."""

    name: str
    position_m: float
    charger: Charger | None = None


@dataclass(frozen=True)
class Itinerary:
    """A plan: for every stop whether the car stops there, the arrival SOC, the SOC it
    leaves with, the charging time and overhead there; for every leg its cruise speed and
    time (stopping included)."""

    stopped: np.ndarray  # per stop (the start and the destination: True)
    arrival_soc: np.ndarray  # per stop (the start: the initial SOC)
    departure_soc: np.ndarray  # per stop but the last
    charge_s: np.ndarray
    overhead_s: np.ndarray
    cruise_mps: np.ndarray  # per leg
    leg_time_s: np.ndarray
    leg_energy_wh: np.ndarray  # at the battery terminals

    @property
    def energy_wh(self) -> float:
        """Energy of the driving at the battery terminals [Wh]."""
        return float(self.leg_energy_wh.sum())

    @property
    def total_time_s(self) -> float:
        return float(self.leg_time_s.sum() + self.charge_s.sum() + self.overhead_s.sum())

    @property
    def stops_made(self) -> int:
        return int((self.charge_s > 0).sum())

    def stretches(self) -> list[tuple[int, int]]:
        """(first stop, last stop) of every stretch driven without stopping."""
        at = np.flatnonzero(self.stopped)
        return list(itertools.pairwise(int(i) for i in at))


def _evaluate(stops, legs, charges, soc0, stopped, departure, cruise) -> Itinerary:
    """The itinerary of where the car stops (per stop; a stop at a charger charges there,
    to the departure SOC given per stop but the last) and the cruise speed of every leg."""
    n = len(legs)
    stopped = np.asarray(stopped, dtype=bool).copy()
    stopped[[0, n]] = True
    dep, chg, ovh, lt, en = (np.zeros(n) for _ in range(5))
    arrival = np.zeros(n + 1)
    arrival[0] = soc0
    for i, leg in enumerate(legs):
        a = arrival[i]
        d = a
        if i > 0 and stopped[i]:
            d = min(max(departure[i], a), 1.0)
            chg[i], ovh[i] = charges[i].duration_s(a, d), stops[i].charger.overhead_s
        t, drop, _ = leg.cost(cruise[i], d, bool(stopped[i]), bool(stopped[i + 1]))
        dep[i], lt[i] = d, t
        en[i] = leg.energy(cruise[i], bool(stopped[i]), bool(stopped[i + 1]))
        arrival[i + 1] = d - drop
    return Itinerary(stopped, arrival, dep, chg, ovh, np.asarray(cruise, float), lt, en)


def _dp(stops, legs, charges, soc0, reserve, max_charge, margins, lam: float = 0.0):
    """The least total time over (stop, SOC grid, stopped there) × the tabulated speeds;
    returns the time, where it stops, the departure SOCs and the cruise speeds. Arrival
    SOCs round down to the grid; ``margins`` raise the reserve of single legs (after a
    re-simulation fell short). With ``lam`` [s/Wh] > 0 the DP minimises time + lam ·
    driving energy (the Lagrangian of the least energy for a given arrival time); the
    returned value is then that weighted sum."""
    grid = np.round(np.arange(0.0, 1.0 + SOC_STEP / 2, SOC_STEP), 10)
    n, n_legs = grid.size, len(legs)

    def down(a):
        return np.floor((a + 1e-9) / SOC_STEP).astype(int)

    # C[r']: the value of arriving at stop i+1 with SOC a (grid), stopping there (r' = 1)
    # or not; initialised at the destination (always a stop)
    arrive = {1: np.where(grid >= reserve + margins[-1] - 1e-12, 0.0, np.inf), 0: None}
    plan_k, plan_end, plan_charge = [None] * n_legs, [None] * n_legs, [None] * n_legs
    for i in range(n_legs - 1, -1, -1):
        leg = legs[i]
        floor = reserve + margins[i]
        w = np.full((n, 2), np.inf)  # leave stop i with SOC d; r = stopped at i
        best_k = np.zeros((n, 2), dtype=int)
        best_end = np.zeros((n, 2), dtype=int)
        for r in (0, 1):
            if (i == 0 and r == 0) or (i > 0 and r == 1 and charges[i] is None):
                continue
            for k in np.flatnonzero(leg.feasible):
                drop_k = np.interp(grid, leg.start_soc, leg.soc_drop[k])
                peak_k = np.interp(grid, leg.start_soc, leg.peak_drop[k])
                for end in (0, 1):
                    if arrive[end] is None:
                        continue
                    t = leg.time_s[k] + r * leg.stop_time_s[k, 0] + end * leg.stop_time_s[k, 1]
                    if lam:
                        e_k = leg.energy_wh[k] + r * leg.stop_energy_wh[k, 0]
                        t = t + lam * (e_k + end * leg.stop_energy_wh[k, 1])
                    drop = drop_k + r * leg.stop_drop[k, 0] + end * leg.stop_drop[k, 1]
                    peak = np.maximum(peak_k + r * max(leg.stop_drop[k, 0], 0.0), drop)
                    arr = grid - drop
                    j = down(arr)
                    ok = (arr >= floor - 1e-12) & (grid - peak >= floor - 1e-12) & (j >= 0)
                    val = np.where(ok, t + arrive[end][np.clip(j, 0, n - 1)], np.inf)
                    better = val < w[:, r]
                    w[better, r], best_k[better, r], best_end[better, r] = val[better], k, end
        plan_k[i], plan_end[i] = best_k, best_end
        # arriving at stop i: drive through (r = 0) or stop and charge to d ≥ a (r = 1)
        new = {0: None if i == 0 else w[:, 0].copy(), 1: None}
        if i > 0 and charges[i] is not None:
            tau = np.interp(grid, charges[i].soc, charges[i].time_s)
            cost = np.where(grid <= max_charge + 1e-12, tau + w[:, 1], np.inf)
            arg = np.zeros(n, dtype=int)
            m, q_best = np.inf, n - 1
            for q in range(n - 1, -1, -1):  # the argmin over d ≥ a
                if cost[q] <= m:
                    m, q_best = cost[q], q
                arg[q] = q_best
            new[1] = stops[i].charger.overhead_s - tau + cost[arg]
            plan_charge[i] = arg
        elif i == 0:
            new[1] = w[:, 1]
        arrive = new
    a = int(down(np.asarray(soc0)))
    total = float(arrive[1][a])
    if not math.isfinite(total):
        return total, [], [], []
    stopped, deps, speeds = [True], [soc0], []
    d, r = a, 1
    for i, leg in enumerate(legs):
        if i > 0:
            stopped.append(bool(r))
            d = int(plan_charge[i][a]) if r == 1 else a
            deps.append(float(grid[d]))
        k, end = int(plan_k[i][d, r]), int(plan_end[i][d, r])
        speeds.append(float(leg.speeds_mps[k]))
        drop = float(np.interp(grid[d], leg.start_soc, leg.soc_drop[k]))
        drop += r * leg.stop_drop[k, 0] + end * leg.stop_drop[k, 1]
        a, r = int(down(np.asarray(grid[d] - drop))), end
    stopped.append(True)
    return total, stopped, deps, speeds


#: The refinement keeps this much above the reserve on its smooth model, so that the plan
#: also keeps the reserve on the piecewise-linear tables it is checked with [-].
REFINE_MARGIN_SOC = 0.002


def _refine(args, stopped, deps, speeds, v_lo, margins, lam=0.0, t_max: float | None = None):
    """The DP's plan refined continuously, its stops kept: cruise speeds per leg and
    charge targets, minimising time + ``lam`` · energy within ``t_max`` (IPOPT on cubic
    B-splines of the tables in speed, linear in the departure SOC). Accepted only when it
    is no worse than its start on the tables themselves and keeps the reserve there.
    ``args``: the stops, legs, charge tables, start SOC, reserve and charge limit."""
    import casadi as ca

    stops, legs, charges, soc0, reserve, max_charge = args
    start = _evaluate(stops, legs, charges, soc0, stopped, deps, speeds)
    if any(leg.feasible.sum() < 4 for leg in legs):  # too few speeds for a smooth model
        return deps, speeds
    opti = ca.Opti()
    n = len(legs)
    v, d = opti.variable(n), opti.variable(n)
    total, energy, soc = 0, 0, soc0
    for i, leg in enumerate(legs):
        ok = leg.feasible
        sp = leg.speeds_mps[ok]

        def spline(name, y, sp=sp, i=i):
            return ca.interpolant(f"{name}{i}", "bspline", [sp], np.asarray(y, float))

        s_hi, s_lo = leg.start_soc[-1], leg.start_soc[-2]

        def in_soc(table, dep, name, ok=ok, s_hi=s_hi, s_lo=s_lo, vi=v[i]):
            hi, lo = table[ok, -1], table[ok, -2]  # linear in the departure SOC
            slope = spline(f"{name}s", (hi - lo) / (s_hi - s_lo))
            return spline(f"{name}h", hi)(vi) + (dep - s_hi) * slope(vi)

        r, end = bool(start.stopped[i]), bool(start.stopped[i + 1])
        opti.subject_to(opti.bounded(max(v_lo, sp.min()), v[i], sp.max()))
        if r and i > 0:
            ct = charges[i]
            tau = ca.interpolant(f"tau{i}", "bspline", [ct.soc[::10]], ct.time_s[::10])
            opti.subject_to(opti.bounded(soc, d[i], max_charge))
            total += tau(d[i]) - tau(soc) + stops[i].charger.overhead_s
        else:
            opti.subject_to(d[i] == soc)
        dep = d[i]
        t = spline("t", leg.time_s[ok])(v[i])
        drop = in_soc(leg.soc_drop, dep, "drop")
        peak = in_soc(leg.peak_drop, dep, "peak")
        e = spline("e", leg.energy_wh[ok])(v[i])
        if r:
            t += spline("ts", leg.stop_time_s[ok, 0])(v[i])
            ds = spline("ds", leg.stop_drop[ok, 0])(v[i])
            drop += ds
            peak += ca.fmax(ds, 0)
            e += spline("es", leg.stop_energy_wh[ok, 0])(v[i])
        if end:
            t += spline("te", leg.stop_time_s[ok, 1])(v[i])
            drop += spline("de", leg.stop_drop[ok, 1])(v[i])
            e += spline("ee", leg.stop_energy_wh[ok, 1])(v[i])
        total += t
        energy += e
        floor = reserve + margins[i] + REFINE_MARGIN_SOC
        opti.subject_to(dep - peak >= floor)
        soc = dep - drop
        opti.subject_to(soc >= floor)
    if t_max is not None:
        opti.subject_to(total <= t_max)
    opti.minimize(total + lam * energy)
    opti.set_initial(v, start.cruise_mps)
    opti.set_initial(d, start.departure_soc)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": 300})
    try:
        sol = opti.solve()
    except RuntimeError:  # IPOPT did not converge: the DP's plan stands
        return deps, speeds
    vv, dd = list(np.atleast_1d(sol.value(v))), list(np.atleast_1d(sol.value(d)))
    refined = _evaluate(stops, legs, charges, soc0, stopped, dd, vv)

    def score(it):
        return it.total_time_s + lam * it.energy_wh

    better = score(refined) <= score(start) + 1e-6
    in_time = t_max is None or refined.total_time_s <= t_max + 1e-6
    if better and in_time and _feasible(refined, legs, reserve, margins):
        return dd, vv
    return deps, speeds


def _feasible(it: Itinerary, legs, reserve, margins) -> bool:
    for i, leg in enumerate(legs):
        stop_s, stop_e = bool(it.stopped[i]), bool(it.stopped[i + 1])
        _, drop, peak = leg.cost(it.cruise_mps[i], it.departure_soc[i], stop_s, stop_e)
        floor = reserve + margins[i] - 1e-9
        if it.departure_soc[i] - peak < floor or it.departure_soc[i] - drop < floor:
            return False
    return True


@dataclass(eq=False)
class TripPlanResult(PlanResult):
    """A trip across charges: the plan, its baselines and its re-simulation.

    Attributes
    ----------
    success : bool
        The re-simulated plan keeps the reserve everywhere.
    plan, dp, rule, fixed : Itinerary or None
        The plan, the dynamic program's own plan (its bound), the rule planner and the
        fixed-cruise baseline (None where that baseline cannot finish the trip).
    stops : list of Stop
    legs : list of LegTable
    simulations : list of SimulationResult
        The plan re-simulated, one drive per stretch between stops
        (:meth:`Itinerary.stretches`), each from its planned departure SOC.
    charge_checks : list of dict
        Per charge: the tabulated and the time-integrated duration [s] and energy [Wh].
    """

    success: bool
    message: str
    vehicle: Vehicle
    route: Route
    reserve_soc: float
    max_charge_soc: float
    initial_soc: float
    max_speed_mps: float
    stops: list[Stop]
    legs: list[LegTable]
    plan: Itinerary | None
    dp: Itinerary | None
    dp_total_s: float
    rule: Itinerary | None
    fixed: Itinerary | None
    simulations: list[SimulationResult] = field(default_factory=list)
    #: the fixed-cruise baseline's speed [km/h]: :data:`FIXED_CRUISE_KMH`, or the cruise
    #: speed nearest it where the speeds are capped below it (``max_speed_kmh``)
    fixed_cruise_kmh: float = FIXED_CRUISE_KMH
    #: the baselines re-simulated the same way (empty where a baseline cannot finish)
    rule_simulations: list[SimulationResult] = field(default_factory=list)
    fixed_simulations: list[SimulationResult] = field(default_factory=list)
    charge_checks: list[dict] = field(default_factory=list)
    solve_time_s: float = 0.0
    tightened: int = 0
    objective: str = "time"
    latest_arrival_s: float | None = None
    #: the Lagrangian weight of the energy objective (0: least time) [s/Wh]
    energy_weight_s_per_wh: float = 0.0
    #: the time-energy trade-off (DP plans), one dict per point
    front: list[dict] = field(default_factory=list)

    FILES: ClassVar[tuple[str, ...]] = ("plan.csv", "timeseries.csv", "summary.json")

    # ---------------------------------------------------------------- data
    def plan_table(self, it: Itinerary | None = None) -> pd.DataFrame:
        """One row per stop: position, arrival and departure SOC, charge minutes, the
        next leg's cruise speed, mean speed and time."""
        it = it or self.plan
        rows = []
        for i, st in enumerate(self.stops):
            row = {
                "stop": st.name,
                "position_km": round(m_to_km(st.position_m), 3),
                "charger_kw": round(w_to_kw(st.charger.max_power_w), 1) if st.charger else math.nan,
                "stops_here": bool(it.stopped[i]),
                "arrival_soc": round(float(it.arrival_soc[i]), 5),
            }
            if i < len(self.legs):
                leg = self.legs[i]
                km = m_to_km(leg.end_m - leg.start_m)
                row.update(
                    departure_soc=round(float(it.departure_soc[i]), 5),
                    charge_min=round(float(it.charge_s[i]) / 60.0, 3),
                    overhead_min=round(float(it.overhead_s[i]) / 60.0, 3),
                    next_leg_km=round(km, 3),
                    cruise_kmh=round(float(mps_to_kmh(it.cruise_mps[i])), 2),
                    leg_time_min=round(float(it.leg_time_s[i]) / 60.0, 3),
                    leg_mean_kmh=round(km / (float(it.leg_time_s[i]) / 3600.0), 2),
                    leg_energy_kwh=round(wh_to_kwh(float(it.leg_energy_wh[i])), 3),
                )
            rows.append(row)
        return pd.DataFrame(rows)

    def charge_checks_at(self, i: int) -> float:
        """Energy drawn from the charger at stop ``i`` by the plan [kWh] (0: no charge)."""
        name = self.stops[i].name
        return sum(wh_to_kwh(c["integrated_wh"]) for c in self.charge_checks if c["stop"] == name)

    def timeseries(self) -> pd.DataFrame:
        """The re-simulated plan, stretches joined with the charging between them: trip
        time, position along the route, speed, SOC, battery power, and the activity."""
        parts, t0, it = [], 0.0, self.plan
        stretches = it.stretches() if it is not None else []
        for (first, last), sim in zip(stretches, self.simulations, strict=True):
            ts = sim.timeseries
            parts.append(
                pd.DataFrame(
                    {
                        "trip_time_s": t0 + ts["time_s"].to_numpy(),
                        "position_m": self.stops[first].position_m + ts["distance_m"].to_numpy(),
                        "speed_mps": ts["speed_mps"].to_numpy(),
                        "soc": ts["soc"].to_numpy(),
                        "battery_power_w": ts["battery_power_w"].to_numpy(),
                        "activity": "driving",
                    }
                )
            )
            t0 += float(ts["time_s"].iloc[-1])
            if last < len(self.legs):  # a stop follows: its overhead, then the charge
                ovh, chg = float(it.overhead_s[last]), float(it.charge_s[last])
                a, b = float(ts["soc"].iloc[-1]), float(it.departure_soc[last])
                parts.append(
                    pd.DataFrame(
                        {
                            "trip_time_s": [t0, t0 + ovh, t0 + ovh, t0 + ovh + chg],
                            "position_m": [self.stops[last].position_m] * 4,
                            "speed_mps": [0.0] * 4,
                            "soc": [a, a, a, b],
                            "battery_power_w": [0.0, 0.0, math.nan, math.nan],
                            "activity": ["stop overhead", "stop overhead", "charging", "charging"],
                        }
                    )
                )
                t0 += ovh + chg
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()

    def summary(self) -> dict:
        def brief(it: Itinerary | None):
            if it is None:
                return None
            return {
                "total_time_s": it.total_time_s,
                "driving_s": float(it.leg_time_s.sum()),
                "charging_s": float(it.charge_s.sum()),
                "overhead_s": float(it.overhead_s.sum()),
                "charging_stops": it.stops_made,
                "arrival_soc": float(it.arrival_soc[-1]),
                "driving_energy_wh": it.energy_wh,
            }

        plan = brief(self.plan) if self.plan is not None else None
        s = {
            "success": self.success,
            "message": self.message,
            "vehicle": self.vehicle.name,
            "route": self.route.name,
            "route_synthetic": self.route.synthetic,
            "distance_m": self.route.length_m,
            "initial_soc": self.initial_soc,
            "reserve_soc": self.reserve_soc,
            "max_charge_soc": self.max_charge_soc,
            "max_speed_mps": self.max_speed_mps,
            "objective": self.objective,
            "latest_arrival_s": self.latest_arrival_s,
            "energy_weight_s_per_wh": self.energy_weight_s_per_wh,
            "plan": plan,
            "dp_bound_total_time_s": self.dp.total_time_s if self.dp is not None else None,
            "dp_bound_energy_wh": self.dp.energy_wh if self.dp is not None else None,
            "time_energy_front": self.front,
            "rule_planner": brief(self.rule),
            "fixed_cruise_100kmh": brief(self.fixed),
            "fixed_cruise_kmh": self.fixed_cruise_kmh,
            "saving_vs_rule_s": (
                self.rule.total_time_s - self.plan.total_time_s
                if self.rule is not None and self.plan is not None
                else None
            ),
            "resimulated_min_soc": (
                min(float(s.timeseries["soc"].min()) for s in self.simulations)
                if self.simulations
                else None
            ),
            "resimulated_arrival_soc": (
                float(self.simulations[-1].summary["final_soc"]) if self.simulations else None
            ),
            "charge_checks": self.charge_checks,
            "tightened": self.tightened,
            "solve_time_s": self.solve_time_s,
        }
        return clean(s)

    def files(self) -> dict[str, str]:
        from evplan.io import to_json

        out = {}
        if self.plan is not None and self.success:
            out["plan.csv"] = self.plan_table().to_csv(index=False)
            out["timeseries.csv"] = self.timeseries().to_csv(index=False)
        out["summary.json"] = to_json(self.summary())
        return out

    def report(self) -> str:
        """A few lines for the console."""
        if self.plan is None:
            return f"trip {self.route.name}: {self.message}"
        p = self.plan

        hm = _hm
        kwh = wh_to_kwh(p.energy_wh)
        goal = "least time" if self.objective == "time" else "least energy"
        if self.latest_arrival_s is not None:
            goal += f", arriving within {hm(self.latest_arrival_s)}"
        lines = [
            f"trip {self.route.name} ({m_to_km(self.route.length_m):.0f} km) for "
            f"{self.vehicle.name} ({goal}): {hm(p.total_time_s)} = {p.total_time_s / 60:.1f} "
            f"min (driving {p.leg_time_s.sum() / 60:.1f}, charging {p.charge_s.sum() / 60:.1f} "
            f"at {_count(p.stops_made, 'stop')}, stop overhead {p.overhead_s.sum() / 60:.1f}); "
            f"driving energy {kwh:.1f} kWh; arrival SOC {p.arrival_soc[-1] * 100:.1f} %",
        ]
        for i, st in enumerate(self.stops[1:-1], start=1):
            if p.charge_s[i] > 0:
                lines.append(
                    f"  charge at {st.name} ({m_to_km(st.position_m):.0f} km): "
                    f"{p.arrival_soc[i] * 100:.0f} -> {p.departure_soc[i] * 100:.0f} % in "
                    f"{p.charge_s[i] / 60:.1f} min"
                )
        d = self.dp
        lines.append(
            f"dynamic-program plan (on its grid of speeds and charge levels; the plan "
            f"refines it): {hm(d.total_time_s)}, "
            f"{wh_to_kwh(d.energy_wh):.1f} kWh"
        )
        fixed = f"fixed {self.fixed_cruise_kmh:.0f} km/h"
        for name, it in (("rule planner", self.rule), (fixed, self.fixed)):
            if it is None:
                lines.append(f"{name}: cannot finish the trip")
                continue
            dt = (it.total_time_s - p.total_time_s) / 60
            de = wh_to_kwh(it.energy_wh - p.energy_wh)
            lines.append(
                f"{name}: {hm(it.total_time_s)}, {wh_to_kwh(it.energy_wh):.1f} kWh "
                f"({_count(it.stops_made, 'stop')}): the plan arrives {abs(dt):.1f} min "
                f"{'sooner' if dt >= 0 else 'later'} and uses {abs(de):.1f} kWh "
                f"{'less' if de >= 0 else 'more'}"
            )
        return "\n".join(lines)


def _stops_of(route: Route) -> list[Stop]:
    return [
        Stop("start", 0.0),
        *(Stop(ch.label(), ch.position_m, ch) for ch in route.chargers),
        Stop("destination", route.length_m),
    ]


def _rule_plan(stops, legs, charges, soc0, reserve, max_charge, target, cruise_k):
    """Drive at one tabulated speed per leg; at a charger stop only if the next stop is
    out of reach with the reserve, and charge to ``target`` (``None``: just what the next
    leg needs), more if that is not enough. None when it cannot finish."""
    grid = np.linspace(0.0, 1.0, 2001)
    n = len(legs)
    stopped, dep, speeds = [True], [soc0], []
    soc = soc0
    for i, leg in enumerate(legs):
        k = cruise_k(leg)
        if not leg.feasible[k]:
            return None
        v = float(leg.speeds_mps[k])
        speeds.append(v)
        end = i == n - 1

        def need(stop_start, leg=leg, k=k, end=end):
            """The least departure SOC that keeps the reserve on the way and on arrival."""
            ds, de = leg.stop_drop[k]
            drop = np.interp(grid, leg.start_soc, leg.soc_drop[k]) + stop_start * ds + end * de
            peak = np.interp(grid, leg.start_soc, leg.peak_drop[k]) + stop_start * max(ds, 0.0)
            ok = grid - np.maximum(drop, peak) >= reserve
            return float(grid[int(np.argmax(ok))]) if ok.any() else math.inf

        if i > 0:
            if soc < need(False) - 1e-12:  # out of reach: stop here (arrival recomputed)
                if charges[i] is None:
                    return None
                stopped[-1] = True
                soc = _evaluate(stops, legs[:i], charges, soc0, stopped, dep, speeds[:-1])
                soc = soc.arrival_soc[-1]
                want = need(True)
                d = min(max(want, target) if target is not None else want, max_charge)
                if d < want - 1e-12 or not math.isfinite(want):
                    return None
                dep.append(d)
            else:
                dep.append(soc)
            stopped.append(False)
        else:
            stopped.append(False)
        _, drop, _ = leg.cost(v, dep[-1], bool(stopped[i]), end)
        soc = dep[-1] - drop
    stopped[-1] = True
    it = _evaluate(stops, legs, charges, soc0, stopped, dep, speeds)
    return it if _feasible(it, legs, reserve, np.zeros(n)) else None


def _count(n: int, noun: str) -> str:
    """``1 stop``, ``2 stops``."""
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _hm(seconds: float) -> str:
    h, m = divmod(round(seconds / 60), 60)
    return f"{h} h {m:02d} min"


def _energy_weight(args, margins, t_max: float):
    """The weight λ [s/Wh] of the Lagrangian time + λ·energy whose DP plan uses the least
    energy and still arrives by ``t_max`` (bisection: the plan's time grows with λ),
    with that plan."""
    stops, legs, charges, soc0 = args[:4]

    def time_of(lam):
        out = _dp(*args, margins, lam)
        if not math.isfinite(out[0]):
            return math.inf, out
        it = _evaluate(stops, legs, charges, soc0, *out[1:])
        return it.total_time_s, out

    lo, best = 0.0, _dp(*args, margins, 0.0)
    hi = 0.01
    while time_of(hi)[0] <= t_max and hi < 1e3:  # widen until the plan is too slow
        lo, hi = hi, 4 * hi
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        t, out = time_of(mid)
        if t <= t_max:
            lo, best = mid, out
        else:
            hi = mid
    if lo == 0.0:
        best = _dp(*args, margins, 0.0)
    return lo, best


def _front(args, margins, lam_max: float) -> list[dict]:
    """The time-energy trade-off: the DP's plans of time + λ·energy for λ from 0 to
    beyond ``lam_max`` (each the least-energy plan for its own arrival time)."""
    stops, legs, charges, soc0 = args[:4]
    lams = sorted({0.0, lam_max, *np.geomspace(0.005, 2.0, 6)})
    out, seen = [], set()
    for lam in lams:
        total, stopped, deps, cruise = _dp(*args, margins, lam)
        if not math.isfinite(total):
            continue
        it = _evaluate(stops, legs, charges, soc0, stopped, deps, cruise)
        key = (round(it.total_time_s), round(it.energy_wh))
        if key in seen:
            continue
        seen.add(key)
        out.append(
            {
                "weight_s_per_wh": float(lam),
                "total_time_s": it.total_time_s,
                "energy_wh": it.energy_wh,
                "charging_stops": it.stops_made,
            }
        )
    return out


def _resimulate(vehicle, route, stops, it: Itinerary | None) -> list[SimulationResult]:
    """Every stretch between stops of an itinerary simulated from its departure SOC (the
    legs joined at their cruise speeds, at rest only where the car stops)."""
    if it is None:
        return []
    out = []
    for first, last in it.stretches():
        caps = [
            (stops[i].position_m, stops[i + 1].position_m, float(it.cruise_mps[i]))
            for i in range(first, last)
        ]
        cycle = drive(route, stops[first].position_m, stops[last].position_m, caps)
        out.append(_run(vehicle, cycle, it.departure_soc[first]))
    return out


def _unreachable(stops, legs, charges, soc0, reserve, max_charge) -> str:
    """Which leg no plan can drive: the first whose least SOC need (at its slowest speed,
    stopping at both ends) exceeds what the stop before it can give."""
    have = soc0
    for i, leg in enumerate(legs):
        have = max_charge if charges[i] is not None else have
        k = int(np.argmin(np.where(leg.feasible, leg.speeds_mps, np.inf)))
        if not leg.feasible[k]:
            use = math.inf
        else:
            _, drop, peak = leg.cost(float(leg.speeds_mps[k]), have, True, True)
            use = max(drop, peak)
        if have - use < reserve - 1e-9:
            return (
                f"leg {i + 1} ({stops[i].name} at {m_to_km(leg.start_m):.0f} km to "
                f"{stops[i + 1].name} at {m_to_km(leg.end_m):.0f} km) is out of reach: even at "
                f"{mps_to_kmh(leg.speeds_mps.min()):.0f} km/h, leaving with {have * 100:.0f} % "
                f"SOC it would arrive below the {reserve * 100:.0f} % reserve"
            )
        have -= use
    return "no charging plan reaches the destination with the reserve"


def plan_trip(
    vehicle: Vehicle | str,
    route: Route | str,
    *,
    reserve_soc: float | None = None,
    max_charge_soc: float | None = None,
    initial_soc: float | None = None,
    max_speed_kmh: float | None = None,
    objective: str = "time",
    latest_arrival_s: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> TripPlanResult:
    """Plan a trip across charges (see the module docstring).

    Parameters
    ----------
    vehicle : Vehicle or str
        With a ``[charging]`` table.
    route : Route or str
        With ``[[charger]]`` entries (none are needed when the battery suffices).
    reserve_soc : float, optional
        SOC kept on arrival at every charger and at the destination [-] (default
        :data:`DEFAULT_RESERVE_SOC`, or the battery's ``min_soc`` when higher).
    max_charge_soc : float, optional
        The highest SOC a stop charges to [-] (default :data:`DEFAULT_MAX_CHARGE_SOC`,
        or the battery's ``max_soc`` when lower).
    initial_soc : float, optional
        SOC at the start (default: the vehicle's ``initial_soc``) [-].
    max_speed_kmh : float, optional
        The driver's maximum speed (default: the posted limits) [km/h].
    objective : {"time", "energy"}
        The least total time (default), or the least driving energy at the battery
        terminals that arrives by ``latest_arrival_s`` (required then).
    latest_arrival_s : float, optional
        The latest arrival, as the trip's total time (driving, charging, overheads) [s].
    progress : callable, optional
        Called with a short line per phase of the planning.

    Raises
    ------
    InfeasibleError
        No charging plan reaches the destination (the message names the leg), or none
        arrives by ``latest_arrival_s``.
    """
    from evplan.ocp.inputs import as_route, as_vehicle

    t_start = time.perf_counter()
    vehicle, route = as_vehicle(vehicle), as_route(route)
    if vehicle.charging is None:
        raise InputError(
            "the vehicle has no [charging] table: add dc_soc and dc_power_w (the DC power it "
            "accepts against SOC) to plan charging stops",
            source=vehicle.name,
        )
    if objective not in ("time", "energy"):
        raise InputError(
            f"objective must be 'time' or 'energy', got {objective!r}", source="objective"
        )
    t_max = None
    if latest_arrival_s is not None:
        t_max = number(latest_arrival_s, "latest_arrival_s", lo=0.0, lo_open=True, hi=30 * 86400.0)
    elif objective == "energy":
        raise InputError(
            "the least-energy plan needs a latest arrival (latest_arrival_s): without one "
            "the slowest drive wins",
            source="latest_arrival_s",
        )
    b = vehicle.battery
    if reserve_soc is None:  # the defaults within the battery's own window
        reserve_soc = max(DEFAULT_RESERVE_SOC, b.min_soc)
    if max_charge_soc is None:
        max_charge_soc = min(DEFAULT_MAX_CHARGE_SOC, b.max_soc)
    reserve = number(reserve_soc, "reserve_soc", lo=b.min_soc, hi=0.9)
    max_charge = number(max_charge_soc, "max_charge_soc", lo=reserve, lo_open=True, hi=b.max_soc)
    soc0 = number(
        b.initial_soc if initial_soc is None else initial_soc,
        "initial_soc",
        lo=reserve,
        hi=b.max_soc,
    )
    top = max([v for _, _, v in route.limits] + [route.default_limit_mps])
    v_max = top
    if max_speed_kmh is not None:
        v_max = kmh_to_mps(number(max_speed_kmh, "max_speed_kmh", lo=30.0, hi=250.0, unit="km/h"))
    speeds = sorted({min(kmh_to_mps(k), v_max) for k in CRUISE_SPEEDS_KMH} | {min(v_max, top)})
    speeds = np.array(speeds)
    say = progress or (lambda _m: None)
    stops = _stops_of(route)
    say(f"tabulating {len(stops) - 1} legs at {speeds.size} cruise speeds")
    legs = leg_tables(vehicle, route, [s.position_m for s in stops], speeds)
    charges = [charge_time_table(vehicle, s.charger) if s.charger else None for s in stops[:-1]]
    k_limit = lambda leg: int(np.argmax(np.where(leg.feasible, leg.speeds_mps, -1)))  # noqa: E731
    # the fixed cruise: the tabulated speed nearest FIXED_CRUISE_KMH (the cap, below it)
    v_fixed = float(speeds[np.argmin(np.abs(speeds - kmh_to_mps(FIXED_CRUISE_KMH)))])
    k_fixed = lambda leg: int(np.argmin(np.abs(leg.speeds_mps - v_fixed)))  # noqa: E731
    rule = _rule_plan(stops, legs, charges, soc0, reserve, max_charge, RULE_CHARGE_SOC, k_limit)
    fixed = _rule_plan(stops, legs, charges, soc0, reserve, max_charge, None, k_fixed)
    say("dynamic program over chargers, SOC and cruise speeds")
    margins = np.zeros(len(legs))
    args = (stops, legs, charges, soc0, reserve, max_charge)
    dp_total, stopped, deps, cruise = _dp(*args, margins)
    if not math.isfinite(dp_total):
        raise InfeasibleError(_unreachable(*args))
    fastest = _evaluate(stops, legs, charges, soc0, stopped, deps, cruise)
    if t_max is not None and fastest.total_time_s > t_max:
        # the grid's fastest is late; its continuous refinement (the least-time plan) may
        # still arrive in time (Zoe on long_highway: 6.0045 h refined, 6.0156 h on the grid)
        d2, c2 = _refine(args, stopped, deps, cruise, float(speeds.min()), margins)
        fastest = _evaluate(stops, legs, charges, soc0, stopped, d2, c2)
    if t_max is not None and fastest.total_time_s > t_max:
        raise InfeasibleError(
            f"no plan arrives by the latest arrival ({_hm(t_max)}, {t_max / 3600:.4f} h): "
            f"the fastest takes {_hm(fastest.total_time_s)} "
            f"({fastest.total_time_s / 3600:.4f} h)"
        )
    lam = 0.0
    if objective == "energy":
        say("searching the time-energy trade-off for the latest arrival")
        lam, (dp_total, stopped, deps, cruise) = _energy_weight(args, margins, t_max)
    front = _front(args, margins, lam)
    dp_plan = _evaluate(stops, legs, charges, soc0, stopped, deps, cruise)
    tightened = 0
    while True:  # re-simulate; a stretch below the reserve gets a margin, and again
        d2, c2 = _refine(args, stopped, deps, cruise, float(speeds.min()), margins, lam, t_max)
        plan = _evaluate(stops, legs, charges, soc0, stopped, d2, c2)
        say(f"re-simulating the plan ({_count(plan.stops_made, 'charging stop')})")
        sims = _resimulate(vehicle, route, stops, plan)
        short = [reserve - float(s.timeseries["soc"].min()) for s in sims]
        if max(short) <= 1e-6 or tightened >= MAX_TIGHTENINGS:
            break
        for (first, last), sh in zip(plan.stretches(), short, strict=True):
            if sh > 1e-6:
                margins[first:last] += sh + 1e-4
        tightened += 1
        total, stopped2, deps2, cruise2 = _dp(*args, margins, lam)
        if not math.isfinite(total):
            break
        stopped, deps, cruise = stopped2, deps2, cruise2
    success = max(short) <= 1e-6
    checks = []
    for i, st in enumerate(stops[:-1]):
        if st.charger is not None and plan.charge_s[i] > 0:
            a, d = float(plan.arrival_soc[i]), float(plan.departure_soc[i])
            t_int, e_int = integrate_charge(vehicle, st.charger, a, d)
            checks.append(
                {
                    "stop": st.name,
                    "from_soc": a,
                    "to_soc": d,
                    "table_s": float(plan.charge_s[i]),
                    "integrated_s": t_int,
                    "table_wh": charges[i].energy_wh(a, d),
                    "integrated_wh": e_int,
                }
            )
    msg = ""
    if not success:
        worst = int(np.argmax(short))
        first, last = plan.stretches()[worst]
        msg = (
            f"the re-simulated plan falls {max(short) * 100:.2f} %-pt below the reserve "
            f"between {stops[first].name} and {stops[last].name} after {tightened} tightenings"
        )
    elif t_max is not None and plan.total_time_s > t_max + 1e-6:  # never a late success
        success = False
        msg = (
            f"the plan arrives at {_hm(plan.total_time_s)} ({plan.total_time_s / 3600:.4f} h), "
            f"after the latest arrival ({t_max / 3600:.4f} h)"
        )
    return TripPlanResult(
        success=success,
        message=msg,
        vehicle=vehicle,
        route=route,
        reserve_soc=reserve,
        max_charge_soc=max_charge,
        initial_soc=soc0,
        max_speed_mps=float(min(v_max, top)),
        stops=stops,
        legs=legs,
        plan=plan,
        dp=dp_plan,
        dp_total_s=dp_plan.total_time_s,
        rule=rule,
        fixed=fixed,
        fixed_cruise_kmh=float(mps_to_kmh(v_fixed)),
        simulations=sims,
        rule_simulations=_resimulate(vehicle, route, stops, rule),
        fixed_simulations=_resimulate(vehicle, route, stops, fixed),
        charge_checks=checks,
        solve_time_s=time.perf_counter() - t_start,
        tightened=tightened,
        objective=objective,
        latest_arrival_s=t_max,
        energy_weight_s_per_wh=lam,
        front=front,
    )


__all__ = ["TripPlanResult", "drive", "plan_trip"]
