"""Trips across charges: where to charge, how long, and how fast to drive (``evplan trip``).

A long route has DC chargers (``[[charger]]``) and the vehicle a DC charging curve
(``[charging]``). The plan chooses, as one problem, which chargers to stop at, the SOC to
charge to at each, and a cruise speed for every leg between stops, to arrive soonest:

* **Legs on the vehicle model.** A leg's drive at cruise speed ``v`` is the rule driver's
  (:func:`leg_drive`: the posted limit capped at ``v``, a typical driver's accelerations,
  at rest at both ends), simulated with :func:`evplan.simulate` on the route's elevation:
  its time and SOC drop at each speed of :data:`CRUISE_SPEEDS_KMH` are the leg's table.
  The legs run on a 10-m grid (a cruise speed, not a 15-m OCP: the difference on a leg
  is stated in ``docs/trip_planning.md``).
* **Charging on the battery model.** The time to charge from one SOC to another at a
  charger is the integral of ``dt = dSOC / rate(SOC)``, the rate from the catalogue's
  battery Function at the power the charger and the car's curve allow
  (:func:`charge_time_table`).
* **A dynamic program bounds the plan.** Over (stop, SOC on a :data:`SOC_STEP` grid):
  at each charger skip it or charge to any grid SOC up to the charge limit; then drive
  the next leg at any tabulated speed. Arrival SOCs are rounded *down* to the grid, so
  every DP plan is feasible, and the DP's optimum is exact for its grid and speed set.
* **The plan** refines the DP's choice of chargers continuously (a small NLP in the
  cruise speed of every leg and the SOC charged to at every stop, the tables
  interpolated): it is never slower than the DP's plan it starts from.
* **Every plan is re-simulated**, leg by leg from its planned departure SOC: the SOC
  never goes below the reserve (else the plan is tightened by the shortfall and solved
  again), and each charge is integrated in time to check the table.

Baselines on the same route and tables: the rule planner (drive at the limits, stop only
when the next charger or the destination is out of reach, charge to 80 %) and a fixed
cruise at 100 km/h charging only what the next leg needs.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.errors import InfeasibleError, InputError
from evplan.model.equations import BATTERY_OUTPUTS, model_functions
from evplan.model.params import Vehicle
from evplan.model.simulate import SimulationResult, simulate
from evplan.routes.route import Charger, Route
from evplan.units import kmh_to_mps, m_to_km, mps_to_kmh, w_to_kw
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


# ------------------------------------------------------------------------- the legs
def leg_drive(route: Route, start_m: float, end_m: float, cruise_mps: float) -> DriveCycle:
    """The drive of one leg at a cruise speed: the posted limit capped at
    ``cruise_mps``, accelerating and braking at :data:`LEG_ACCELERATION_MPS2`, at rest at
    both ends, on the route's elevation; built on a :data:`LEG_GRID_M` grid in closed form
    (the forward and backward passes are cumulative minima of ``v² ∓ 2as``)."""
    n = max(2, math.ceil((end_m - start_m) / LEG_GRID_M) + 1)
    s = np.linspace(start_m, end_m, n)
    cap = np.minimum(route.limit_at(s), cruise_mps) ** 2
    cap[[0, -1]] = 0.0
    a, d = 2 * LEG_ACCELERATION_MPS2, 2 * LEG_DECELERATION_MPS2
    u = np.minimum(cap, a * s + np.minimum.accumulate(cap - a * s))
    u = np.minimum(u, -d * s + np.minimum.accumulate((u + d * s)[::-1])[::-1])
    v = np.sqrt(np.maximum(u, 0.0))
    dt = 2 * np.diff(s) / np.maximum(v[1:] + v[:-1], 1e-9)
    elevation = None
    if len(route.elevation_m) > 1:
        elevation = np.interp(s, route.elevation_distance_m, route.elevation_m)
    return DriveCycle(
        name=f"{route.name}_{m_to_km(start_m):.0f}-{m_to_km(end_m):.0f}km",
        time_s=np.r_[0.0, np.cumsum(dt)],
        speed_mps=v,
        elevation_m=elevation,
        provenance=(
            f"leg {m_to_km(start_m):.1f}-{m_to_km(end_m):.1f} km of route {route.name} at "
            f"up to {mps_to_kmh(cruise_mps):.0f} km/h"
        ),
    )


def _run(vehicle: Vehicle, cycle: DriveCycle, soc0: float) -> SimulationResult:
    return simulate(vehicle.replace(**{"battery.initial_soc": soc0}), cycle)


@dataclass(frozen=True)
class LegTable:
    """One leg's time at each cruise speed, and its SOC use at each cruise speed and
    departure SOC (simulated from each of :attr:`start_soc`: a lower SOC has a lower OCV,
    so the same energy takes more charge). Drops are linear in the departure SOC between
    the simulated starts; a start that depletes the battery is a drop of 2 (unreachable).
    """

    start_m: float
    end_m: float
    speeds_mps: np.ndarray  # (K,)
    time_s: np.ndarray  # (K,)
    start_soc: np.ndarray  # (S,), ascending
    soc_drop: np.ndarray  # (K, S): start SOC − arrival SOC
    peak_drop: np.ndarray  # (K, S): the most the SOC falls below its start on the way
    energy_wh: np.ndarray  # (K,) at the battery terminals, from the highest start

    def drop(self, k: int, soc) -> np.ndarray:
        return np.interp(soc, self.start_soc, self.soc_drop[k])

    def peak(self, k: int, soc) -> np.ndarray:
        return np.interp(soc, self.start_soc, self.peak_drop[k])

    def at(self, v: float, soc: float) -> tuple[float, float, float]:
        """Time, SOC drop and peak drop at cruise speed ``v`` leaving with ``soc``
        (linear in both)."""
        ok = np.isfinite(self.time_s)
        sp = self.speeds_mps[ok]
        t = float(np.interp(v, sp, self.time_s[ok]))
        col = [float(self.drop(k, soc)) for k in np.flatnonzero(ok)]
        pk = [float(self.peak(k, soc)) for k in np.flatnonzero(ok)]
        return t, float(np.interp(v, sp, col)), float(np.interp(v, sp, pk))


def leg_tables(vehicle: Vehicle, route: Route, stops_m: list[float], speeds_mps) -> list[LegTable]:
    """The table of every leg between consecutive stop positions."""
    b = vehicle.battery
    starts = np.linspace(min(b.min_soc + 0.2, b.max_soc), b.max_soc, 3)
    out = []
    for a, e in itertools.pairwise(stops_m):
        times, energies = [], []
        drops = np.full((len(speeds_mps), starts.size), 2.0)
        peaks = np.full((len(speeds_mps), starts.size), 2.0)
        for k, v in enumerate(speeds_mps):
            cycle = leg_drive(route, a, e, v)
            t_k, e_k = math.inf, math.inf
            for j, soc0 in enumerate(starts):
                r = _run(vehicle, cycle, soc0)
                if r.summary["depleted"]:
                    continue
                soc = r.timeseries["soc"].to_numpy()
                drops[k, j], peaks[k, j] = r.summary["soc_drop"], float(soc[0] - soc.min())
                t_k, e_k = r.summary["duration_s"], r.summary["battery_energy_wh"]
            times.append(t_k)
            energies.append(e_k)
        out.append(
            LegTable(
                a,
                e,
                np.asarray(speeds_mps, float),
                np.array(times),
                starts,
                drops,
                peaks,
                np.array(energies),
            )
        )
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
    vehicle: Vehicle, charger: Charger, soc_from: float, soc_to: float, dt_s: float = 1.0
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
    """A plan: for every stop, the arrival SOC, the SOC it leaves with, the charging
    time and overhead there, and the cruise speed of the leg that follows."""

    arrival_soc: np.ndarray  # per stop (start: the initial SOC)
    departure_soc: np.ndarray  # per stop but the last
    charge_s: np.ndarray
    overhead_s: np.ndarray
    cruise_mps: np.ndarray  # per leg
    leg_time_s: np.ndarray

    @property
    def total_time_s(self) -> float:
        return float(self.leg_time_s.sum() + self.charge_s.sum() + self.overhead_s.sum())

    @property
    def stops_made(self) -> int:
        return int((self.charge_s > 0).sum())


def _evaluate(
    stops: list[Stop],
    legs: list[LegTable],
    charges: list[ChargeTable | None],
    soc0: float,
    departure: list[float],
    cruise: list[float],
) -> Itinerary:
    """The itinerary of given departure SOCs (per stop but the last) and cruise speeds."""
    arrival = [soc0]
    dep, chg, ovh, lt = [], [], [], []
    for i, leg in enumerate(legs):
        a = arrival[-1]
        d = max(departure[i], a)
        if charges[i] is None or d <= a + 1e-9:
            d, c, o = a, 0.0, 0.0
        else:
            c, o = charges[i].duration_s(a, d), stops[i].charger.overhead_s
        t, drop, _ = leg.at(cruise[i], d)
        dep.append(d)
        chg.append(c)
        ovh.append(o)
        lt.append(t)
        arrival.append(d - drop)
    return Itinerary(
        np.array(arrival),
        np.array(dep),
        np.array(chg),
        np.array(ovh),
        np.array(cruise),
        np.array(lt),
    )


def _dp(
    stops: list[Stop],
    legs: list[LegTable],
    charges: list[ChargeTable | None],
    soc0: float,
    reserve: float,
    max_charge: float,
    margins: np.ndarray,
) -> tuple[float, list[float], list[float]]:
    """The least total time over (stop, SOC grid) × the tabulated speeds; returns the
    time, the departure SOCs and the cruise speeds. Arrival SOCs round down to the grid;
    ``margins`` raise the reserve of single legs (after a re-simulation fell short)."""
    grid = np.round(np.arange(0.0, 1.0 + SOC_STEP / 2, SOC_STEP), 10)
    n = grid.size
    idx = np.arange(n)
    value = np.where(grid >= reserve + margins[-1] - 1e-12, 0.0, np.inf)  # at the destination
    choice_dep, choice_speed = [], []
    for i in range(len(legs) - 1, -1, -1):
        leg = legs[i]
        # W(d): leave stop i with SOC d, best speed on leg i
        best_w = np.full(n, np.inf)
        best_k = np.zeros(n, dtype=int)
        floor = reserve + margins[i]
        for k in range(leg.speeds_mps.size):
            t = leg.time_s[k]
            if not math.isfinite(t):
                continue
            arr = grid - leg.drop(k, grid)
            j = np.floor((arr + 1e-9) / SOC_STEP).astype(int)
            ok = (arr >= floor - 1e-12) & (grid - leg.peak(k, grid) >= floor - 1e-12) & (j >= 0)
            w = np.where(ok, t + value[np.clip(j, 0, n - 1)], np.inf)
            better = w < best_w
            best_w[better], best_k[better] = w[better], k
        # V(a): arrive at stop i with SOC a; charge to d ≥ a (at a charger) or not
        if charges[i] is not None:
            tau = np.interp(grid, charges[i].soc, charges[i].time_s)
            cost = np.where(grid <= max_charge + 1e-12, tau + best_w, np.inf)
            suffix = np.minimum.accumulate(cost[::-1])[::-1]
            arg = np.zeros(n, dtype=int)  # the argmin of the suffix
            m, a_best = np.inf, n - 1
            for q in range(n - 1, -1, -1):
                if cost[q] <= m:
                    m, a_best = cost[q], q
                arg[q] = a_best
            charged = stops[i].charger.overhead_s - tau + suffix
            use = charged < best_w - 1e-9
            v_i = np.where(use, charged, best_w)
            dep_i = np.where(use, arg, idx)
        else:
            v_i, dep_i = best_w, idx
        choice_dep.append(dep_i)
        choice_speed.append(best_k)
        value = v_i
    choice_dep.reverse()
    choice_speed.reverse()
    a = int(np.floor((soc0 + 1e-9) / SOC_STEP))
    total = float(value[a]) if a < n else math.inf
    if not math.isfinite(total):
        return total, [], []
    deps, speeds = [], []
    for i, leg in enumerate(legs):
        d = int(choice_dep[i][a])
        k = int(choice_speed[i][d])
        deps.append(float(grid[d]))
        speeds.append(float(leg.speeds_mps[k]))
        arr = grid[d] - float(leg.drop(k, grid[d]))
        a = int(np.floor((arr + 1e-9) / SOC_STEP))
    deps[0] = soc0  # the start has no charger: it leaves with its own SOC (≥ the grid's)
    return total, deps, speeds


def _refine(
    stops, legs, charges, soc0, reserve, max_charge, deps, speeds, v_lo, v_hi, margins
) -> tuple[list[float], list[float]]:
    """The DP's plan refined continuously: cruise speeds per leg and charge targets at
    the chargers it stops at (IPOPT on interpolated tables), never slower than the start."""
    import casadi as ca

    n = len(legs)
    start = _evaluate(stops, legs, charges, soc0, deps, speeds)
    used = [start.charge_s[i] > 0 for i in range(n)]
    opti = ca.Opti()
    v = opti.variable(n)
    d = opti.variable(n)
    total = 0
    soc = soc0
    for i, leg in enumerate(legs):
        ok = np.isfinite(leg.time_s)
        sp = leg.speeds_mps[ok]
        grid2 = [sp, leg.start_soc]  # (speed, departure SOC); values in Fortran order
        lut = {
            "time_s": ca.interpolant(f"t{i}", "linear", [sp], leg.time_s[ok]),
            "soc_drop": ca.interpolant(
                f"drop{i}", "linear", grid2, leg.soc_drop[ok].ravel(order="F")
            ),
            "peak_drop": ca.interpolant(
                f"peak{i}", "linear", grid2, leg.peak_drop[ok].ravel(order="F")
            ),
        }
        opti.subject_to(opti.bounded(max(v_lo, sp.min()), v[i], min(v_hi[i], sp.max())))
        if used[i]:
            ct = charges[i]
            tau = ca.interpolant(f"tau{i}", "linear", [ct.soc], ct.time_s)
            opti.subject_to(opti.bounded(soc, d[i], max_charge))
            total += tau(d[i]) - tau(soc) + stops[i].charger.overhead_s
            soc_dep = d[i]
        else:
            opti.subject_to(d[i] == soc)
            soc_dep = soc
        total += lut["time_s"](v[i])
        at = ca.vertcat(v[i], soc_dep)
        opti.subject_to(soc_dep - lut["peak_drop"](at) >= reserve + margins[i])
        soc = soc_dep - lut["soc_drop"](at)
        opti.subject_to(soc >= reserve + margins[i])
    opti.minimize(total)
    opti.set_initial(v, np.clip(speeds, v_lo, v_hi))
    opti.set_initial(d, [max(a, b) for a, b in zip(start.departure_soc, deps, strict=True)])
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": 500})
    try:
        sol = opti.solve()
        vv, dd = np.atleast_1d(sol.value(v)), np.atleast_1d(sol.value(d))
    except RuntimeError:  # the DP's plan stands
        return deps, speeds
    refined = _evaluate(stops, legs, charges, soc0, list(dd), list(vv))
    if refined.total_time_s <= start.total_time_s and _feasible(refined, legs, reserve, margins):
        return list(dd), list(vv)
    return deps, speeds


def _feasible(it: Itinerary, legs, reserve, margins) -> bool:
    for i, leg in enumerate(legs):
        _, _, peak = leg.at(it.cruise_mps[i], it.departure_soc[i])
        if it.departure_soc[i] - peak < reserve + margins[i] - 1e-9:
            return False
        if it.arrival_soc[i + 1] < reserve + margins[i] - 1e-9:
            return False
    return True


@dataclass
class TripPlanResult:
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
        The plan's legs re-simulated from their planned departure SOCs.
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
    charge_checks: list[dict] = field(default_factory=list)
    solve_time_s: float = 0.0
    tightened: int = 0

    FILES = ("plan.csv", "timeseries.csv", "summary.json")

    # ---------------------------------------------------------------- data
    def plan_table(self, it: Itinerary | None = None) -> pd.DataFrame:
        """One row per stop: position, arrival and departure SOC, charge minutes, the
        next leg's cruise speed, mean speed and time."""
        it = it or self.plan
        rows = []
        for i, st in enumerate(self.stops):
            row = {
                "stop": st.name,
                "position_km": m_to_km(st.position_m),
                "charger_kw": w_to_kw(st.charger.max_power_w) if st.charger else math.nan,
                "arrival_soc": float(it.arrival_soc[i]),
            }
            if i < len(self.legs):
                leg = self.legs[i]
                row.update(
                    departure_soc=float(it.departure_soc[i]),
                    charge_min=float(it.charge_s[i]) / 60.0,
                    overhead_min=float(it.overhead_s[i]) / 60.0,
                    next_leg_km=m_to_km(leg.end_m - leg.start_m),
                    cruise_kmh=float(mps_to_kmh(it.cruise_mps[i])),
                    leg_time_min=float(it.leg_time_s[i]) / 60.0,
                    leg_mean_kmh=float(mps_to_kmh((leg.end_m - leg.start_m) / it.leg_time_s[i])),
                )
            rows.append(row)
        return pd.DataFrame(rows)

    def timeseries(self) -> pd.DataFrame:
        """The re-simulated plan, legs joined with charging in between: trip time,
        distance along the route, speed, SOC, battery power, and what is happening."""
        parts, t0, it = [], 0.0, self.plan
        for i, sim in enumerate(self.simulations):
            ts = sim.timeseries
            parts.append(
                pd.DataFrame(
                    {
                        "trip_time_s": t0 + ts["time_s"].to_numpy(),
                        "position_m": self.legs[i].start_m + ts["distance_m"].to_numpy(),
                        "speed_mps": ts["speed_mps"].to_numpy(),
                        "soc": ts["soc"].to_numpy(),
                        "battery_power_w": ts["battery_power_w"].to_numpy(),
                        "activity": "driving",
                    }
                )
            )
            t0 += float(ts["time_s"].iloc[-1])
            nxt = i + 1  # the stop this leg arrives at; a charge there comes next
            stay = float(it.charge_s[nxt] + it.overhead_s[nxt]) if nxt < len(self.legs) else 0.0
            if stay > 0:
                parts.append(
                    pd.DataFrame(
                        {
                            "trip_time_s": [t0, t0 + stay],
                            "position_m": [self.legs[i].end_m] * 2,
                            "speed_mps": [0.0, 0.0],
                            "soc": [float(ts["soc"].iloc[-1]), float(it.departure_soc[nxt])],
                            "battery_power_w": [math.nan, math.nan],
                            "activity": "charging",
                        }
                    )
                )
                t0 += stay
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()

    def summary(self) -> dict:
        from evplan.ocp.result import clean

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
            "plan": plan,
            "dp_bound_total_time_s": self.dp_total_s,
            "rule_planner": brief(self.rule),
            "fixed_cruise_100kmh": brief(self.fixed),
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

        def hm(s):
            h, m = divmod(round(s / 60), 60)
            return f"{h} h {m:02d} min"

        lines = [
            f"trip {self.route.name} ({m_to_km(self.route.length_m):.0f} km) for "
            f"{self.vehicle.name}: {hm(p.total_time_s)} (driving {hm(p.leg_time_s.sum())}, "
            f"charging {hm(p.charge_s.sum())} at {p.stops_made} stops, overhead "
            f"{hm(p.overhead_s.sum())}); arrival SOC {p.arrival_soc[-1] * 100:.1f} %",
        ]
        for i, st in enumerate(self.stops[1:-1], start=1):
            if p.charge_s[i] > 0:
                lines.append(
                    f"  charge at {st.name} ({m_to_km(st.position_m):.0f} km): "
                    f"{p.arrival_soc[i] * 100:.0f} -> {p.departure_soc[i] * 100:.0f} % in "
                    f"{p.charge_s[i] / 60:.1f} min"
                )
        lines.append(f"dynamic-program bound: {hm(self.dp_total_s)}")
        for name, it in (("rule planner", self.rule), ("fixed 100 km/h", self.fixed)):
            if it is None:
                lines.append(f"{name}: cannot finish the trip")
            else:
                lines.append(
                    f"{name}: {hm(it.total_time_s)} ({it.stops_made} stops); the plan is "
                    f"{(it.total_time_s - p.total_time_s) / 60:.1f} min faster"
                )
        return "\n".join(lines)


