"""Eco-driving problems on cycles and routes: build, solve, check, compare."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import casadi as ca
import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.errors import InputError
from evplan.io import to_json, write_files
from evplan.model.params import Vehicle
from evplan.model.simulate import SimulationResult, simulate
from evplan.ocp.bounds import lower_bounds
from evplan.ocp.problem import Comfort, Phase, Solution, Trip, TripNLP, check_solver

if TYPE_CHECKING:
    from evplan.ocp.route import Route


MODES = ("same-schedule", "same-stops", "route")
DEFAULT_COMFORT = Comfort()


#: Why a solve failed: the limit is below the fastest feasible trip, or the solver stalled.
Failure = Literal["infeasible", "stalled"]


@dataclass(frozen=True, eq=False)
class OcpResult:
    """An eco-driving solution, checked by re-simulation (frozen).

    Attributes
    ----------
    success : bool
        True when the solver converged and the profile is usable.
    status : str
        Solver return status.
    message : str
        Why it failed (empty on success), in words.
    failure : {"infeasible", "stalled"} or None
        Why it failed, as a kind: ``infeasible`` (the trip-time limit is below
        ``fastest_trip_time_s``) or ``stalled`` (the solver did not converge).
    mode : str
        ``same-schedule``, ``same-stops`` or ``route``.
    duration_s : float
        Trip time of the optimal profile, dwell included [s].
    trip_time_limit_s : float or None
        The limit the trip was solved for (None for same-schedule: fixed timing) [s].
    fastest_trip_time_s : float or None
        The minimum trip time, when it was computed (after an infeasible solve) [s].
    distance_m : float
        Trip distance [m].
    predicted_soc_drop : float
        SOC drop the optimiser predicts [-]; the re-simulated one is
        :attr:`resimulated_soc_drop` (``soc_drop`` in :meth:`summary`).
    simulation : SimulationResult or None
        :func:`evplan.simulate` of the optimal profile (the check).
    baseline : SimulationResult or None
        The reference cycle, for cycle-based modes.
    bounds : dict
        Lower bounds on the SOC drop (see :mod:`evplan.ocp.bounds`).
    iterations, solve_time_s, build_time_s, solver
        Solver statistics (all attempts together).
    initial_guess : str
        Where the accepted solve started from (and whether it was polished).
    smoothing_scale : float
        The smoothing widths of the accepted solve relative to the model's: 1, or
        :data:`POLISH_SCALE` when the optimum was polished because the exact model
        disagreed with the smoothed one by more than :data:`POLISH_MISMATCH_PERCENT`.
    comfort_weight, comfort_term : float
        The comfort weight and its value in the objective (0 when off).
    """

    success: bool
    status: str
    message: str
    mode: str
    vehicle: Vehicle
    profile: DriveCycle | None
    duration_s: float
    distance_m: float
    predicted_soc_drop: float
    simulation: SimulationResult | None
    baseline: SimulationResult | None
    bounds: dict
    iterations: int
    solve_time_s: float
    build_time_s: float
    solver: str
    failure: Failure | None = None
    trip_time_limit_s: float | None = None
    fastest_trip_time_s: float | None = None
    initial_guess: str = "reference cycle"
    smoothing_scale: float = 1.0
    comfort: Comfort = DEFAULT_COMFORT
    comfort_weight: float = 0.0
    comfort_term: float = 0.0
    name: str = ""
    #: what the baseline is ("logged drive" for a route from a log; "" = by the mode)
    baseline_label: str = ""

    @property
    def resimulated_soc_drop(self) -> float:
        """SOC drop of the optimal profile under :func:`evplan.simulate` [-]."""
        return self.simulation.summary["soc_drop"] if self.simulation else math.nan

    @property
    def mismatch_percent(self) -> float:
        """(re-simulated − predicted)/predicted SOC drop [%]."""
        if not self.simulation:
            return math.nan
        return 100 * (self.resimulated_soc_drop - self.predicted_soc_drop) / self.predicted_soc_drop

    @property
    def saving_percent(self) -> float:
        """Saving in SOC drop against the baseline cycle [%] (NaN without a baseline)."""
        if not (self.baseline and self.simulation):
            return math.nan
        b = self.baseline.summary["soc_drop"]
        return 100 * (b - self.resimulated_soc_drop) / b

    @property
    def baseline_name(self) -> str:
        """What the optimum is compared with: the reference cycle, a route's reference
        drive, or the logged drive of a route derived from a log."""
        return self.baseline_label or (
            "reference drive" if self.mode == "route" else "reference cycle"
        )

    def as_cycle(self) -> DriveCycle:
        """The optimal speed profile as a :class:`DriveCycle`."""
        if self.profile is None:
            raise InputError(f"no profile: the solve failed ({self.message or self.status})")
        return self.profile

    def summary(self) -> dict:
        """The JSON summary (see the CLI contract)."""
        s = {
            "success": self.success,
            "status": self.status,
            "message": self.message,
            "mode": self.mode,
            "name": self.name,
            "vehicle": self.vehicle.name,
            "failure": self.failure,
            "duration_s": self.duration_s,
            "trip_time_limit_s": self.trip_time_limit_s,
            "fastest_trip_time_s": self.fastest_trip_time_s,
            "distance_m": self.distance_m,
            "predicted_soc_drop": self.predicted_soc_drop,
            "soc_drop": self.resimulated_soc_drop,
            "mismatch_percent": self.mismatch_percent,
            "baseline": self.baseline_name if self.baseline else None,
            "baseline_soc_drop": self.baseline.summary["soc_drop"] if self.baseline else None,
            "saving_percent": self.saving_percent,
            "solve_time_s": self.solve_time_s,
            "build_time_s": self.build_time_s,
            "iterations": self.iterations,
            "solver": self.solver,
            "initial_guess": self.initial_guess,
            "smoothing_scale": self.smoothing_scale,
            "comfort_weight": self.comfort_weight,
            "comfort_term": self.comfort_term,
            "bounds": self.bounds,
        }
        if not self.success:  # the solver's last iterate is no result: no SOC figures
            for k in ("predicted_soc_drop", "soc_drop", "mismatch_percent", "saving_percent"):
                s[k] = None
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in s.items()}

    def comparison(self) -> pd.DataFrame:
        """Baseline vs optimal: trip time, distance, SOC drop, Wh/km, peak/min current and
        power, and ``change_percent`` = (optimal − baseline)/|baseline| (negative: less)."""
        rows = {}
        for label, res in (("baseline", self.baseline), ("optimal", self.simulation)):
            if res is None:
                continue
            s = res.summary
            rows[label] = {
                "trip_time_s": s["duration_s"],
                "distance_m": s["distance_m"],
                "soc_drop": s["soc_drop"],
                "energy_wh_per_km": s["energy_wh_per_km"],
                "max_battery_current_a": s["max_battery_current_a"],
                "min_battery_current_a": s["min_battery_current_a"],
                "max_battery_power_w": s["max_battery_power_w"],
            }
        df = pd.DataFrame(rows).T
        if "baseline" in rows and "optimal" in rows:
            df.loc["change_percent"] = (
                100 * (df.loc["optimal"] - df.loc["baseline"]) / df.loc["baseline"].abs()
            )
        return df

    def files(self) -> dict[str, str]:
        """The result as ``{file name: text}`` (see :meth:`write`); only ``summary.json``
        when the solve failed."""
        out = {}
        if self.success and self.simulation is not None:
            ts = self.simulation.timeseries
            out["profile.csv"] = ts[["time_s", "speed_mps", "grade"]].to_csv(index=False)
            out["timeseries.csv"] = ts.to_csv(index=False)
            out["comparison.csv"] = self.comparison().to_csv()
        out["summary.json"] = to_json(self.summary())
        return out

    def write(self, out_dir: str | Path) -> Path:
        """Write ``profile.csv`` (``time_s, speed_mps, grade``: readable by ``load_cycle``),
        ``timeseries.csv`` (the re-simulation), ``comparison.csv`` and ``summary.json``
        as one set (see :class:`evplan.io.OutputSet`); a failed solve writes only
        ``summary.json`` and removes the profile files of an earlier run."""
        return write_files(out_dir, OCP_FILES, self.files())


#: Files :meth:`OcpResult.write` may write.
OCP_FILES: tuple[str, ...] = ("profile.csv", "timeseries.csv", "comparison.csv", "summary.json")


# ------------------------------------------------------------------- building
def _positive(x, name: str) -> float:
    try:
        value = float(x)
    except (TypeError, ValueError):
        raise InputError(f"must be a number of seconds, got {x!r}", source=name) from None
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"must be a positive number of seconds, got {x!r}", source=name)
    return value


def _check_args(vehicle, cycle, comfort, solver) -> None:
    """Validate the arguments of the planners before anything is built or solved."""
    if not isinstance(vehicle, Vehicle):
        raise InputError(
            f"vehicle must be an evplan Vehicle, got {type(vehicle).__name__}", source="vehicle"
        )
    if cycle is not None and not isinstance(cycle, DriveCycle):
        raise InputError(
            f"cycle must be an evplan DriveCycle, got {type(cycle).__name__}", source="cycle"
        )
    if not isinstance(comfort, Comfort):
        raise InputError(
            f"comfort must be an evplan.ocp.Comfort, got {type(comfort).__name__}",
            source="comfort",
        )
    check_solver(solver)


def _check_cycle(cycle: DriveCycle) -> None:
    if cycle.speed_mps[0] > 1e-9 or cycle.speed_mps[-1] > 1e-9:
        raise InputError(f"cycle {cycle.name!r} must start and end at rest for eco-driving")
    if np.any(cycle.wind_speed_mps != 0):
        raise InputError("eco-driving with wind is not supported yet; use a cycle without wind")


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
    _check_cycle(cycle)
    if mode not in ("same-schedule", "same-stops"):
        raise InputError(f"mode must be 'same-schedule' or 'same-stops', got {mode!r}")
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
    )
    return trip, guesses


def _profile_cycle(sol: Solution, trip: Trip, vehicle_name: str, grade_fn=None) -> DriveCycle:
    profile = DriveCycle(
        name=f"{trip.name}_eco",
        time_s=sol.time_s,
        speed_mps=np.where(sol.speed_mps < 1e-7, 0.0, sol.speed_mps),
        provenance=f"evplan eco-driving optimum for {vehicle_name} on {trip.name}",
    )
    if grade_fn is None:
        return profile
    from evplan.ocp.route import on_road

    return on_road(profile, grade_fn)


def solve_trip(
    vehicle: Vehicle,
    trip: Trip,
    *,
    mode: str,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "ipopt",
    guesses: list[np.ndarray] | None = None,
    baseline: SimulationResult | None = None,
    grade_fn: ca.Function | None = None,
    nlp: TripNLP | None = None,
    warm: Solution | None = None,
    trip_time_s: float | None = None,
    progress: Callable[[str], None] | None = None,
    windows: list[tuple[float, float]] | None = None,
) -> tuple[OcpResult, TripNLP, Solution]:
    """Solve a built trip (see :func:`solve_with_starts`); re-simulate the optimum;
    explain a failure. ``windows``: passing-time windows of the trip's crossings
    (see :meth:`TripNLP.solve`)."""
    nlp = nlp or TripNLP(vehicle, trip, comfort, solver=solver)
    if guesses is not None and warm is None:
        nlp.set_initial_speeds(
            guesses,
            [
                ph.duration_s or float(len(g) - 1)
                for ph, g in zip(trip.phases, guesses, strict=True)
            ],
            soc=None,
        )
    limit = trip_time_s if trip_time_s is not None else trip.trip_time_limit_s
    sol, start = solve_with_starts(nlp, limit, warm=warm, progress=progress, windows=windows)
    message, failure, t_min = "", None, None
    profile = sim = None
    scale = 1.0
    if sol.success:
        profile = _profile_cycle(sol, trip, vehicle.name, grade_fn)
        sim = simulate(vehicle, profile)
        if abs(_mismatch(sol, sim)) > POLISH_MISMATCH_PERCENT:  # closer to the exact model
            polished = nlp.refined(POLISH_SCALE).solve(
                limit if nlp.free_timing else None,
                warm=sol,
                max_iter=FIRST_ATTEMPT_MAX_ITER,
                progress=progress,
                windows=windows,
            )
            if polished.success:
                p_profile = _profile_cycle(polished, trip, vehicle.name, grade_fn)
                p_sim = simulate(vehicle, p_profile)
                if abs(_mismatch(polished, p_sim)) < abs(_mismatch(sol, sim)):
                    profile, sim, scale = p_profile, p_sim, POLISH_SCALE
                    start += f"; polished with {POLISH_SCALE:g} x the smoothing widths"
                    sol = dataclasses.replace(
                        polished,
                        iterations=sol.iterations + polished.iterations,
                        solve_time_s=sol.solve_time_s + polished.solve_time_s,
                    )
    else:
        message, failure = f"solver did not converge: {sol.status}", "stalled"
        if nlp.free_timing:
            t_min = minimum_time(vehicle, trip, comfort, guesses)
            if limit is not None and t_min > limit:
                failure = "infeasible"
                message = (
                    f"infeasible: the fastest this vehicle can do this trip is {t_min:.0f} s "
                    f"(asked for at most {limit:.0f} s)"
                )
    total = float(sol.time_s[-1])
    bounds = lower_bounds(vehicle, trip, total) if sol.success else {}
    res = OcpResult(
        success=sol.success,
        status=sol.status,
        message=message,
        mode=mode,
        vehicle=vehicle,
        profile=profile,
        duration_s=total,
        distance_m=trip.distance_m,
        failure=failure,
        trip_time_limit_s=limit if nlp.free_timing else None,
        fastest_trip_time_s=t_min,
        predicted_soc_drop=sol.predicted_soc_drop,
        simulation=sim,
        baseline=baseline,
        bounds=bounds,
        iterations=sol.iterations,
        solve_time_s=sol.solve_time_s,
        build_time_s=nlp.build_time_s,
        solver=solver,
        comfort_weight=comfort.weight,
        comfort_term=sol.comfort_term,
        name=trip.name,
        initial_guess=start,
        smoothing_scale=scale,
        comfort=comfort,
    )
    return res, nlp, sol


#: Above this |re-simulated − predicted| SOC drop [% of the drop] an optimum is polished.
POLISH_MISMATCH_PERCENT = 0.25
#: The smoothing widths of the polishing solve, relative to the model's (see Switches).
POLISH_SCALE = 0.3


def _mismatch(sol: Solution, sim: SimulationResult) -> float:
    """(re-simulated − predicted)/predicted SOC drop [%]."""
    return 100 * (sim.summary["soc_drop"] - sol.predicted_soc_drop) / sol.predicted_soc_drop


#: Iteration cap of the first attempts, so that a stalling start costs seconds.
FIRST_ATTEMPT_MAX_ITER = 150


def solve_with_starts(
    nlp: TripNLP,
    trip_time_limit_s: float | None,
    *,
    warm: Solution | None = None,
    progress: Callable[[str], None] | None = None,
    windows: list[tuple[float, float]] | None = None,
) -> tuple[Solution, str]:
    """Solve ``nlp`` with the start strategy that converges, and say which start it was.

    1. With ``warm`` (e.g. the neighbouring Pareto point): warm-start primal and dual.
    2. From the guess (the reference cycle, or the route's trapezoids) stretched in time
       to the limit, IPOPT with the monotone barrier strategy.
    3. The same start with the adaptive strategy.
    4. The same start, monotone, with the full iteration budget.

    Every attempt but the last is capped at :data:`FIRST_ATTEMPT_MAX_ITER` iterations, so
    a start that stalls costs seconds. The returned solution counts the iterations and the
    solve time of all attempts.
    """
    attempts: list[Solution] = []

    def run(**kw) -> Solution:
        sol = nlp.solve(
            trip_time_limit_s=trip_time_limit_s, progress=progress, windows=windows, **kw
        )
        attempts.append(sol)
        return sol

    def done(sol: Solution, start: str) -> tuple[Solution, str]:
        tries = f" (attempt {len(attempts)})" if len(attempts) > 1 else ""
        return dataclasses.replace(
            sol,
            iterations=sum(a.iterations for a in attempts),
            solve_time_s=sum(a.solve_time_s for a in attempts),
        ), start + tries

    cap = FIRST_ATTEMPT_MAX_ITER
    if warm is not None:
        sol = run(warm=warm, max_iter=cap)
        if sol.success:
            return done(sol, "the previous solution (warm start, primal and dual)")
    limit = trip_time_limit_s
    stretched = nlp.free_timing and limit is not None and math.isfinite(limit)
    x0 = nlp.scaled_start(limit) if stretched else None
    start = "the reference stretched to the time limit" if stretched else "the reference"
    for mu, max_iter in (("monotone", cap), ("adaptive", 2 * cap), ("monotone", None)):
        sol = run(x0=x0, mu=mu, max_iter=max_iter)
        if sol.success:
            break
    return done(sol, f"{start}, IPOPT {mu} barrier")


def minimum_time(
    vehicle: Vehicle,
    trip: Trip,
    comfort: Comfort = DEFAULT_COMFORT,
    guesses: list[np.ndarray] | None = None,
) -> float:
    """The shortest trip time (dwell included) the vehicle can achieve [s].

    ``guesses``: speed samples per phase to start from (e.g. the reference cycle's).
    """
    free = dataclasses.replace(
        trip,
        phases=[dataclasses.replace(ph, duration_s=None) for ph in trip.phases],
        trip_time_limit_s=None,
    )
    nlp = TripNLP(vehicle, free, comfort, objective="time")
    if guesses is not None:
        nlp.set_initial_speeds(guesses, [float(len(g) - 1) for g in guesses])
    sol = nlp.solve()
    if not sol.success:
        raise InputError(f"cannot find the minimum trip time ({sol.status})")
    return float(sol.time_s[-1])


def optimize(
    vehicle: Vehicle,
    *,
    cycle: DriveCycle | None = None,
    route: Route | None = None,
    mode: str | None = None,
    trip_time_s: float | None = None,
    comfort: Comfort = DEFAULT_COMFORT,
    solver: str = "ipopt",
    speed_limit_mps: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> OcpResult:
    """Find the speed profile with the smallest SOC drop.

    Parameters
    ----------
    vehicle : Vehicle
    cycle : DriveCycle, optional
        Reference cycle (modes ``same-schedule`` and ``same-stops``).
    route : Route, optional
        A route (see :func:`evplan.ocp.route.load_route`); needs ``trip_time_s``.
    mode : str, optional
        ``same-schedule`` (default for cycles): every micro-trip keeps its distance and
        duration; ``same-stops``: the stops and dwell times stay, the total time is at most
        ``trip_time_s`` (default: the cycle's duration).
    trip_time_s : float, optional
        Trip-time limit [s].
    comfort : Comfort
        Acceleration and jerk bounds, comfort weight.
    solver : {"ipopt"}
        See :func:`evplan.ocp.problem.check_solver`.
    speed_limit_mps : float, optional
        Speed cap for cycle modes (default: the cycle's maximum speed) [m/s].
    progress : callable, optional
        Called with a short line about every second while IPOPT iterates.

    Returns
    -------
    OcpResult
        ``success = False`` with a reason when the problem is infeasible or the solver
        fails; never a silent profile.
    """
    if (cycle is None) == (route is None):
        raise InputError("give exactly one of cycle= or route=")
    _check_args(vehicle, cycle, comfort, solver)
    if trip_time_s is not None:
        trip_time_s = _positive(trip_time_s, "trip_time_s")
    if mode is not None and mode not in MODES[:2]:
        raise InputError(
            f"mode must be 'same-schedule' or 'same-stops', got {mode!r}", source="mode"
        )
    if route is not None:
        from evplan.ocp.route import on_road, reference_drive, trip_from_route

        if trip_time_s is None and route.logged is not None:
            trip_time_s = route.logged.duration_s  # the logged trip's time
        if trip_time_s is None:
            raise InputError(
                "a route needs trip_time_s (the trip-time limit)", source="trip_time_s"
            )
        trip, grade_fn = trip_from_route(route, trip_time_s)
        if route.logged is not None:  # the logged drive, on the road the optimiser sees
            reference = simulate(vehicle, on_road(route.logged, grade_fn))
        else:
            reference = simulate(vehicle, reference_drive(route, grade_fn=grade_fn))
        res, _, _ = solve_trip(
            vehicle,
            trip,
            mode="route",
            comfort=comfort,
            solver=solver,
            grade_fn=grade_fn,
            progress=progress,
            baseline=reference,
        )
        if route.logged is not None:
            res = dataclasses.replace(res, baseline_label="logged drive")
        return res
    mode = mode or "same-schedule"
    if (
        mode == "same-schedule"
        and trip_time_s is not None
        and abs(trip_time_s - cycle.duration_s) > 1e-6
    ):
        raise InputError(
            "same-schedule keeps the cycle's timing; use --mode same-stops to change the trip time",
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
        trip_time_s=None,
        progress=progress,
    )
    if mode == "same-stops" and _stalled(res):
        # IPOPT is sensitive to the start: from the cycle's own trace it sometimes stalls
        # (NEDC), from the same-schedule optimum sometimes (UDDS). Try the other one.
        sched = optimize(
            vehicle,
            cycle=cycle,
            mode="same-schedule",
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


def pareto(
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
    _check_args(vehicle, cycle, comfort, solver)
    try:
        raw = list(trip_times_s)
    except TypeError:
        raise InputError(
            "trip_times_s must be a list of times [s]", source="trip_times_s"
        ) from None
    if not raw:
        raise InputError("give at least one trip-time limit", source="trip_times_s")
    times = sorted(_positive(t, "trip_times_s") for t in raw)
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
        if sol.success:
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
    _check_args(vehicle, cycle, comfort, "ipopt")
    if isinstance(points, bool) or not isinstance(points, int | np.integer) or points < 2:
        raise InputError(
            f"the number of Pareto points must be an integer ≥ 2, got {points!r}",
            source="points",
        )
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


#: Files :func:`pareto_files` gives.
PARETO_FILES: tuple[str, ...] = ("pareto.csv", "summary.json")


def pareto_files(results: list[OcpResult]) -> dict[str, str]:
    """A Pareto study as ``{file name: text}``: :func:`pareto_table` as ``pareto.csv`` and
    every point's :meth:`OcpResult.summary` in ``summary.json``."""
    return {
        "pareto.csv": pareto_table(results).to_csv(index=False),
        "summary.json": to_json([r.summary() for r in results]),
    }
