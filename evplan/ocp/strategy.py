"""How a trip NLP is solved: the starts, polishing against the exact model, minimum time.

:func:`solve_trip` is what every planner calls: it solves a built :class:`TripNLP` with
the start strategy of :func:`solve_with_starts`, re-simulates the optimum with
:func:`evplan.simulate` (the check), polishes it when the smoothed and the exact model
disagree, and explains a failure (infeasible limit, or a stalled solver).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import casadi as ca
import numpy as np

from evplan.cycles import DriveCycle
from evplan.driving.rules import on_road
from evplan.errors import InfeasibleError
from evplan.model.equations import Params, cabin_conductance
from evplan.model.params import Vehicle
from evplan.model.simulate import SimulationResult, simulate
from evplan.ocp.audit import audit_trip
from evplan.ocp.bounds import (
    best_pace_s,
    fastest_kinematic_s,
    least_soc_drop,
    lower_bounds,
    phase_fastest_s,
)
from evplan.ocp.problem import BAND_MARGIN_K, Solution, TripNLP
from evplan.ocp.result import (
    DEFAULT_COMFORT,
    STATED_MISMATCH_PERCENT,
    OcpResult,
    mismatch_percent,
)
from evplan.ocp.trip import Comfort, Trip


def profile_cycle(sol: Solution, trip: Trip, vehicle_name: str, grade_fn=None) -> DriveCycle:
    """The optimal speed profile of a solution as a drive cycle (on the optimiser's road,
    ``grade_fn``, when the trip is position-dependent)."""
    profile = DriveCycle(
        name=f"{trip.name}_eco",
        time_s=sol.time_s,
        speed_mps=np.where(sol.speed_mps < 1e-7, 0.0, sol.speed_mps),
        provenance=f"evplan eco-driving optimum for {vehicle_name} on {trip.name}",
    )
    return profile if grade_fn is None else on_road(profile, grade_fn)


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
    short, t_min = _too_soon(vehicle, trip, comfort, limit, nlp, guesses)
    short = _battery_too_small(vehicle, trip) or _band_check(vehicle, trip, comfort, limit) or short
    if short:  # no drive fits the battery's window or the time: known before solving
        res = _failed(vehicle, trip, nlp, mode, short, comfort, baseline, solver, limit)
        return dataclasses.replace(res, fastest_trip_time_s=t_min), nlp, None
    sol, start, short = _solve(nlp, vehicle, trip, limit, warm, progress, windows)
    if short:  # the least SOC drop of the trip, the window ignored, is more than it holds
        res = _failed(vehicle, trip, nlp, mode, short, comfort, baseline, solver, limit)
        return dataclasses.replace(res, iterations=sol.iterations), nlp, None
    message, failure, t_min = "", None, None
    profile = sim = None
    scale = 1.0
    if sol.success:
        sol, start, profile, sim, scale = _polish(
            nlp, sol, start, limit, trip, vehicle, grade_fn, progress, windows
        )
    else:
        message, failure, t_min = _explain_failure(nlp, sol, vehicle, trip, comfort, guesses, limit)
        if failure == "stalled" and baseline is not None:
            message += _baseline_hint(baseline)
    violations: tuple[str, ...] = ()
    if sim is not None:  # the re-simulated drive against every constraint asked for
        violations = tuple(
            audit_trip(sim, trip, comfort, windows, limit if nlp.free_timing else None)
        )
        if violations:
            failure = "violated"
            message = (
                f"the optimum breaks {len(violations)} constraint(s) when re-simulated: "
                + "; ".join(violations)
            )
    total = float(sol.time_s[-1])
    bounds = lower_bounds(vehicle, trip, total) if sol.success else {}
    # the plan chose the heating: the thermostat driving the same speed profile, to say
    # what choosing it saves
    planned = sim is not None and sol.hvac_cabin_heat_w is not None
    thermostat = simulate(vehicle, profile) if planned else None
    # and a thermostat that holds the band's edge (the plan's comfort floor), so that what
    # the timing saves is told apart from what the lower cabin temperature saves
    edge = None
    if planned:
        db = min(max(comfort.cabin_band_k - BAND_MARGIN_K, 0.0), 5.0)
        edge = simulate(vehicle.replace(**{"hvac.deadband_k": db}), profile)
    res = OcpResult(
        thermostat_simulation=thermostat,
        edge_thermostat_simulation=edge,
        success=sol.success and not violations,
        violations=violations,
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
        solver=sol.solver,  # the one that gave it (and why, where IPOPT took over)
        comfort_weight=comfort.weight,
        comfort_term=sol.comfort_term,
        name=trip.name,
        initial_guess=start,
        smoothing_scale=scale,
        comfort=comfort,
    )
    return res, nlp, sol


#: Above this share of the SOC window that the trip needs at least, the SOC floor may bind:
#: the problem is first solved without it (IPOPT struggles against a binding floor).
TIGHT_WINDOW_SHARE = 0.5


def _solve(nlp: TripNLP, vehicle: Vehicle, trip: Trip, limit, warm, progress, windows):
    """:func:`solve_with_starts`, and where the battery's window is tight, first without
    the SOC floor: an optimum that stays above ``min_soc`` is the optimum (the floor does
    not bind); one that needs more than the window holds proves the trip infeasible; else
    the floor is added, warm-started. Returns the solution, the start and "" or why the
    battery is too small."""
    b = vehicle.battery
    usable = b.initial_soc - b.min_soc
    longest = limit
    if longest is None:
        longest = trip.dwell_total_s + sum(ph.duration_s or 0.0 for ph in trip.phases)
    if least_soc_drop(vehicle, trip, longest) <= TIGHT_WINDOW_SHARE * usable:
        sol, start = solve_with_starts(nlp, limit, warm=warm, progress=progress, windows=windows)
        return sol, start, ""
    free, start = solve_with_starts(
        nlp, limit, warm=warm, progress=progress, windows=windows, soc_floor=b.min_soc - 1.0
    )
    if free.success and free.soc.min() >= b.min_soc - 1e-9:  # the floor does not bind
        return free, start + "; solved without the SOC floor (it does not bind)", ""
    if free.success and free.predicted_soc_drop > usable:
        return (
            free,
            start,
            (
                f"infeasible: this trip needs at least {100 * free.predicted_soc_drop:.3f} %-pt "
                f"of SOC (its optimum, the battery's window ignored), and the battery holds "
                f"{100 * usable:.3f} %-pt above min_soc ({b.initial_soc:g} to {b.min_soc:g}): "
                "start fuller, lower min_soc or allow more time"
            ),
        )
    sol, start = solve_with_starts(
        nlp, limit, warm=free if free.success else warm, progress=progress, windows=windows
    )
    return sol, start, ""


def _too_soon(vehicle, trip: Trip, comfort: Comfort, limit, nlp: TripNLP, guesses):
    """``(why, fastest)`` when the trip-time limit is below the fastest trip, known before
    the eco-driving solve (which cannot converge there, and near the fastest takes long to
    say so): below a kinematic bound, or within :data:`NEAR_KINEMATIC` of it where the
    minimum-time problem (one solve, under a second) says the limit is too short; else
    ``("", None)``."""
    fixed = _fixed_phase_too_short(trip, comfort)
    if fixed:
        return fixed, None
    if limit is None or not nlp.free_timing:
        return "", None
    kinematic = fastest_kinematic_s(trip, comfort)
    if limit >= NEAR_KINEMATIC * kinematic:
        return "", None
    try:
        t_min = minimum_time(vehicle, trip, comfort, guesses)
    except InfeasibleError:
        if limit >= kinematic:  # not known: the eco-driving solve will tell
            return "", None
        return (
            f"infeasible: even at the comfort bounds' acceleration and the speed limits this "
            f"trip takes at least {kinematic:.0f} s (asked for at most {limit:g} s)"
        ), None
    if t_min <= limit:
        return "", None
    return (
        "infeasible: the fastest this vehicle can do this trip is "
        + _fastest_vs_limit(t_min, limit)
    ), t_min


#: Below this many times the kinematic bound on the fastest trip, the minimum-time problem
#: is solved before the eco-driving one (the packaged routes' fastest trips lie 0.01-13 %
#: above their kinematic bounds; flat_town 2 % under its fastest took 11-83 s to fail).
NEAR_KINEMATIC = 1.15


def _baseline_hint(baseline: SimulationResult) -> str:
    """What the reference drive says about a failed solve: where the vehicle could not
    follow it, and how long the battery was full (no regeneration) ("" when neither)."""
    s, out = baseline.summary, ""
    if s.get("trace_miss_steps"):
        out += (
            f"; the reference drive itself cannot be followed at {s['trace_miss_steps']} "
            "steps (beyond the motor, the battery or the torque curve): the schedule may ask "
            "more than this vehicle gives (a free trip time: same-stops mode)"
        )
    if s.get("time_at_max_soc_s", 0) > 0:
        out += (
            f"; on the reference drive the battery is full for {s['time_at_max_soc_s']:.0f} s "
            "(no regeneration there): a start below max_soc leaves the plan room"
        )
    return out


def _fixed_phase_too_short(trip: Trip, comfort: Comfort) -> str:
    """Why a phase with a fixed duration (a micro-trip of a same-schedule cycle) cannot be
    driven in it even at the comfort bounds and the speed limits ("" when every one may)."""
    start = trip.initial_dwell_s
    for k, (ph, t_min) in enumerate(zip(trip.phases, phase_fastest_s(trip, comfort), strict=True)):
        if ph.duration_s is not None and t_min > ph.duration_s * (1 + 1e-9) + 1e-9:
            return (
                f"infeasible: part {k + 1} of {trip.name} (from t = {start:.0f} s) covers "
                f"{ph.distance_m:.0f} m in {ph.duration_s:.0f} s, but at the comfort bounds "
                f"(acceleration {comfort.max_acceleration_mps2:g}, deceleration "
                f"{comfort.max_deceleration_mps2:g} m/s²) and under its speed limit it takes "
                f"at least {t_min:.1f} s: raise the bounds or the limit, or plan it in "
                "same-stops mode (a free trip time)"
            )
        start += (ph.duration_s or t_min) + ph.dwell_s
    return ""


def _fastest_vs_limit(t_min: float, limit: float) -> str:
    """``"392.33 s (asked for at most 392.32 s)"``: as many decimals (up to three) as it
    takes to tell the two apart."""
    d = 0
    while d < 3 and round(t_min, d) <= round(limit, d):
        d += 1
    return f"{t_min:.{d}f} s (asked for at most {limit:.{d}f} s)"


def _battery_too_small(vehicle: Vehicle, trip: Trip) -> str:
    """Why no drive of the trip, at any pace, fits between the start SOC and ``min_soc``
    (or "")."""
    b = vehicle.battery
    need = least_soc_drop(vehicle, trip)
    if need <= b.initial_soc - b.min_soc:
        return ""
    full = b.initial_soc >= b.max_soc and b.min_soc <= 0.0
    fix = (
        "the trip is beyond this battery: plan it with charging stops (evplan trip)"
        if full
        else "start fuller or lower min_soc"
    )
    return (
        f"infeasible: the battery holds {100 * (b.initial_soc - b.min_soc):.3f} %-pt of SOC "
        f"above min_soc ({b.initial_soc:g} to {b.min_soc:g}), and any drive of this "
        f"{trip.distance_m / 1000:.2f} km trip needs at least {100 * need:.3f} %-pt (rolling, "
        f"drag at the best pace, climb and auxiliaries): {fix}"
    )


def _failed(vehicle, trip, nlp, mode, message, comfort, baseline, solver, limit) -> OcpResult:
    """A plan that is known to be infeasible without solving."""
    return OcpResult(
        success=False,
        status="Not_Solved",
        message=message,
        mode=mode,
        vehicle=vehicle,
        profile=None,
        duration_s=float("nan"),
        distance_m=trip.distance_m,
        failure="infeasible",
        trip_time_limit_s=limit if nlp.free_timing else None,
        predicted_soc_drop=float("nan"),
        simulation=None,
        baseline=baseline,
        bounds={},
        iterations=0,
        solve_time_s=0.0,
        build_time_s=nlp.build_time_s,
        solver=nlp.solver_name,
        comfort=comfort,
        name=trip.name,
    )


def _polish(nlp, sol, start, limit, trip, vehicle, grade_fn, progress, windows):
    """Re-simulate the optimum; when the exact model disagrees with the smoothed one by more
    than :data:`POLISH_MISMATCH_PERCENT`, solve again with :data:`POLISH_SCALE` x the
    smoothing widths (warm-started, with the penalty line search: the filter's two-cycle
    took US06 0.9 x to 600 iterations where the penalty needs 18) and keep that when it
    agrees better. A polish gets :data:`FIRST_ATTEMPT_MAX_ITER` iterations, or
    :data:`POLISH_MAX_ITER` when the mismatch is beyond :data:`STATED_MISMATCH_PERCENT`."""
    profile = profile_cycle(sol, trip, vehicle.name, grade_fn)
    sim = simulate(vehicle, profile, hvac_cabin_heat_w=sol.hvac_cabin_heat_w)
    scale = 1.0
    off = abs(_mismatch(sol, sim))
    if off > POLISH_MISMATCH_PERCENT:  # closer to the exact model
        fine = nlp.refined(POLISH_SCALE)
        cap = POLISH_MAX_ITER if off > STATED_MISMATCH_PERCENT else FIRST_ATTEMPT_MAX_ITER
        kw = {"progress": progress, "windows": windows}
        limit_s = limit if nlp.free_timing else None
        polished = fine.solve(limit_s, warm=sol, max_iter=cap, line_search="penalty", **kw)
        if not polished.success and polished.status == "Invalid_Option":
            # the penalty line search has no restoration phase: the filter goes on from
            # where it stopped (as in solve_with_starts)
            rest = fine.solve(limit_s, x0=polished.x, max_iter=cap, **kw)
            polished = dataclasses.replace(
                rest,
                iterations=polished.iterations + rest.iterations,
                solve_time_s=polished.solve_time_s + rest.solve_time_s,
            )
        kept = False
        if polished.success:
            p_profile = profile_cycle(polished, trip, vehicle.name, grade_fn)
            p_sim = simulate(vehicle, p_profile, hvac_cabin_heat_w=polished.hvac_cabin_heat_w)
            kept = abs(_mismatch(polished, p_sim)) < abs(_mismatch(sol, sim))
        if kept:
            profile, sim, scale = p_profile, p_sim, POLISH_SCALE
            start += f"; polished with {POLISH_SCALE:g} x the smoothing widths"
        else:
            start += "; a polish was tried and dropped"
        # the polish's iterations and time count whether it was kept or not
        sol = dataclasses.replace(
            polished if kept else sol,
            iterations=sol.iterations + polished.iterations,
            solve_time_s=sol.solve_time_s + polished.solve_time_s,
        )
    return sol, start, profile, sim, scale


def _band_check(vehicle: Vehicle, trip: Trip, comfort: Comfort, limit: float | None) -> str:
    """Why a cabin band cannot be kept, known before solving ("" when it may be): the
    warm-up is not before the trip's end, or the HVAC at its limits does not bring the
    cabin into the band by the warm-up, or cannot hold it there to the trip's end, even
    driving steadily at the speed where the cabin loses least (an optimistic case)."""
    from evplan.cycles import DriveCycle

    if comfort.cabin_band_k is None:
        return ""
    durations = [ph.duration_s for ph in trip.phases]
    t_trip = limit
    if t_trip is None and all(d is not None for d in durations):
        t_trip = sum(durations) + trip.dwell_total_s
    band, t_w = comfort.cabin_band_k, comfort.cabin_warmup_s
    if t_trip is not None and math.isfinite(t_trip) and t_w >= t_trip:
        return (
            f"the cabin band never holds: its warm-up ({t_w:g} s, cabin_warmup_s or "
            f"--cabin-warmup-s) is not "
            f"before the trip's end ({t_trip:.0f} s); give a shorter warm-up"
        )
    # over the trip (its limit or schedule), else an hour past the warm-up
    known = t_trip is not None and math.isfinite(t_trip)
    horizon = float(t_trip) if known else max(3600.0, t_w + 900.0)
    t = np.arange(0.0, horizon + 0.5, 1.0)
    set_c, amb = vehicle.hvac.set_point_c, vehicle.environment.ambient_temp_c
    heating = amb < set_c
    # the HVAC at its limits: a thermostat aiming at the band's far edge (full heat, or
    # full cooling, until there), with a gain the explicit step keeps stable
    aim = set_c + (band if heating else -band)
    c_cab = vehicle.cabin.heat_capacity_j_per_k
    fast = vehicle.replace(
        **{"hvac.set_point_c": aim, "hvac.deadband_k": 0.0, "hvac.gain_w_per_k": 0.5 * c_cab}
    )
    edge = band - BAND_MARGIN_K
    # the speed at which the cabin loses least (the outside coefficient depends on it): no
    # drive keeps the cabin warmer (cooler) than a steady drive at that speed, up to the
    # ramp from rest
    P = Params(fast.parameter_vector())
    grid = np.linspace(0.0, 45.0, 91)
    ua = [float(cabin_conductance(v, set_c, amb, P)) for v in grid]
    v_best = float(grid[int(np.argmin(ua))])
    best, closest = None, -math.inf
    for speed in (v_best,):
        cyc = DriveCycle(name="warm-up", time_s=t, speed_mps=np.minimum(speed, t))
        cab = simulate(fast, cyc).timeseries["cabin_temp_c"].to_numpy()
        # how far inside the near edge of the band (positive: inside)
        inside = (cab - (set_c - edge)) if heating else ((set_c + edge) - cab)
        ok = inside >= 0
        closest = max(closest, float(inside[-1]))
        if ok[-1]:
            first = int(np.flatnonzero(~ok)[-1] + 1) if (~ok).any() else 0
            best = float(t[first]) if best is None else min(best, float(t[first]))
    where = f"{set_c:g} ± {band:g} °C"
    if best is None:
        return (
            f"infeasible: the HVAC at its limits cannot keep the cabin in its band ({where}) at "
            f"{amb:g} °C to the trip's end (it ends {-closest:.1f} K outside it even at the "
            f"speed where the cabin loses least, {v_best * 3.6:.0f} km/h); give a wider band "
            "(cabin_band_k or --cabin-band-k)"
        )
    if best > t_w:
        return (
            f"infeasible: the HVAC at its limits brings the cabin into its band ({where}) at "
            f"about {best:.0f} s, after the warm-up ({t_w:g} s); give cabin_warmup_s "
            "(--cabin-warmup-s) of at "
            "least that, a start nearer the set point (cabin_start_c) or preconditioning"
        )
    return ""


def _explain_failure(nlp, sol, vehicle, trip, comfort, guesses, limit):
    """Why a solve failed: the limit is below the fastest trip (infeasible), or the
    solver stalled. Returns the message, the kind and the fastest trip time (or None)."""
    message, failure, t_min = f"solver did not converge: {sol.status}", "stalled", None
    band = comfort.cabin_band_k is not None
    if band:  # the fastest trip itself (a band that cannot be kept is not the pace's fault)
        comfort = dataclasses.replace(comfort, cabin_band_k=None)
    if nlp.free_timing:
        try:
            t_min = minimum_time(vehicle, trip, comfort, guesses)
        except InfeasibleError:
            return message + "; the shortest trip time could not be found either", failure, None
        if limit is not None and t_min > limit:
            failure = "infeasible"
            message = (
                "infeasible: the fastest this vehicle can do this trip is "
                + _fastest_vs_limit(t_min, limit)
            )
            return message, failure, t_min
    if band:
        message += (
            f"; the cabin band ({vehicle.hvac.set_point_c:g} ± {nlp.comfort.cabin_band_k:g} °C "
            f"from {nlp.comfort.cabin_warmup_s:g} s) was not kept"
            + (f", though the trip itself fits (at least {t_min:.0f} s)" if t_min else "")
            + ": the HVAC likely cannot bring the cabin into it by the warm-up on this drive; "
            "give a longer warm-up (cabin_warmup_s, --cabin-warmup-s), a wider band "
            "(cabin_band_k, --cabin-band-k) or preconditioning"
        )
    return message, failure, t_min


#: Above this |re-simulated − predicted| SOC drop [% of the drop] an optimum is polished.
POLISH_MISMATCH_PERCENT = 0.25
#: The smoothing widths of the polishing solve, relative to the model's (see Switches).
POLISH_SCALE = 0.3
#: Iteration cap of a polish when the mismatch is beyond :data:`STATED_MISMATCH_PERCENT`.
#: With the smoothed traction switch (FATROP's NLP; IPOPT's carries the torque as a
#: control and has no such bias) a vehicle with a lossy transmission needs long polishes:
#: the traction/regeneration blend of two torque lines always lies below their maximum,
#: by more the more their slopes differ (1/η against η), so the smoothed model is
#: optimistic; a Renault Zoe
#: (η = 0.92) or the paper's vehicle (0.90) re-simulate 1-2.3 % above the prediction at
#: full widths and 0.14-0.37 % after polishes of 106-463 iterations (the Leaf, η = 0.98:
#: at most 0.37 % unpolished). With the first attempts' cap of 150 those polishes were
#: dropped and the plan kept a 1-2 % mismatch.
POLISH_MAX_ITER = 600


def _mismatch(sol: Solution, sim: SimulationResult) -> float:
    """The prediction's mismatch [%] (:func:`evplan.ocp.result.mismatch_percent`)."""
    return mismatch_percent(sol.predicted_soc_drop, sim.summary["soc_drop"])