def _stops_of(route: Route) -> list[Stop]:
    return [
        Stop("start", 0.0),
        *(Stop(ch.label(), ch.position_m, ch) for ch in route.chargers),
        Stop("destination", route.length_m),
    ]


def _rule_plan(
    stops, legs, charges, soc0, reserve, max_charge, target, cruise_k
) -> Itinerary | None:
    """Drive at one tabulated speed; at a charger, charge only if the next stop is out of
    reach with the reserve: to ``target`` (``None``: just what the next leg needs),
    more if that is not enough."""
    grid = np.linspace(0.0, 1.0, 2001)
    dep, speeds = [], []
    soc = soc0
    for i, leg in enumerate(legs):
        k = cruise_k(leg)
        if not math.isfinite(leg.time_s[k]):
            return None
        # the least departure SOC that keeps the reserve on the way and on arrival
        ok = (grid - leg.drop(k, grid) >= reserve) & (grid - leg.peak(k, grid) >= reserve)
        if not ok.any():
            return None
        need = float(grid[np.argmax(ok)])
        d = soc
        if soc < need - 1e-12:
            if charges[i] is None:
                return None
            d = min(max(need, target) if target is not None else need, max_charge)
            if d < need - 1e-12:
                return None
        dep.append(d)
        speeds.append(float(leg.speeds_mps[k]))
        soc = d - float(leg.drop(k, d))
    return _evaluate(stops, legs, charges, soc0, dep, speeds)


