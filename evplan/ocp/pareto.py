"""SOC drop against trip time: a Pareto front of same-stops plans on a cycle.

:func:`pareto` is the job (``evplan pareto``): the trip-time limits (by default from just
above the fastest trip to 1.3 x the cycle's duration), every limit solved on one NLP, each
warm-started from its neighbour, and the same-schedule optimum to mark on the front.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.errors import InputError
from evplan.io import to_json
from evplan.model.params import Vehicle
from evplan.model.simulate import simulate, weather
from evplan.ocp.cycles import optimize_cycle, trip_from_cycle
from evplan.ocp.inputs import as_cycle, as_vehicle, check_comfort
from evplan.ocp.problem import Solution, TripNLP, check_solver
from evplan.ocp.result import DEFAULT_COMFORT, OcpResult, PlanResult
from evplan.ocp.strategy import minimum_time, solve_trip
from evplan.ocp.trip import Comfort
from evplan.validate import number, positive

#: Most Pareto points one study solves.
MAX_POINTS = 200


def check_times(trip_times_s: Iterable[float]) -> list[float]:
    """Trip-time limits as sorted floats, or a located :class:`InputError`."""
    if isinstance(trip_times_s, str | bytes) or not isinstance(trip_times_s, Iterable):
        raise InputError("must be a list of times [s]", source="trip_times_s")
    raw = list(trip_times_s)
    if not raw:
        raise InputError("give at least one trip-time limit", source="trip_times_s")
    if len(raw) > MAX_POINTS:
        raise InputError(f"at most {MAX_POINTS} limits, got {len(raw)}", source="trip_times_s")
    return sorted(positive(t, "trip_times_s", unit="s") for t in raw)


def pareto_front(
    vehicle: Vehicle,
    cycle: DriveCycle,
    trip_times_s: Iterable[float],
    *,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "ipopt",
    progress: Callable[[str], None] | None = None,
) -> list[OcpResult]:
    """SOC drop versus trip-time limit (same stops), each solve warm-started from its neighbour.

    The NLP is built once. The limit nearest the cycle's duration is solved first (from
    the cycle), then the others outwards, each warm-started from its neighbour's optimum
    (primal and dual, see :func:`solve_with_starts`). Returned from the tightest to the
    loosest.
    """
    times = check_times(trip_times_s)
    # start at the limit nearest the cycle's own duration (the cycle is a good start
    # there), then walk outwards, each point warm-started from its neighbour
    k0 = int(np.argmin([abs(math.log(t / cycle.duration_s)) for t in times]))
    order = [(k0, None), *((k, k - 1) for k in range(k0 + 1, len(times)))]
    order += [(k, k + 1) for k in range(k0 - 1, -1, -1)]
    trip, guesses = trip_from_cycle(cycle, "same-stops", trip_time_s=times[k0])
    baseline = simulate(vehicle, cycle)
    nlp = TripNLP(vehicle, trip, comfort, solver=solver)
    nlp.set_initial_speeds(guesses, [float(len(g) - 1) for g in guesses])
    out: dict[int, OcpResult] = {}
    sols: dict[int, Solution] = {}
    for done, (k, nb) in enumerate(order, start=1):
        t = times[k]
        res, nlp, sol = solve_trip(
            vehicle,
            trip,
            mode="same-stops",
            comfort=comfort,
            solver=solver,
            baseline=baseline,
            nlp=nlp,
            warm=sols.get(nb),
            trip_time_s=t,
            progress=progress,
        )
        out[k] = res
        if sol is not None and sol.success:
            sols[k] = sol
        elif nb in sols:
            sols[k] = sols[nb]  # carry the neighbour on to the next point
        if progress:
            drop = f"{res.predicted_soc_drop * 100:.3f} %-pt" if res.success else "-"
            progress(
                f"pareto point {done}/{len(times)}: limit {t:.0f} s, SOC drop {drop}, "
                f"{res.status}, {res.iterations} iterations, {res.solve_time_s:.2f} s"
            )
    return [out[k] for k in range(len(times))]  # tightest first


def default_pareto_times(
    vehicle: Vehicle, cycle: DriveCycle, points: int = 10, comfort: Comfort = DEFAULT_COMFORT
) -> tuple[list[float], float]:
    """Trip-time limits for a Pareto study and the fastest feasible time [s].

    From just above the fastest feasible trip (3 % margin, or 80 % of the cycle's
    duration if that is longer) to 130 % of the cycle's duration.
    """
    number(points, "points", lo=2, hi=MAX_POINTS, integer=True)
    points = int(points)
    trip, guesses = trip_from_cycle(cycle, "same-stops")
    t_min = minimum_time(vehicle, trip, comfort, guesses)
    lo = max(1.03 * t_min, 0.8 * cycle.duration_s)
    return [float(t) for t in np.linspace(lo, 1.3 * cycle.duration_s, points)], t_min


def _nan(x) -> float:
    return math.nan if x is None else float(x)


def pareto_table(results: list[OcpResult]) -> pd.DataFrame:
    """One row per Pareto point: limit, time, status, SOC drops, mismatch, bounds, solver."""
    rows = []
    for r in results:
        b = r.bounds or {}
        s = r.summary()  # a failed point has no SOC figures there
        rows.append(
            {
                "trip_time_limit_s": r.trip_time_limit_s,
                "duration_s": r.duration_s,
                "success": r.success,
                "status": r.status,
                **{k: _nan(s[k]) for k in ("predicted_soc_drop", "soc_drop", "mismatch_percent")},
                "same_stops_bound_soc_drop": b.get("same_stops_soc_drop"),
                "no_stop_bound_soc_drop": b.get("no_stop_soc_drop"),
                "iterations": r.iterations,
                "solve_time_s": r.solve_time_s,
            }
        )
    return pd.DataFrame(rows)


@dataclass(frozen=True, eq=False)
class ParetoResult(PlanResult):
    """A Pareto front: one same-stops plan per trip-time limit, tightest first.

    Attributes
    ----------
    points : list of OcpResult
        The plans, tightest limit first.
    fastest_trip_time_s : float or None
        The minimum trip time, when the limits were chosen from it [s].
    same_schedule : OcpResult or None
        The same-schedule optimum (the cycle's own timing), marked on the front.
    """

    vehicle: Vehicle
    cycle: DriveCycle
    points: list[OcpResult]
    fastest_trip_time_s: float | None = None
    same_schedule: OcpResult | None = None

    FILES: ClassVar[tuple[str, ...]] = ("pareto.csv", "summary.json")

    @property
    def success(self) -> bool:
        """Every point solved."""
        return all(r.success for r in self.points)

    def table(self) -> pd.DataFrame:
        """:func:`pareto_table` of the points."""
        return pareto_table(self.points)

    def summary(self) -> dict:
        failed = [r for r in self.points if not r.success]
        return {
            "success": self.success,
            "message": (
                f"{len(failed)} of {len(self.points)} points failed; the first, at "
                f"{failed[0].trip_time_limit_s:g} s: {failed[0].message or failed[0].status}"
                if failed
                else ""
            ),
            "vehicle": self.vehicle.name,
            "cycle": self.cycle.name,
            "cycle_duration_s": self.cycle.duration_s,
            "fastest_trip_time_s": self.fastest_trip_time_s,
            "points": [r.summary() for r in self.points],
            "same_schedule": self.same_schedule.summary() if self.same_schedule else None,
        }

    def files(self) -> dict[str, str]:
        return {
            "pareto.csv": self.table().to_csv(index=False),
            "summary.json": to_json(self.summary()),
        }

    def report(self) -> str:
        failed = [r for r in self.points if not r.success]
        tail = f"\n{len(failed)} of {len(self.points)} points failed" if failed else ""
        return self.table().to_string(index=False) + tail


def pareto(
    vehicle: Vehicle | str,
    cycle: DriveCycle | str,
    trip_times_s: Iterable[float] | None = None,
    *,
    points: int = 10,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "auto",
    same_schedule: bool = True,
    progress: Callable[[str], None] | None = None,
    ambient_temp_c: float | None = None,
    cabin_start_c: float | None = None,
    pack_start_c: float | None = None,
) -> ParetoResult:
    """SOC drop versus trip time on ``cycle`` (same stops): the ``evplan pareto`` job.

    Parameters
    ----------
    vehicle, cycle
    trip_times_s : iterable of float, optional
        The limits [s]; default: ``points`` limits from :func:`default_pareto_times`.
    points : int
        Number of default limits (2 … :data:`MAX_POINTS`).
    same_schedule : bool
        Also solve the same-schedule optimum (marked on the front in the report).
    ambient_temp_c, cabin_start_c, pack_start_c : float, optional
        A thermal vehicle's ambient and start temperatures [°C] (as for optimize).

    ``vehicle`` and ``cycle`` may be names or paths (see :mod:`evplan.ocp.inputs`).
    """
    vehicle, cycle = as_vehicle(vehicle), as_cycle(cycle)
    vehicle, _ = weather(vehicle, ambient_temp_c, cabin_start_c, pack_start_c)
    check_comfort(comfort)
    check_solver(solver)
    number(points, "points", lo=2, hi=MAX_POINTS, integer=True)
    t_min = None
    if trip_times_s is None:
        times, t_min = default_pareto_times(vehicle, cycle, points, comfort)
        if progress:
            progress(f"fastest feasible trip: {t_min:.0f} s (cycle: {cycle.duration_s:.0f} s)")
    else:
        times = check_times(trip_times_s)
    front = pareto_front(vehicle, cycle, times, comfort=comfort, solver=solver, progress=progress)
    fixed = (
        optimize_cycle(vehicle, cycle, comfort=comfort, solver=solver) if same_schedule else None
    )
    return ParetoResult(vehicle, cycle, front, t_min, fixed)