#: Iteration cap of the first attempts, so that a stalling start costs seconds.
FIRST_ATTEMPT_MAX_ITER = 150


def solve_with_starts(
    nlp: TripNLP,
    trip_time_limit_s: float | None,
    *,
    warm: Solution | None = None,
    progress: Callable[[str], None] | None = None,
    windows: list[tuple[float, float]] | None = None,
    soc_floor: float | None = None,
    max_attempts: int | None = None,
    warm_max_iter: int | None = None,
) -> tuple[Solution, str]:
    """Solve ``nlp`` with the start strategy that converges, and say which start it was.

    1. With ``warm`` (e.g. the neighbouring Pareto point): warm-start primal and dual.
    2. From the guess (the reference cycle, or the route's trapezoids) stretched in time
       to the limit, IPOPT with the adaptive barrier strategy and the *penalty* line
       search. IPOPT's default filter can accept a two-cycle of full Newton steps for
       ever (measured: 70 iterations alternating between two points on HWFET); an exact
       penalty merit function must decrease, which a cycle cannot. Where this line
       search would need a restoration phase (it has none) it stops; the filter with
       the monotone barrier goes on from that point.
    3. From the same start, the filter line search with the monotone barrier strategy,
       then the adaptive one, then monotone with the full iteration budget.

    A planned cabin warm-up skips attempt 2 and begins with the adaptive filter attempt.

    Every attempt but the last is capped at :data:`FIRST_ATTEMPT_MAX_ITER` iterations, so
    a start that stalls costs seconds. ``max_attempts``: stop after that many of the
    attempts above (the warm start counts as one; default all); ``warm_max_iter``: the
    warm start's cap (default :data:`FIRST_ATTEMPT_MAX_ITER`). The returned solution
    counts the iterations and the solve time of all attempts.
    """
    attempts: list[Solution] = []

    def run(**kw) -> Solution:
        sol = nlp.solve(
            trip_time_limit_s=trip_time_limit_s,
            progress=progress,
            windows=windows,
            soc_floor=soc_floor,
            **kw,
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
    limit = trip_time_limit_s
    stretched = nlp.free_timing and limit is not None and math.isfinite(limit)
    if warm is not None:
        if stretched and warm.time_s[-1] > limit:
            # a neighbour's optimum at a looser limit (a Pareto front walking down) breaks
            # this one: stretched to it (UDDS, IPOPT: 15-18 iterations a point instead of
            # 18-21; stretching looser points too gave 13-14 there, but took FATROP's
            # blended NLP from 10-27 to 113-180 on three of them)
            warm = dataclasses.replace(warm, x=nlp.stretched(warm.x, limit * (1 - 1e-6)))
        sol = run(warm=warm, max_iter=warm_max_iter or cap)
        if sol.success:
            return done(sol, "the previous solution (warm start, primal and dual)")
    start = "the reference"
    x0 = None
    if stretched:
        t_start = _start_time_s(nlp, limit)
        x0 = nlp.scaled_start(t_start)
        start = (
            "the reference stretched to the time limit"
            if t_start >= limit
            else f"the reference stretched to {t_start:.0f} s (the least-energy pace is sooner "
            "than the limit)"
        )
    # (barrier, line search, cap): the penalty line search first (see above), except for a
    # planned warm-up, which is bang-bang (off, then full heat) and converges best with
    # the adaptive barrier and the filter (UDDS soaked at -6.7 °C: 422 iterations; the
    # penalty line search first: 722; monotone first: 572)
    order = [
        ("adaptive", "penalty", cap),
        ("monotone", "filter", cap),
        ("adaptive", "filter", 2 * cap),
        ("monotone", "filter", None),
    ]
    if nlp.hvac_control and nlp.comfort.cabin_warmup_s > 0:
        order = [order[2], order[1], order[3]]
    if max_attempts is not None:
        order = order[: max(max_attempts - len(attempts), 0)]
        if not order:
            return done(sol, "the previous solution (warm start, primal and dual)")
    for mu, line_search, max_iter in order:
        how = f"IPOPT {mu} barrier, {line_search} line search"
        sol = run(x0=x0, mu=mu, line_search=line_search, max_iter=max_iter)
        if not sol.success and line_search == "penalty" and sol.status == "Invalid_Option":
            # IPOPT's penalty line search has no restoration phase: where it would need
            # one it stops (this status), mostly close to the optimum; the filter with
            # the monotone barrier goes on from there
            sol = run(x0=sol.x, mu="monotone", max_iter=cap)
            how += ", then monotone with the filter from where it stopped"
        if sol.success:
            break
    return done(sol, f"{start}, {how}")


def _start_time_s(nlp: TripNLP, limit: float) -> float:
    """The trip time the start is stretched to: the limit, or, when even the slower of
    the guess and the no-stop bound's least-energy pace (:func:`best_pace_s`) is sooner,
    that (the limit then rarely binds; NREL surrogate at 1.5 × its duration: 120
    iterations instead of 792)."""
    guess = float(nlp.samples(nlp.x0)[1].sum())
    best = best_pace_s(nlp.vehicle, nlp.trip) + nlp.trip.dwell_total_s
    return min(limit, max(best, guess))


def _battery_paced_s(vehicle: Vehicle, trip: Trip, guess_s: float) -> float:
    """The trip time [s] at which the no-stop bound's SOC drop fits the battery's window,
    when the guess's ``guess_s`` does not (else ``guess_s``): a bisection up to the
    bound's least-energy pace."""
    b = vehicle.battery
    usable = b.initial_soc - b.min_soc
    if least_soc_drop(vehicle, trip, guess_s) <= usable:
        return guess_s
    lo, hi = guess_s, max(best_pace_s(vehicle, trip) + trip.dwell_total_s, guess_s)
    if not math.isfinite(hi):
        return guess_s
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if least_soc_drop(vehicle, trip, mid) > usable else (lo, mid)
    return hi


def minimum_time(
    vehicle: Vehicle,
    trip: Trip,
    comfort: Comfort = DEFAULT_COMFORT,
    guesses: list[np.ndarray] | None = None,
) -> float:
    """The shortest trip time (dwell included) the vehicle can achieve [s].

    ``guesses``: speed samples per phase to start from (e.g. the reference cycle's).
    Raises :class:`~evplan.errors.InfeasibleError` when no drive of the trip fits the
    battery's SOC window at any pace (known from a lower bound, before any solve) or the
    minimum-time problem fails.
    """
    short = _battery_too_small(vehicle, trip)
    if short:  # the minimum-time NLP would spend its budget on an infeasible problem
        raise InfeasibleError("no shortest trip time: " + short.removeprefix("infeasible: "))
    free = dataclasses.replace(
        trip,
        phases=[dataclasses.replace(ph, duration_s=None) for ph in trip.phases],
        trip_time_limit_s=None,
    )
    nlp = TripNLP(vehicle, free, comfort, objective="time")
    if guesses is not None:
        nlp.set_initial_speeds(guesses, [float(len(g) - 1) for g in guesses])
    # a trip the battery limits (the guess's pace drains it, by the no-stop bound) starts
    # at the pace the bound allows (long_highway, a Leaf: 1259 iterations from the
    # guess at half the limit, which runs the battery flat a third of the way)
    guess_s = float(nlp.samples(nlp.x0)[1].sum())
    paced_s = _battery_paced_s(vehicle, trip, guess_s)
    x0 = nlp.scaled_start(paced_s) if paced_s > guess_s else None
    # the filter with the monotone barrier: on this problem it is the faster (UDDS 118
    # iterations against 120, NEDC 116 against 190, WLTC 179 against 305 with the penalty
    # line search); the other attempts only when it fails
    sol = nlp.solve(x0=x0)
    if not sol.success:
        sol, _ = solve_with_starts(nlp, None)
    if not sol.success:
        raise InfeasibleError(
            f"cannot find the shortest trip time: the minimum-time problem failed ({sol.status})"
        )
    return float(sol.time_s[-1])