def plan_trip(
    vehicle: Vehicle | str,
    route: Route | str,
    *,
    reserve_soc: float = DEFAULT_RESERVE_SOC,
    max_charge_soc: float = DEFAULT_MAX_CHARGE_SOC,
    initial_soc: float | None = None,
    max_speed_kmh: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> TripPlanResult:
    """Plan a trip across charges (see the module docstring).

    Parameters
    ----------
    vehicle : Vehicle or str
        With a ``[charging]`` table.
    route : Route or str
        With ``[[charger]]`` entries (none are needed if one charge suffices).
    reserve_soc : float
        SOC kept on arrival at every charger and at the destination [-].
    max_charge_soc : float
        The highest SOC a stop charges to [-].
    initial_soc : float, optional
        SOC at the start (default: the vehicle's ``initial_soc``) [-].
    max_speed_kmh : float, optional
        The driver's maximum speed (default: the posted limits) [km/h].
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
    b = vehicle.battery
    reserve = number(reserve_soc, "reserve_soc", lo=b.min_soc, hi=0.9)
    max_charge = number(max_charge_soc, "max_charge_soc", lo=reserve, lo_open=True, hi=b.max_soc)
    soc0 = number(
        b.initial_soc if initial_soc is None else initial_soc,
        "initial_soc",
        lo=reserve,
        hi=b.max_soc,
    )
    top = max([v for _, _, v in route.limits] + [route.default_limit_mps])
    v_max = (
        top
        if max_speed_kmh is None
        else kmh_to_mps(number(max_speed_kmh, "max_speed_kmh", lo=30.0, hi=250.0, unit="km/h"))
    )
    speeds = sorted({min(kmh_to_mps(k), v_max) for k in CRUISE_SPEEDS_KMH} | {v_max})
    speeds = np.array([v for v in speeds if v <= v_max + 1e-9])
    say = progress or (lambda _m: None)
    stops = _stops_of(route)
    say(f"tabulating {len(stops) - 1} legs at {speeds.size} cruise speeds")
    legs = leg_tables(vehicle, route, [s.position_m for s in stops], speeds)
    charges = [charge_time_table(vehicle, s.charger) if s.charger else None for s in stops[:-1]]
    say("dynamic program over chargers and SOC")
    margins = np.zeros(len(legs))
    dp_total, deps, cruise = _dp(stops, legs, charges, soc0, reserve, max_charge, margins)
    k_limit = lambda leg: int(np.argmax(leg.speeds_mps))  # noqa: E731 - the top speed
    k_fixed = lambda leg: int(np.argmin(np.abs(leg.speeds_mps - kmh_to_mps(FIXED_CRUISE_KMH))))  # noqa: E731
    rule = _rule_plan(stops, legs, charges, soc0, reserve, max_charge, RULE_CHARGE_SOC, k_limit)
    fixed = _rule_plan(stops, legs, charges, soc0, reserve, max_charge, None, k_fixed)
    base = {
        "vehicle": vehicle,
        "route": route,
        "reserve_soc": reserve,
        "max_charge_soc": max_charge,
        "initial_soc": soc0,
        "max_speed_mps": float(v_max),
        "stops": stops,
        "legs": legs,
        "rule": rule,
        "fixed": fixed,
    }
    if not math.isfinite(dp_total):
        raise InfeasibleError(_unreachable(stops, legs, charges, soc0, reserve, max_charge))
    dp_plan = _evaluate(stops, legs, charges, soc0, deps, cruise)
    v_hi = [float(leg.speeds_mps[np.isfinite(leg.time_s)].max()) for leg in legs]
    tightened = 0
    for _ in range(4):  # re-simulate; tighten a leg that breaks the reserve, and again
        if tightened:
            total, deps, cruise = _dp(stops, legs, charges, soc0, reserve, max_charge, margins)
            if not math.isfinite(total):
                break
        d2, c2 = _refine(
            stops,
            legs,
            charges,
            soc0,
            reserve,
            max_charge,
            deps,
            cruise,
            speeds.min(),
            v_hi,
            margins,
        )
        plan = _evaluate(stops, legs, charges, soc0, d2, c2)
        sims = [
            _run(
                vehicle,
                leg_drive(route, leg.start_m, leg.end_m, plan.cruise_mps[i]),
                plan.departure_soc[i],
            )
            for i, leg in enumerate(legs)
        ]
        short = [reserve - float(s.timeseries["soc"].min()) for s in sims]
        if max(short) <= 1e-6:
            break
        for i, sh in enumerate(short):
            if sh > 1e-6:
                margins[i] += sh + 1e-4
        tightened += 1
    success = max(short) <= 1e-6
    checks = []
    for i, st in enumerate(stops[:-1]):
        if st.charger is not None and plan.charge_s[i] > 0:
            t_int, e_int = integrate_charge(
                vehicle, st.charger, plan.arrival_soc[i], plan.departure_soc[i]
            )
            checks.append(
                {
                    "stop": st.name,
                    "from_soc": float(plan.arrival_soc[i]),
                    "to_soc": float(plan.departure_soc[i]),
                    "table_s": float(plan.charge_s[i]),
                    "integrated_s": t_int,
                    "table_wh": charges[i].energy_wh(plan.arrival_soc[i], plan.departure_soc[i]),
                    "integrated_wh": e_int,
                }
            )
    msg = (
        ""
        if success
        else (
            f"the re-simulated plan falls {max(short) * 100:.2f} %-pt below the reserve on leg "
            f"{int(np.argmax(short)) + 1} after {tightened} tightenings"
        )
    )
    return TripPlanResult(
        success=success,
        message=msg,
        plan=plan,
        dp=dp_plan,
        dp_total_s=dp_total,
        simulations=sims,
        charge_checks=checks,
        solve_time_s=time.perf_counter() - t_start,
        tightened=tightened,
        **base,
    )


def _unreachable(stops, legs, charges, soc0, reserve, max_charge) -> str:
    """Which leg no plan can drive: the first whose least SOC need (at its slowest speed)
    exceeds what the stop before it can give."""
    have = soc0
    for i, leg in enumerate(legs):
        have = max_charge if charges[i] is not None else have
        k = int(np.argmin(leg.speeds_mps))
        use = max(float(leg.drop(k, have)), float(leg.peak(k, have)))
        if have - use < reserve - 1e-9:
            return (
                f"leg {i + 1} ({stops[i].name} at {m_to_km(leg.start_m):.0f} km to "
                f"{stops[i + 1].name} at {m_to_km(leg.end_m):.0f} km) is out of reach: even at "
                f"{mps_to_kmh(leg.speeds_mps[k]):.0f} km/h, leaving with {have * 100:.0f} % it "
                f"would arrive below the {reserve * 100:.0f} % reserve"
            )
        have -= float(leg.drop(k, have))
    return "no charging plan reaches the destination with the reserve"


__all__ = ["TripPlanResult", "leg_drive", "plan_trip"]
