"""Receding-horizon replanning: re-solve a short horizon every step, apply its start.

The loop (:func:`replan`) first solves the whole trip (the *full-horizon plan*: the
traffic-light optimum when the route has lights). Then, every ``step_s``, from the
measured position, speed, acceleration, SOC and time, it solves a horizon of
``horizon_s`` on a fixed grid of ``step_s`` intervals (:class:`HorizonNLP`), applies the
first interval to the plant, and repeats.

The horizon NLP is the trip NLP's stage (the same model ``step`` with the same
constraints: torque curve, motor speed, battery power, comfort and jerk, the speed limit
at the position) on a fixed time grid, with

* the objective: the SOC drop over the horizon;
* a **terminal constraint on the full-horizon plan**: the position at the horizon end is
  the plan's position at that time and the speed is the plan's speed there, both
  softened by L1 slacks with weights far above any energy figure (an exact penalty:
  zero whenever the plan can be rejoined). The plan's tail from its state at the horizon
  end is a feasible continuation that meets the trip time and every green window, so the
  loop can always finish as planned when undisturbed (the base-policy argument of the
  rollout / Ohio State hierarchical MPC; see docs/ocp_formulation.md); where a
  disturbance puts the vehicle behind, the slack lets it rejoin as soon as it can;
* traffic lights inside the horizon as bounds on the sample positions: before the chosen
  green window opens (one step of slack) the position stays before the light, after it
  closes it is past the light. The window is the plan's, re-read from the signal plan
  known at that time (a light that changes timing moves it).

The plant is the model's exact (not smoothed) ``step`` on the applied interval, with the
disturbances the planner does not know: a head-wind gust, a slower vehicle ahead (a cap
on the speed the vehicle can drive), a light whose timing shifts (the planner learns it
when it happens). The closed-loop trace is finally re-simulated with
:func:`evplan.simulate` as a check.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.driving.rules import interval_grade, on_road
from evplan.errors import InputError
from evplan.io import to_json
from evplan.model.equations import model_functions, state_names
from evplan.model.params import Vehicle
from evplan.model.simulate import SimulationResult, simulate, weather
from evplan.ocp.audit import AT_REST_MPS, TOLERANCES, audit_route_drive
from evplan.ocp.bounds import fastest_kinematic_s
from evplan.ocp.inputs import as_route, as_vehicle, check_comfort
from evplan.ocp.lights import DEFAULT_MARGIN_S, LightsResult, optimize_lights
from evplan.ocp.problem import TripNLP, check_solver, solver_for, start_state
from evplan.ocp.result import DEFAULT_COMFORT, OcpResult, PlanResult, clean
from evplan.ocp.road import optimize_route, trip_from_route
from evplan.ocp.stage import Road, layout_of, stage_function
from evplan.ocp.strategy import solve_with_starts
from evplan.ocp.transcription import (
    HORIZON_SETTINGS,
    SolverSettings,
    Transcription,
    dynamics_rows,
    interruptible,
    vehicle_rows,
)
from evplan.ocp.trip import Comfort, check_trip_time
from evplan.routes.route import Route, TrafficLight
from evplan.routes.signals import crossings
from evplan.units import kmh_to_mps, mps_to_kmh, s_to_ms
from evplan.validate import number

#: Terminal slack weights: %-pt of SOC per metre behind the plan, per m/s off its speed.
TERMINAL_WEIGHT_PER_M = 0.05
TERMINAL_WEIGHT_PER_MPS = 0.05

#: The most intervals of a horizon NLP (the hindsight optimum's grid is coarsened to it).
MAX_HORIZON_INTERVALS = 2000

#: Two hindsight optima closer than this (relative) are a tie, kept as the closed loop's
#: choices: the same green phases solved twice differ by round-off only, and the label
#: flipped between solvers (1.4e-7 apart on three_lights with a gust and a lead vehicle).
HINDSIGHT_TIE = 1e-6

#: The lag behind (or lead on) the tracked plan beyond which the rest of the trip is
#: re-solved [m] (measured: docs/ocp_formulation.md, "Re-solving the rest of the trip").
DEFAULT_RESOLVE_LAG_M = 20.0
#: Re-solves of the rest of a trip: one interval per this much road, at least
#: :data:`RESOLVE_MIN_INTERVALS` per leg.
RESOLVE_SPACING_M = 25.0
RESOLVE_MIN_INTERVALS = 8
#: No re-solve within this far of the next stop sign, light or the end [m] (the leg left
#: is too short to plan), nor this soon after the previous one [s] (twice as long after
#: each failed one: a rest that no longer fits is not tried every few seconds).
RESOLVE_MIN_LEG_M = 30.0
#: A re-solved rest ends this much before the limit per stop sign ahead [s].
RESOLVE_STOP_RESERVE_S = 3.0
RESOLVE_COOLDOWN_S = 5.0
#: The figures recorded per re-solve.
_RESOLVE_COLUMNS = ("time_at_s", "position_m", "lag_m", "success", "iterations", "time_s")


@dataclass(frozen=True)
class Disturbance:
    """Something the planner does not know in advance.

    ``kind``:

    * ``"gust"``: a head wind of ``value`` [m/s] from ``start_s`` to ``end_s``;
    * ``"lead"``: a slower vehicle ahead caps the speed at ``value`` [m/s] from
      ``start_s`` to ``end_s``;
    * ``"light"``: at ``start_s`` light number ``light`` (1-based) shifts its timing by
      ``value`` [s] (``end_s`` unused).
    """

    kind: str
    start_s: float
    end_s: float
    value: float
    light: int = 0

    def __post_init__(self) -> None:
        if self.kind not in ("gust", "lead", "light"):
            raise InputError(
                f"disturbance kind must be gust, lead or light, got {self.kind!r}",
                source=self.kind if self.kind in ("gust", "lead", "light") else "disturbance",
            )
        for name in ("start_s", "end_s", "value"):
            x = getattr(self, name)
            if not (isinstance(x, int | float) and math.isfinite(x)):
                raise InputError(
                    f"{name} must be a number, got {x!r}",
                    source=self.kind if self.kind in ("gust", "lead", "light") else "disturbance",
                )
        if self.kind != "light" and self.end_s <= self.start_s:
            raise InputError(
                f"{self.kind}: end ({self.end_s:g} s) must be after start ({self.start_s:g} s)",
                source=self.kind if self.kind in ("gust", "lead", "light") else "disturbance",
            )
        if self.kind == "lead" and not 0 <= self.value <= kmh_to_mps(250.0):
            raise InputError(
                f"speed must be in [0, 250] km/h, got {mps_to_kmh(self.value):g}",
                source=self.kind if self.kind in ("gust", "lead", "light") else "disturbance",
            )
        if self.kind == "light" and abs(self.value) > 3600:
            raise InputError(
                f"a timing shift must be at most an hour either way, got {self.value:g} s",
                source="light",
            )
        if self.start_s < 0:
            raise InputError(
                f"the time must not be negative, got {self.start_s:g} s",
                source=self.kind if self.kind in ("gust", "lead", "light") else "disturbance",
            )
        if self.kind == "gust" and abs(self.value) > 40:
            raise InputError(
                f"|wind| must be at most 40 m/s, got {self.value:g}",
                source=self.kind if self.kind in ("gust", "lead", "light") else "disturbance",
            )

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s

    def describe(self) -> str:
        if self.kind == "gust":
            return f"head-wind gust {self.value:g} m/s from {self.start_s:g} to {self.end_s:g} s"
        if self.kind == "lead":
            return (
                f"slower vehicle ahead: at most {mps_to_kmh(self.value):.0f} km/h from "
                f"{self.start_s:g} to {self.end_s:g} s"
            )
        return f"light #{self.light} shifts its timing by {self.value:+g} s at {self.start_s:g} s"


def parse_disturbance(kind: str, text: str) -> Disturbance:
    """``gust``/``lead``: ``"START,END,VALUE"``; ``light``: ``"LIGHT,AT_S,SHIFT_S"``."""
    parts = text.split(",")
    what = {"light": "LIGHT,AT_S,SHIFT_S", "lead": "START_S,END_S,SPEED_KMH"}.get(
        kind, "START_S,END_S,WIND_MPS"
    )
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        nums = []
    if len(nums) != 3:
        raise InputError(f"must be {what} (three numbers), got {text!r}", source=kind)
    if kind == "light":
        if nums[0] != int(nums[0]) or nums[0] < 1:
            raise InputError(f"LIGHT must be 1, 2, ..., got {parts[0]!r}", source=kind)
        return Disturbance("light", nums[1], nums[1], nums[2], light=int(nums[0]))
    value = kmh_to_mps(nums[2]) if kind == "lead" else nums[2]  # lead speed given in km/h
    return Disturbance(kind, nums[0], nums[1], value)


def _known_lights(route: Route, disturbances, t_s: float) -> tuple[TrafficLight, ...]:
    """The signal plans as known at ``t_s`` (shifts that happened by then applied)."""
    lights = list(route.lights)
    for d in disturbances:
        if d.kind == "light" and d.start_s <= t_s:
            lt = lights[d.light - 1]
            lights[d.light - 1] = dataclasses.replace(lt, offset_s=lt.offset_s + d.value)
    return tuple(lights)


def lights_in_force(route: Route, disturbances, cycle: DriveCycle) -> Route:
    """``route`` with each light at the signal timing in force when ``cycle`` passes it:
    a timing shift at ``AT_S`` applies to a crossing from ``AT_S`` on, not before."""
    if not route.lights:
        return route
    passing = crossings(cycle, route.lights)["passing_time_s"].to_numpy()
    lights = tuple(
        _known_lights(route, disturbances, float(t) if np.isfinite(t) else math.inf)[i]
        for i, t in enumerate(passing)
    )
    return dataclasses.replace(route, lights=lights)


def _wind_at(disturbances, t_s: float) -> float:
    """Head wind of the gusts active at ``t_s`` [m/s]."""
    return float(sum(d.value for d in disturbances if d.kind == "gust" and d.active(t_s)))


def _earliest_arrival_s(distance_m: float, v: float, v_top: float, comfort: Comfort) -> float:
    """Time to cover ``distance_m`` from speed ``v`` accelerating at the comfort bound
    up to ``v_top`` (optimistic: no power limit) [s]."""
    a = comfort.max_acceleration_mps2
    v = min(max(v, 0.0), v_top)
    d_acc = (v_top**2 - v**2) / (2 * a)
    if distance_m <= d_acc:
        return (-v + math.sqrt(v**2 + 2 * a * distance_m)) / a
    return (v_top - v) / a + (distance_m - d_acc) / v_top


def _earliest_stop_s(distance_m: float, v: float, v_top: float, comfort: Comfort) -> float:
    """Time to come to rest ``distance_m`` ahead from speed ``v``: accelerate at the
    comfort bound (up to ``v_top``), then brake at it (optimistic: no power limit) [s]."""
    a, b = comfort.max_acceleration_mps2, comfort.max_deceleration_mps2
    v = max(v, 0.0)
    d = max(distance_m, 0.0)
    if v**2 / (2 * b) >= d:  # braking now is all there is
        return v / b
    v_p = math.sqrt((d + v**2 / (2 * a)) / (1 / (2 * a) + 1 / (2 * b)))
    if v_p <= v_top:
        return (v_p - v) / a + v_p / b
    cruise = d - (v_top**2 - v**2) / (2 * a) - v_top**2 / (2 * b)
    return (v_top - v) / a + cruise / v_top + v_top / b


class HorizonNLP:
    """The receding-horizon NLP of a route: ``n_intervals`` fixed steps of ``step_s``.

    Variables: speeds ``v_{-1} … v_N`` (``v_{-1}``, ``v_0`` fixed by bounds to the
    measured state: ``v_{-1} = v_0 − a_0·h`` carries the measured acceleration into the
    jerk bound), positions ``s_0 … s_N`` (``s_0`` fixed), SOC ``soc_0 … soc_N``
    (``soc_0`` fixed), and the two terminal slacks. Built once; each :meth:`solve` only
    changes bounds, so IPOPT is warm-started from the previous plan shifted by one step.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        route: Route,
        *,
        n_intervals: int = 30,
        step_s: float = 1.0,
        comfort: Comfort = DEFAULT_COMFORT,
        wind_mps: np.ndarray | None = None,
        settings: SolverSettings = HORIZON_SETTINGS,
        solver: str = "ipopt",
    ):
        if not (isinstance(n_intervals, int) and 2 <= n_intervals <= MAX_HORIZON_INTERVALS):
            raise InputError(
                f"must be an integer in [2, {MAX_HORIZON_INTERVALS}], got {n_intervals!r}",
                source="horizon",
            )
        if not (isinstance(step_s, int | float) and 0.05 <= step_s <= 10):
            raise InputError(f"must be in [0.05, 10] s, got {step_s!r}", source="step_s")
        t0 = time.perf_counter()
        self.vehicle, self.route, self.comfort = vehicle, route, comfort
        self.n, self.h = N, h = n_intervals, float(step_s)
        trip, self.grade_fn = trip_from_route(route, 1.0)  # the route's smooth road
        b = vehicle.battery
        self.p = vehicle.parameter_vector()
        layout = layout_of(vehicle)
        self.pairs = len(layout.states)
        self.blocks_states = layout.states  # the model's states after the SOC, in order
        tr = Transcription(layout, N)
        v_max = _top_speed(route)
        # layout: v_{-1..N} | s_0..N | soc_0..N | e_s, e_v | each further state _0..N
        V = tr.variables(N + 2, 0.0, v_max, 0.0)  # V[k + 1] is v_k
        S = tr.variables(N + 1, 0.0, route.length_m, 0.0)
        Q = tr.variables(N + 1, b.min_soc, b.max_soc, 0.0)
        E = tr.variables(2, 0.0, np.inf, 0.0)
        X = {"soc": Q} | {st: tr.variables(N + 1, -1e3, 1e3, 0.0) for st in layout.states}
        self.iv, self.is_, self.isoc, self.ie = int(V[0]), int(S[0]), int(Q[0]), int(E[0])
        self.iu = int(X[layout.states[0]][0]) if layout.states else self.ie + 2
        k = np.arange(N)
        for name, cols in (("v_prev", V[k]), ("v", V[k + 1]), ("v_next", V[k + 2])):
            tr.stage_input(name, cols)
        tr.stage_input("h_prev", -1, h)
        tr.stage_input("h", -1, h)
        tr.stage_input("q", S[k])
        tr.stage_input("q_next", S[k + 1])
        if wind_mps is not None:  # known head wind per interval (the hindsight optimum)
            tr.stage_input("wind_mps", -1, np.asarray(wind_mps, float))
        for st, cols in X.items():
            tr.stage_input(st, cols[k])
            tr.stage_input(f"{st}_next", cols[k + 1])
        dynamics_rows(tr, k)
        vehicle_rows(tr, k, vehicle, comfort)
        # s_{k+1} − s_k − distance_k = 0; the speed limit at every sample
        tr.rows(k, "distance", 0.0, 0.0, coef=-1.0, x_terms=((1.0, S[k + 1]), (-1.0, S[k])))
        tr.rows(k, "limit_excess", -np.inf, 0.0)
        # terminal, one row triple per sample, only one active per solve (the horizon end,
        # or the plan's arrival when that is earlier):
        # s_k + e_s >= s_ref ; v_k - e_v <= v_ref ; v_k + e_v >= v_ref (and below)
        r = tr.new_rows(3 * (N + 1), -np.inf, np.inf)
        kk = np.arange(N + 1)
        e_s, e_v = np.full(N + 1, E[0]), np.full(N + 1, E[1])
        tr.add_x_terms(np.r_[r[0::3], r[0::3]], ((1.0, np.r_[S[kk], e_s]),))
        tr.add_x_terms(
            np.r_[r[1::3], r[1::3]],
            ((np.r_[np.ones(N + 1), -np.ones(N + 1)], np.r_[V[kk + 1], e_v]),),
        )
        tr.add_x_terms(np.r_[r[2::3], r[2::3]], ((1.0, np.r_[V[kk + 1], e_v]),))
        self.terminal_row0 = int(r[0])
        # and s_k - e_s <= s_ref: not ahead of the plan either (with "at least" alone the
        # loop ran 336 m ahead on hilly_commute's descent, then crawled to meet the plan at
        # the next stop: +1.5 % of the plan's SOC drop undisturbed, against +0.2 %)
        r4 = tr.new_rows(N + 1, -np.inf, np.inf)
        tr.add_x_terms(
            np.r_[r4, r4], ((np.r_[np.ones(N + 1), -np.ones(N + 1)], np.r_[S[kk], e_s]),)
        )
        self.ahead_row0 = int(r4[0])
        tr.minimise(  # the SOC drop [%-pt] and the terminal slacks
            x={
                int(Q[0]): 100.0,
                int(Q[N]): -100.0,
                int(E[0]): TERMINAL_WEIGHT_PER_M,
                int(E[1]): TERMINAL_WEIGHT_PER_MPS,
            }
        )
        road = Road(
            positional=True,
            grade=trip.phases[0].grade,
            elevation=trip.phases[0].elevation_m,
            speed_limit_mps=trip.phases[0].speed_limit_mps,
            wind=wind_mps is not None,
        )
        stage, _ = stage_function(vehicle, road)
        self.nlp = tr.build(
            stage, self.p.size, settings, progress=False, solver=solver_for(solver, "horizon")
        )
        self.blocks = self.nlp.blocks
        self.lbx, self.ubx, self.lbg, self.ubg = (
            self.nlp.lbx,
            self.nlp.ubx,
            self.nlp.lbg,
            self.nlp.ubg,
        )
        self.nlp.solver(warm=True)
        self.build_time_s = time.perf_counter() - t0
        self._last = None

    def solve(
        self,
        *,
        t_s: float,
        position_m: float,
        speed_mps: float,
        acceleration_mps2: float,
        soc: float,
        reference: Callable[[float], tuple[float, float]],
        windows: list[tuple[TrafficLight, float, float]],
        arrival_s: float = math.inf,
        polarization_v: tuple[float, ...] = (),
        holds: list[tuple[float, float]] = (),
        reached: list[tuple[float, float]] = (),
        caps: list[tuple[float, float, float]] = (),
        x0: np.ndarray | None = None,
        mu: str = "monotone",
        line_search: str = "filter",
    ) -> dict:
        """One replan from the measured state.

        ``reference(t) -> (position_m, speed_mps)`` of the full-horizon plan, whose
        arrival time is ``arrival_s``: the terminal condition applies at the horizon end or
        at the first sample after the arrival, whichever is earlier (so the closed loop
        cannot put the arrival off as its horizon slides past it);
        ``polarization_v``: the model's states after the SOC as measured (the voltage of
        each RC pair of an RC battery [V], a thermal model's cabin and pack temperature
        [°C]);
        ``holds``: ``(position_m, until_s)`` of every stop sign not yet left: the drive
        stays at or before it at every sample up to ``until_s`` (infinite until the
        vehicle has stood there; then the end of its dwell);
        ``windows``: ``(light, green_onset_s, green_end_s)`` of every light not yet
        passed: the green phase to pass it in. The positions are bounded at the samples
        (before the light up to the first sample at or after ``onset + step``, past it
        from the last sample before ``end − step``), so the crossing, somewhere between
        two samples, is inside the green phase;
        ``reached``: ``(position_m, from_s)``: at or past the position at every sample
        from ``from_s`` on; ``caps``: ``(from_s, to_s, speed_mps)``: at most that speed
        at the samples in ``(from_s, to_s]`` (both known only to the hindsight optimum);
        ``x0``: the primal start (default: the previous plan one step on).
        """
        N, h = self.n, self.h
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        v0 = max(speed_mps, 0.0)
        fix = {
            self.iv: v0 - acceleration_mps2 * h,
            self.iv + 1: v0,
            self.is_: position_m,
            self.isoc: soc,
        }
        if len(polarization_v) != self.pairs:
            raise InputError(
                f"expected {self.pairs} polarisation voltages, got {len(polarization_v)}",
                source="polarization_v",
            )
        for j, u in enumerate(polarization_v):
            fix[self.iu + j * (N + 1)] = float(u)
        for i, val in fix.items():
            lbx[i] = ubx[i] = val
        lbx[self.iv] = min(lbx[self.iv], ubx[self.iv])
        t_k = t_s + h * np.arange(N + 1)
        lo_s, hi_s = lbx[self.is_ : self.is_ + N + 1], ubx[self.is_ : self.is_ + N + 1]
        for lt, onset, end in windows:
            x = lt.position_m
            if position_m >= x:
                continue
            before = (t_k < onset + h) & (np.arange(N + 1) > 0)  # not yet: stay before it
            after = t_k > end - h  # too late: be past it
            hi_s[before] = np.minimum(hi_s[before], x)
            lo_s[after] = np.maximum(lo_s[after], x)
        for x, until in holds:
            held = (t_k <= until + 1e-9) & (np.arange(N + 1) > 0)  # at rest there at until
            hi_s[held] = np.minimum(hi_s[held], x)
        for x, since in reached:
            lo_s[t_k >= since - 1e-9] = np.maximum(lo_s[t_k >= since - 1e-9], x)
        v_hi = ubx[self.iv + 1 : self.iv + N + 2]
        for a, b, cap in caps:
            on = (t_k > a + 1e-9) & (t_k <= b + 1e-9) & (np.arange(N + 1) > 0)
            v_hi[on] = np.minimum(v_hi[on], cap)
        lo_s[0] = hi_s[0] = position_m
        lo_s[:] = np.minimum(lo_s, hi_s)  # an infeasible pair is left to the slack/solver
        k_end = N if t_k[-1] <= arrival_s else int(np.argmax(t_k >= arrival_s - 1e-9))
        k_end = max(k_end, 1)
        s_ref, v_ref = reference(t_k[k_end])
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        r = self.terminal_row0 + 3 * k_end
        lbg[r], ubg[r + 1], lbg[r + 2] = s_ref, v_ref, v_ref
        ubg[self.ahead_row0 + k_end] = s_ref
        if x0 is None:
            x0 = self._shifted_start(lbx, ubx, v0, position_m, soc, polarization_v)
        else:
            x0 = np.clip(x0, lbx, ubx)
        last = self._last
        raw = self.nlp.run(
            self.p,
            x0=x0,
            lbx=lbx,
            ubx=ubx,
            lbg=lbg,
            ubg=ubg,
            duals=(last["lam_g"], last["lam_x"]) if last is not None else None,
            mu=mu,
            line_search=line_search,
        )
        x = raw.x
        out = {
            "success": raw.success,
            "status": raw.status,
            "solver": raw.solver,
            "iterations": raw.iterations,
            "solve_time_s": raw.solve_time_s,
            "speed_mps": x[self.iv + 1 : self.iv + N + 2].copy(),
            "position_m": x[self.is_ : self.is_ + N + 1].copy(),
            "terminal_slack_m": float(x[self.ie]),
            "terminal_slack_mps": float(x[self.ie + 1]),
            "x": x,
            "lam_g": raw.lam_g,
            "lam_x": raw.lam_x,
        }
        if out["success"]:
            self._last = out
        return out

    def _shifted_start(self, lbx, ubx, v0, s0, soc0, u0=()) -> np.ndarray:
        """The previous plan one step on (the last interval repeated), else a standstill
        guess; clipped to the bounds."""
        N = self.n
        if self._last is None:
            x = np.r_[
                np.full(N + 2, v0),
                s0 + v0 * self.h * np.arange(N + 1),
                np.full(N + 1, soc0),
                0.0,
                0.0,
                *[np.full(N + 1, float(u)) for u in u0],
            ]
        else:
            prev = self._last["x"]

            def shift(a):
                return np.r_[a[1:], a[-1]]

            v = shift(prev[self.iv : self.iv + N + 2])
            s = shift(prev[self.is_ : self.is_ + N + 1])
            q = shift(prev[self.isoc : self.isoc + N + 1])
            us = [
                shift(prev[self.iu + j * (N + 1) : self.iu + (j + 1) * (N + 1)])
                for j in range(self.pairs)
            ]
            x = np.r_[v, s, q, prev[self.ie : self.ie + 2], *us]
        return np.clip(x, lbx, ubx)


#: The hindsight optimum: one solve of the whole trip, cold (from the closed loop); the
#: penalty line search first, then the filter (see :func:`evplan.ocp.strategy.solve_with_starts`).
HINDSIGHT_SETTINGS = SolverSettings(tol=1e-8, acceptable_tol=1e-6, max_iter=400, warm_mu_init=1e-4)
HINDSIGHT_ATTEMPTS = (("adaptive", "penalty"), ("monotone", "filter"))


@dataclass(frozen=True)
class Hindsight:
    """The least-SOC drive of a route knowing every disturbance in advance.

    Attributes
    ----------
    success : bool
        Solved, arrived and the re-simulated drive keeps every rule (``violations``).
    simulation : SimulationResult or None
        :func:`evplan.simulate` of the drive (with the gusts as wind).
    soc_drop : float
        Its re-simulated SOC drop [-] (nan on failure).
    """

    success: bool
    status: str
    message: str
    simulation: SimulationResult | None
    soc_drop: float
    iterations: int
    solve_time_s: float
    step_s: float
    violations: tuple[str, ...] = ()
    #: whose green phases, stop times and trip time it kept ("closed loop" or "plan")
    choices: str = "closed loop"
    #: per light, the signal cycles its green phase was moved by from those (0: kept)
    phase_shift: tuple[int, ...] = ()

    @property
    def green_phases(self) -> str:
        """Whose green phases it passes the lights in, in words."""
        moved = [
            f"light {i + 1} {'one' if abs(k) == 1 else abs(k)} cycle{'s' if abs(k) > 1 else ''} "
            f"{'earlier' if k < 0 else 'later'}"
            for i, k in enumerate(self.phase_shift)
            if k
        ]
        return f"the {self.choices}'s green phases" + (f" ({', '.join(moved)})" if moved else "")


def hindsight_optimum(
    vehicle: Vehicle,
    route: Route,
    trip_time_s: float,
    disturbances,
    closed_loop: SimulationResult,
    *,
    comfort: Comfort = DEFAULT_COMFORT,
    margin_s: float = DEFAULT_MARGIN_S,
    step_s: float = 1.0,
    choices_from: SimulationResult | None = None,
    choices: str = "closed loop",
    phase_shift: tuple[int, ...] = (),
    attempts: int | None = None,
    solver: str = "ipopt",
) -> Hindsight:
    """The whole trip solved once, knowing the disturbances a closed loop met.

    The horizon NLP (:class:`HorizonNLP`, the same stage and rules) over the whole trip
    on a fixed grid of ``step_s`` (coarsened to :data:`MAX_HORIZON_INTERVALS` intervals),
    from rest at the start to rest at the end in the closed loop's trip time (at most
    ``trip_time_s``: the auxiliaries and the HVAC draw while the clock runs, so a longer
    drive is not comparable), with the gusts as the
    head wind of every interval, a slower vehicle ahead as a cap on the speed while it is
    there, and the signal plans as they turned out. The combinatorial choices are the
    closed loop's (``closed_loop``): each light is passed in the green phase the loop
    passed it in, and the vehicle stands at each stop sign when the loop did. So it is an
    upper bound on the best drive with full knowledge (another window or stop time may
    do better) and the energy the loop spends above it is what not knowing cost it.
    Started from the samples of the drive whose choices it keeps: ``closed_loop``, or
    ``choices_from``, another drive of the route (the plan's simulation) whose green
    phases, stop times and trip time are kept instead; ``choices`` names it.
    ``phase_shift``: per light, move its green phase by that many signal cycles (the
    neighbouring choices :func:`replan` tries); ``attempts``: of
    :data:`HINDSIGHT_ATTEMPTS`, at most that many (default all).
    """
    chosen = closed_loop if choices_from is None else choices_from
    t0 = time.perf_counter()
    # the loop's own trip time: the auxiliaries and the HVAC draw while the clock runs, so
    # a drive that lasts longer (standing at the end) is not comparable
    duration = min(chosen.summary["duration_s"], trip_time_s)
    n = math.ceil(duration / step_s - 1e-9)
    h = step_s
    if n * h > trip_time_s + 1e-9:
        n -= 1
    if n > MAX_HORIZON_INTERVALS:
        n, h = MAX_HORIZON_INTERVALS, duration / MAX_HORIZON_INTERVALS
    t_k = h * np.arange(n + 1)
    wind = np.array([_wind_at(disturbances, t) for t in t_k])
    nlp = HorizonNLP(
        vehicle,
        route,
        n_intervals=n,
        step_s=h,
        comfort=comfort,
        wind_mps=0.5 * (wind[1:] + wind[:-1]),
        settings=HINDSIGHT_SETTINGS,
        solver=solver_for(solver, "trip"),  # a whole trip solved cold, like a plan
    )
    cyc, loop = chosen.cycle, closed_loop.cycle
    final = lights_in_force(route, disturbances, cyc)
    windows = []
    if final.lights:
        for lt, lo, hi in _green_phases(final.lights, cyc, phase_shift):
            windows.append((lt, lo + margin_s, hi - margin_s))
    holds, reached, caps = [], [], []
    for x, dwell in route.stops:  # at rest there for the dwell, from when the loop got there
        there = (np.abs(cyc.distance_m - x) < STOP_TOLERANCE_M) & (cyc.speed_mps < AT_REST_MPS)
        if there.any():
            t_arr = h * math.ceil(float(cyc.time_s[there].min()) / h - 1e-9)
            t_end = t_arr + h * math.ceil(dwell / h - 1e-9)
            holds.append((x, t_end))
            reached.append((x - 0.5 * STOP_TOLERANCE_M, t_arr))
            caps.append((t_arr - 0.5 * h, t_end, 0.0))
    for d in disturbances:  # a slower vehicle ahead: at most its speed, from when the loop
        if d.kind != "lead":  # got down to it (the loop brakes to it at the comfort bound)
            continue
        slow = (loop.time_s > d.start_s) & (loop.time_s <= d.end_s) & (loop.speed_mps <= d.value)
        since = float(loop.time_s[slow].min()) if slow.any() else d.start_s
        caps.append((since - 0.5 * h, d.end_s, d.value))
    ts = chosen.timeseries  # the start: the drive whose choices are kept
    tl = ts["time_s"].to_numpy()

    def loop_at(col, default):
        return np.interp(t_k, tl, ts[col].to_numpy()) if col in ts else np.full(n + 1, default)

    v = np.interp(t_k, tl, cyc.speed_mps)
    start = start_state(vehicle)
    further = [  # that drive's own states where its time series has them
        loop_at(st if st in ts or nlp.pairs > 1 else "polarization_voltage_v", start[st])
        for st in nlp.blocks_states
    ]
    x0 = np.r_[
        v[0],
        v,
        np.interp(t_k, tl, cyc.distance_m),
        loop_at("soc", start["soc"]),
        0.0,
        0.0,
        *further,
    ]
    iterations = 0
    for mu, line_search in HINDSIGHT_ATTEMPTS[:attempts]:
        sol = nlp.solve(
            t_s=0.0,
            position_m=0.0,
            speed_mps=0.0,
            acceleration_mps2=0.0,
            soc=start["soc"],
            reference=lambda _t: (route.length_m, 0.0),
            windows=windows,
            polarization_v=tuple(start[st] for st in nlp.blocks_states),
            holds=holds,
            reached=reached,
            caps=caps,
            x0=x0,
            mu=mu,
            line_search=line_search,
        )
        iterations += sol["iterations"]
        if sol["success"]:
            break
    sol["iterations"] = iterations
    dt = time.perf_counter() - t0
    reached_end = sol["terminal_slack_m"] < TOLERANCES["position_m"]
    if not (sol["success"] and reached_end):
        why = sol["status"] if not sol["success"] else "it does not reach the end in time"
        return Hindsight(
            False,
            sol["status"],
            f"no hindsight optimum: {why}",
            None,
            math.nan,
            sol["iterations"],
            dt,
            h,
            choices=choices,
            phase_shift=tuple(phase_shift),
        )
    speeds = np.maximum(sol["speed_mps"], 0.0)
    drive = DriveCycle(
        name=f"{route.name}_hindsight",
        time_s=t_k,
        speed_mps=np.where(speeds < 1e-7, 0.0, speeds),
        provenance=f"evplan hindsight optimum on {route.name} (disturbances known)",
    )
    sim = simulate(vehicle, on_road(drive, nlp.grade_fn).replace(wind_speed_mps=wind))
    violations = _audit(sim, route, disturbances, trip_time_s, margin_s, comfort, h)
    ok = not violations
    return Hindsight(
        ok,
        sol["status"],
        "" if ok else "the hindsight optimum breaks: " + "; ".join(violations),
        sim,
        sim.summary["soc_drop"],
        sol["iterations"],
        dt,
        h,
        violations,
        choices,
        tuple(phase_shift),
    )


def _neighbouring_phases(
    best: Hindsight, drive, vehicle, route, trip_time_s, disturbances, loop, kw, say
) -> Hindsight:
    """A local search over the hindsight's green phases: each light in turn one signal
    cycle earlier, then later, than the best so far, kept where the SOC drop is lower by
    more than :data:`HINDSIGHT_TIE` (a sequence of windows no drive in the trip time can
    keep fails its solve and is passed over). Another light's window or a stop time may
    still do better: the hindsight stays an upper bound, a tighter one."""
    final = lights_in_force(route, disturbances, drive.cycle)
    n = len(final.lights)
    if not n:
        return best
    say(f"hindsight: the neighbouring green phases of {n} light(s)")
    duration = min(drive.summary["duration_s"], trip_time_s)
    shift = list(best.phase_shift) or [0] * n
    for i in range(n):
        for k in (-1, 1):
            trial = shift.copy()
            trial[i] += k
            phases = _green_phases(final.lights, drive.cycle, trial)
            windows = [(lt.position_m, lo, hi) for lt, lo, hi in phases]
            if not _windows_reachable(windows, route, duration, kw["comfort"], kw["margin_s"]):
                continue
            hs = hindsight_optimum(
                vehicle,
                route,
                trip_time_s,
                disturbances,
                loop,
                choices_from=drive,
                choices=best.choices,
                phase_shift=tuple(trial),
                attempts=1,  # a trial, not a need: one attempt
                **kw,
            )
            if hs.success and hs.soc_drop < best.soc_drop * (1 - HINDSIGHT_TIE):
                best, shift = hs, trial
                break
    return best


def _green_phases(lights, cycle: DriveCycle, shift=()) -> list[tuple[TrafficLight, float, float]]:
    """``(light, onset_s, end_s)``: the green phase ``cycle`` passes each light in, moved by
    ``shift[i]`` signal cycles (none where ``shift`` is short)."""
    passing = crossings(cycle, lights)["passing_time_s"].to_numpy()
    shift = list(shift) + [0] * (len(lights) - len(shift))
    out = []
    for lt, tp, k in zip(lights, passing, shift, strict=True):
        lo, hi = lt.green_at(tp)
        out.append((lt, lo + k * lt.cycle_s, hi + k * lt.cycle_s))
    return out


def _windows_reachable(windows, route: Route, duration_s: float, comfort, margin_s) -> bool:
    """Whether a drive from rest at 0 s might pass each light (``(position_m, onset_s,
    end_s)``) inside its green phase and reach the end by ``duration_s``: the earliest
    passing times at the comfort bound's acceleration from the start and at the top
    speed between lights, the dwells included (optimistic: a False is certain)."""
    v_top = _top_speed(route)
    x_prev, t = 0.0, 0.0
    ends = [*sorted(windows), (route.length_m, -math.inf, duration_s + margin_s)]
    for j, (x, lo, hi) in enumerate(ends):
        dwell = sum(d for xs, d in route.stops if x_prev < xs <= x)
        # from rest at the start; at the top speed on from a light (optimistic)
        travel = _earliest_arrival_s(x, 0.0, v_top, comfort) if j == 0 else (x - x_prev) / v_top
        t = max(t + travel + dwell, lo + margin_s)
        if t > hi - margin_s:
            return False
        x_prev = x
    return True


def _audit(sim, route, disturbances, trip_time_s, margin_s, comfort, step_s) -> tuple[str, ...]:
    """A drive of the route with the disturbances against every rule: the lights with
    the timing in force when it passes them (:func:`lights_in_force`), the comfort bounds
    except where a slower vehicle ahead sets the speed."""
    return tuple(
        audit_route_drive(
            sim,
            lights_in_force(route, disturbances, sim.cycle),
            trip_time_limit_s=trip_time_s,
            margin_s=margin_s,
            comfort=comfort,
            exempt=_led(disturbances, step_s),
        )
    )


def _led(disturbances, step_s: float):
    """The times a slower vehicle ahead sets the speed (the driver brakes as it must:
    exempt from the comfort bounds)."""
    leads = [(d.start_s, d.end_s + step_s) for d in disturbances if d.kind == "lead"]

    def led(t):
        t = np.asarray(t)
        return np.any([(t > a) & (t <= b) for a, b in leads], axis=0) if leads else t < 0

    return led


@dataclass(frozen=True, eq=False)
class ReplanResult(PlanResult):
    """A closed-loop receding-horizon run.

    Attributes
    ----------
    trace : pandas.DataFrame
        One row per step: ``time_s, position_m, speed_mps, acceleration_mps2, soc``
        (the plant's state at the step start), the plan's position there, the applied
        speed command, and the replan's ``solve_time_s, iterations, success, status,
        terminal_slack_m``.
    plan : OcpResult
        The full-horizon plan (the undisturbed optimum) the loop tracks at its horizon end.
    simulation : SimulationResult
        :func:`evplan.simulate` of the closed-loop trace (with the gusts as wind).
    """

    route: Route
    vehicle: Vehicle
    trip_time_limit_s: float
    horizon_s: float
    step_s: float
    disturbances: tuple[Disturbance, ...]
    plan: OcpResult
    trace: pd.DataFrame
    simulation: SimulationResult | None
    plant_soc_drop: float
    arrived: bool
    build_time_s: float
    #: the rules the closed loop breaks, one line each (a failure)
    violations: tuple[str, ...] = ()
    #: one row per re-solve of the rest of the trip (:func:`resolve_rest`): when, where,
    #: the lag that asked for it [m], success, iterations and time, build included [s]
    resolves: pd.DataFrame | None = None
    #: the lag that asks for a re-solve [m] (None: never re-solved)
    resolve_lag_m: float | None = None
    #: the whole trip solved knowing the disturbances (:func:`hindsight_optimum`)
    hindsight: Hindsight | None = None
    #: the undisturbed plan solved the same way (on the hindsight's time grid, with the
    #: plan's green phases and stop times): the reference of both costs below
    hindsight_plan: Hindsight | None = None
    #: what the loop's time grid can cost at the stop signs and the end
    #: (:func:`grid_reserve_s`) [s], and how much of it the plan kept inside the limit
    grid_reserve_needed_s: float = 0.0
    grid_reserve_s: float = 0.0
    #: where the plant's battery reached ``min_soc`` (time [s], position [m]) and the loop
    #: stopped, or None
    depleted_at: tuple[float, float] | None = None

    FILES: ClassVar[tuple[str, ...]] = ("closed_loop.csv", "timeseries.csv", "summary.json")

    @property
    def success(self) -> bool:
        """Arrived, and the re-simulated closed loop keeps every rule asked for: limits,
        lights with their margin, the trip time, the battery, the comfort bounds."""
        return bool(self.arrived and self.simulation is not None and not self.violations)

    @property
    def final_route(self) -> Route:
        """The route with the signal plans as known at the end (timing shifts applied; a
        crossing before a shift is judged by :func:`lights_in_force`)."""
        return dataclasses.replace(
            self.route, lights=_known_lights(self.route, self.disturbances, math.inf)
        )

    @property
    def message(self) -> str:
        """Why the closed loop failed (empty on success), in words."""
        if not self.plan.success:
            return f"no full-horizon plan to track: {self.plan.message or self.plan.status}"
        if not self.arrived and self.depleted_at is not None:
            t, x = self.depleted_at
            return (
                f"the battery reached min_soc ({self.vehicle.battery.min_soc:g}) at t = {t:.0f} s, "
                f"{x:.0f} m along the {self.route.length_m:.0f} m of {self.route.name}: the "
                "closed loop stops there (start fuller, or allow more time: the disturbances "
                "cost more than the battery holds)"
            )
        if not self.arrived:
            return (
                f"the closed loop did not reach the end of {self.route.name} within the "
                "plan's trip time plus five minutes"
            )
        if self.violations:
            text = f"the closed loop breaks {len(self.violations)} rule(s): " + "; ".join(
                self.violations
            )
            if self.grid_reserve_s < self.grid_reserve_needed_s - 1e-9:
                text += (
                    f" (its {self.step_s:g}-s grid can cost up to "
                    f"{self.grid_reserve_needed_s:g} s at the stop signs and the end, and no "
                    "plan ends that early: a shorter step or a longer trip-time limit)"
                )
            return text
        return ""

    @property
    def energy_gap_percent(self) -> float:
        """(closed-loop − plan) SOC drop / plan SOC drop [%] (both re-simulated)."""
        if not self.success:
            return math.nan
        ref = self.plan.resimulated_soc_drop
        return 100 * (self.simulation.summary["soc_drop"] - ref) / ref

    def _hindsight_ok(self) -> bool:
        hs, ref = self.hindsight, self.hindsight_plan
        return bool(self.success and hs is not None and hs.success and ref and ref.success)

    @property
    def cost_of_not_knowing_percent(self) -> float:
        """(closed loop − hindsight optimum) SOC drop, in % of the undisturbed plan's solved
        the same way (:attr:`hindsight_plan`): what not knowing the disturbances in advance
        cost (nan without both)."""
        if not self._hindsight_ok():
            return math.nan
        ref = self.hindsight_plan.soc_drop
        return 100 * (self.simulation.summary["soc_drop"] - self.hindsight.soc_drop) / ref

    @property
    def cost_of_disturbances_percent(self) -> float:
        """(hindsight optimum − the undisturbed plan solved the same way) SOC drop, in % of
        the latter: what the disturbances cost even a driver who knew them. The two costs
        add up to the closed loop's excess over that plan (both on one time grid: the
        plan's own figure, on its distance grid, differs by up to ~0.2 %)."""
        if not self._hindsight_ok():
            return math.nan
        ref = self.hindsight_plan.soc_drop
        return 100 * (self.hindsight.soc_drop - ref) / ref

    def summary(self) -> dict:
        tr = self.trace
        t = tr["solve_time_s"].to_numpy()
        lights = self.route.lights
        cross = (
            crossings(
                self.simulation.cycle,
                lights_in_force(self.route, self.disturbances, self.simulation.cycle).lights,
            )
            if self.simulation is not None and lights
            else None
        )
        rs, hs = self.resolves, self.hindsight
        has_rs = rs is not None and len(rs) > 0
        s = {
            "success": self.success,
            "message": self.message,
            "violations": list(self.violations),
            "arrived": self.arrived,
            "route": self.route.name,
            "vehicle": self.vehicle.name,
            "trip_time_limit_s": self.trip_time_limit_s,
            "horizon_s": self.horizon_s,
            "step_s": self.step_s,
            "disturbances": [d.describe() for d in self.disturbances],
            "duration_s": self.simulation.summary["duration_s"] if self.success else None,
            "plan_soc_drop": self.plan.resimulated_soc_drop,
            "plan_duration_s": self.plan.duration_s if self.plan.success else None,
            "soc_drop": self.simulation.summary["soc_drop"] if self.success else None,
            "plant_soc_drop": self.plant_soc_drop,
            "energy_gap_percent": self.energy_gap_percent,
            "replans": len(tr),
            "replans_failed": int((~tr["success"]).sum()),
            "solve_time_median_s": float(np.median(t)) if t.size else None,
            "solve_time_max_s": float(np.max(t)) if t.size else None,
            "solve_time_p95_s": float(np.percentile(t, 95)) if t.size else None,
            "iterations_median": float(np.median(tr["iterations"])) if t.size else None,
            # which solver gave the replans ("fatrop", and "ipopt (…why)" where it took over)
            "replan_solvers": (
                {str(k): int(v) for k, v in tr["solver"].value_counts().items()}
                if t.size and "solver" in tr
                else {}
            ),
            "build_time_s": self.build_time_s,
            "resolve_lag_m": self.resolve_lag_m,
            "grid_reserve_needed_s": self.grid_reserve_needed_s,
            "grid_reserve_s": self.grid_reserve_s,
            "resolves": 0 if rs is None else len(rs),
            "resolves_succeeded": 0 if rs is None else int(rs["success"].sum()),
            "resolve_time_median_s": float(rs["time_s"].median()) if has_rs else None,
            "resolve_time_max_s": float(rs["time_s"].max()) if has_rs else None,
            "hindsight_success": hs.success if hs is not None else None,
            "hindsight_soc_drop": hs.soc_drop if hs is not None and hs.success else None,
            "hindsight_keeps": (
                f"{hs.green_phases}, stop-sign arrival times and trip time"
                if hs is not None
                else None
            ),
            "hindsight_phase_shift": list(hs.phase_shift) if hs is not None else None,
            "hindsight_plan_soc_drop": (
                self.hindsight_plan.soc_drop
                if self.hindsight_plan is not None and self.hindsight_plan.success
                else None
            ),
            "hindsight_message": hs.message if hs is not None else None,
            "cost_of_not_knowing_percent": self.cost_of_not_knowing_percent,
            "cost_of_disturbances_percent": self.cost_of_disturbances_percent,
            "lights_passed_on_green": bool(cross["green"].all()) if cross is not None else None,
            "max_terminal_slack_m": float(tr["terminal_slack_m"].max()) if t.size else None,
            "depleted": (
                self.simulation.summary["depleted"]
                if self.simulation
                else (True if self.depleted_at is not None else None)
            ),
            "trace_miss_steps": (
                self.simulation.summary["trace_miss_steps"] if self.simulation else None
            ),
        }
        return clean(s)

    def files(self) -> dict[str, str]:
        """``closed_loop.csv`` (when the loop ran: on failure it shows where it broke a
        rule), ``timeseries.csv`` on success, ``summary.json``."""
        out = {"closed_loop.csv": self.trace.to_csv(index=False)} if len(self.trace) else {}
        if self.success:
            out["timeseries.csv"] = self.simulation.timeseries.to_csv(index=False)
        out["summary.json"] = to_json(self.summary())
        return out

    def report(self) -> str:
        """The closed loop against the plan and the replan solve times, for the console."""
        s = self.summary()
        if not self.plan.success:
            return f"{self.route.name}: {self.message}"
        lines = [f"{self.route.name}: {s['replans']} replans of {self.horizon_s:g} s"]
        if self.success:
            lines.append(
                f"  closed loop {s['soc_drop'] * 100:.4f} %-pt in {s['duration_s']:.0f} s; plan "
                f"{s['plan_soc_drop'] * 100:.4f} %-pt in {s['plan_duration_s']:.0f} s; energy "
                f"gap {s['energy_gap_percent']:+.2f} %"
            )
            if self.grid_reserve_s > 0:
                lines.append(
                    f"  the plan ends {self.grid_reserve_s:g} s inside the limit: what the "
                    f"{self.step_s:g}-s grid can cost at the stop signs and the end"
                )
        hs = self.hindsight
        if self.success and hs is not None:
            lines.append(
                f"  hindsight optimum (the disturbances known; {hs.green_phases} "
                f"and stop times kept): {hs.soc_drop * 100:.4f} %-pt; of the undisturbed "
                f"plan solved the same way ({self.hindsight_plan.soc_drop * 100:.4f}), not knowing "
                f"cost {self.cost_of_not_knowing_percent:+.2f} %, the disturbances "
                f"{self.cost_of_disturbances_percent:+.2f} %"
                if self._hindsight_ok()
                else f"  {hs.message or self.hindsight_plan.message}"
            )
        if s["resolves_succeeded"]:
            lines.append(
                f"  re-solved the rest of the trip {s['resolves_succeeded']} time"
                f"{'s' if s['resolves_succeeded'] > 1 else ''} (of {s['resolves']} tries), "
                f"median {s_to_ms(s['resolve_time_median_s']):.0f} ms"
            )
        elif s["resolves"]:
            lines.append(
                f"  tried to re-solve the rest of the trip {s['resolves']} times: it no longer "
                "fit the trip-time limit"
            )
        if s["solve_time_median_s"] is not None:
            lines.append(
                f"  solve time per replan: median {s_to_ms(s['solve_time_median_s']):.1f} ms, "
                f"max {s_to_ms(s['solve_time_max_s']):.1f} ms; {s['replans_failed']} failed "
                "replans"
            )
            who = s.get("replan_solvers") or {}
            if who:  # who gave the replans (auto: FATROP, with IPOPT where it stopped)
                lines.append(
                    "  replans solved by: " + "; ".join(f"{k}: {n}" for k, n in who.items())
                )
        return "\n".join(lines)


#: Files :meth:`ReplanResult.write` may write.
REPLAN_FILES: tuple[str, ...] = ReplanResult.FILES


def full_plan(
    vehicle: Vehicle,
    route: Route,
    trip_time_s: float,
    *,
    comfort: Comfort = DEFAULT_COMFORT,
    margin_s: float = DEFAULT_MARGIN_S,
    progress: Callable[[str], None] | None = None,
    solver: str = "ipopt",
) -> tuple[OcpResult, LightsResult | None]:
    """The full-horizon optimum of a route (through its lights, when it has any)."""
    if route.lights:
        lights = optimize_lights(
            vehicle,
            route,
            trip_time_s,
            comfort=comfort,
            margin_s=margin_s,
            baselines=False,
            progress=progress,
            solver=solver,
        )
        return lights.optimum, lights
    plan = optimize_route(
        vehicle, route, trip_time_s, comfort=comfort, progress=progress, solver=solver
    )
    return plan, None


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
    plan: OcpResult | None = None,
    progress: Callable[[str], None] | None = None,
    ambient_temp_c: float | None = None,
    cabin_start_c: float | None = None,
    pack_start_c: float | None = None,
    resolve_lag_m: float | None = DEFAULT_RESOLVE_LAG_M,
    hindsight: bool = True,
    solver: str = "auto",
) -> ReplanResult:
    """Drive a route in closed loop, replanning a moving horizon every ``step_s``.

    Parameters
    ----------
    vehicle, route, trip_time_s
        As for :func:`evplan.optimize` (``route=``; names and paths too) [s].
    horizon_s : float
        Length of the moving horizon [s] (a multiple of ``step_s``).
    step_s : float
        Replanning period and the horizon's interval [s].
    disturbances : sequence of Disturbance
        What the planner does not know in advance (see :class:`Disturbance`).
    plan : OcpResult, optional
        The full-horizon plan to track (default: solved here, see :func:`full_plan`,
        with ``margin_s + step_s / 2`` inside every green window, so that the loop's
        sampled window bounds stay inactive on it; a plan solved with ``margin_s`` itself
        lies on them, and some replans may then fail and drive on the previous one).
    progress : callable, optional
        Called with a line about every 30 steps.
    ambient_temp_c, cabin_start_c, pack_start_c : float, optional
        A thermal vehicle's ambient and start temperatures [°C]: the temperatures are
        states of the plan, the horizon and the plant; the thermostat drives the HVAC
        (a cabin band, the heating as a decision, is not offered in the closed loop).
    resolve_lag_m : float or None
        When the vehicle is this far behind or ahead of the plan it tracks, or a light
        it has still to pass changes its timing, the rest of the trip is re-solved from
        the measured state (:func:`resolve_rest`) and the loop tracks that plan from
        then on [m]; None: never (the horizon alone rejoins the first plan). The default
        is the measured one (docs/ocp_formulation.md, "Re-solving the rest of the trip").
    hindsight : bool
        With disturbances, also solve the whole trip knowing them
        (:func:`hindsight_optimum`), to tell what not knowing them cost from what they
        cost at all.
    solver : {"auto", "ipopt", "fatrop"}
        The NLP solver of every solve (plan, replans, re-solves, hindsight); see
        :func:`evplan.ocp.problem.check_solver`. ``"auto"`` (default): FATROP for the
        replans (the horizon NLP), IPOPT for the plan, the re-solves and the hindsight
        (:data:`evplan.ocp.problem.AUTO`). The trace's ``solver`` column says which one
        gave each replan.

    Returns
    -------
    ReplanResult
        ``success`` False when the vehicle did not reach the end within the plan's trip
        time plus five minutes.
    """
    vehicle, route = as_vehicle(vehicle), as_route(route)
    vehicle, _ = weather(vehicle, ambient_temp_c, cabin_start_c, pack_start_c)
    if comfort.cabin_band_k is not None:
        raise InputError(
            "replan drives the HVAC by its thermostat; a cabin band (the heating as a "
            "decision) is offered by optimize",
            source="cabin_band_k",
        )
    check_trip_time(trip_time_s)
    check_solver(solver)
    n, disturbances = _check_replan(
        route, horizon_s, step_s, disturbances, check_comfort(comfort), trip_time_s
    )
    say = progress or (lambda _m: None)
    if plan is not None:
        _check_plan(plan, vehicle, route, trip_time_s)
    needed = grid_reserve_s(route, step_s, trip_time_s)
    kept = max(trip_time_s - plan.duration_s, 0.0) if plan is not None else 0.0
    if plan is None:
        say("full-horizon plan")
        # the plan keeps half a step more inside every window than the loop must, so the
        # plan the loop tracks lies strictly inside the windows the horizon enforces
        plan_margin = margin_s + 0.5 * step_s if route.lights else margin_s
        # and ends early by what the loop's grid can cost it (see grid_reserve_s); where
        # that no longer fits, the plan takes the whole limit (the audit tells the outcome)
        kw = {"comfort": comfort, "margin_s": plan_margin, "solver": solver}
        kept = needed
        plan, _ = full_plan(vehicle, route, trip_time_s - needed, **kw)
        if not plan.success and needed > 0:
            say(f"no plan {needed:g} s inside the limit: planning to the limit itself")
            plan, _ = full_plan(vehicle, route, trip_time_s, **kw)
            kept = 0.0
    if not plan.success:  # nothing to drive: the result says why (summary.json only)
        return ReplanResult(
            route=route,
            vehicle=vehicle,
            trip_time_limit_s=float(trip_time_s),
            horizon_s=float(horizon_s),
            step_s=float(step_s),
            disturbances=disturbances,
            plan=plan,
            trace=pd.DataFrame(columns=["time_s", *_SOLVE_COLUMNS]),
            simulation=None,
            plant_soc_drop=math.nan,
            arrived=False,
            build_time_s=0.0,
        )
    if resolve_lag_m is not None:
        number(resolve_lag_m, "resolve_lag_m", lo=0.0, lo_open=True, unit="m")
    nlp = HorizonNLP(vehicle, route, n_intervals=n, step_s=step_s, comfort=comfort, solver=solver)
    ref = TrackedPlan.of_plan(plan, route)

    def reference(t):
        return ref.at(t, route.length_m)

    v_top = _top_speed(route)
    plant = _Plant(vehicle, nlp.grade_fn, disturbances, step_s)
    rows, held, since = [], None, 0
    depleted_at: tuple[float, float] | None = None
    # every stop sign: until when the drive is held at or before it (infinite until the
    # vehicle has stood there, then the end of its dwell)
    stop_until = {x: math.inf for x, _ in route.stops}
    dwell = dict(route.stops)
    resolves: list[dict] = []
    last_try, wait = -math.inf, RESOLVE_COOLDOWN_S  # the wait doubles after each failure
    # a signal is held through each step (CasADi would drop it) and stops the loop after it
    with interruptible() as caught:
        while (
            plant.t < plan.duration_s + 300.0
            and not plant.arrived(route.length_m)
            and depleted_at is None
        ):
            if caught:
                raise KeyboardInterrupt
            windows = _light_windows(
                route, disturbances, plant.at, ref.passing, margin_s, v_top, comfort
            )
            resolved = None
            if (
                resolve_lag_m is not None
                and plant.t - last_try >= wait
                and _resolve_pays(ref, plant, route, disturbances, stop_until, resolve_lag_m)
            ):
                last_try = plant.t
                new_ref, resolved = resolve_rest(
                    vehicle,
                    route,
                    trip_time_s,
                    plant.state(),
                    windows,
                    comfort,
                    solver=solver,
                    step_s=step_s,
                )
                wait = RESOLVE_COOLDOWN_S if new_ref is not None else 2 * wait
                resolved["lag_m"] = ref.at(plant.t, route.length_m)[0] - plant.s
                resolves.append(resolved)
                if new_ref is not None:
                    ref = dataclasses.replace(new_ref, passing=_merge(ref.passing, new_ref.passing))
                    windows = _light_windows(
                        route, disturbances, plant.at, ref.passing, margin_s, v_top, comfort
                    )
            pt, pd_ = ref.time_s, ref.position_m
            for x in stop_until:
                at_rest = plant.v < AT_REST_MPS and abs(plant.s - x) < STOP_TOLERANCE_M
                if at_rest and math.isinf(stop_until[x]):
                    # the dwell starts now; it ends on a sample (the drive leaves a
                    # sample after the hold, so a dwell off the grid would be cut short)
                    stop_until[x] = plant.t + step_s * math.ceil(dwell[x] / step_s - 1e-9)
            holds = [(x, u) for x, u in stop_until.items() if plant.t < u and plant.s < x + 1.0]
            # the route's end: at rest there when the plan is, or as soon as the vehicle can when
            # it is behind the plan (a terminal condition in the past would hold it still)
            soonest = plant.t + _earliest_stop_s(route.length_m - plant.s, plant.v, v_top, comfort)
            target, arrive = reference, max(pt[-1], soonest)
            waiting = [x for x, u in stop_until.items() if math.isinf(u) and plant.s < x + 1.0]
            if waiting:  # the next stop sign, not yet served: be at rest there when the plan
                # is (or as soon as the vehicle can, when it is behind the plan)
                x_stop = min(waiting)
                t_plan = float(np.interp(x_stop - STOP_TOLERANCE_M, pd_, pt))
                soonest = plant.t + _earliest_stop_s(x_stop - plant.s, plant.v, v_top, comfort)
                arrive = max(t_plan, soonest)

                def target(t, x_stop=x_stop):
                    s_ref, v_ref = reference(t)
                    return (x_stop, 0.0) if s_ref >= x_stop - STOP_TOLERANCE_M else (s_ref, v_ref)

            sol = nlp.solve(
                t_s=plant.t,
                position_m=plant.s,
                speed_mps=plant.v,
                acceleration_mps2=plant.a,
                soc=plant.soc,
                reference=target,
                windows=windows,
                arrival_s=arrive,
                polarization_v=tuple(plant.pol),
                holds=holds,
            )
            if sol["success"]:
                held, since = sol["speed_mps"], 1
            else:  # fall back on the last successful plan, one step further on
                since += 1
            plan_v = float(held[since]) if held is not None and since < held.size else None
            rows.append({**plant.row(), "plan_position_m": reference(plant.t)[0]})
            rows[-1]["command_mps"] = plant.advance(plan_v, comfort, route.length_m)
            if plant.soc < vehicle.battery.min_soc - 1e-9:  # the battery is empty: stop
                depleted_at = (plant.t, plant.s)
            rows[-1].update({k: sol[k] for k in _SOLVE_COLUMNS})
            rows[-1]["resolve_time_s"] = resolved["time_s"] if resolved else 0.0
            rows[-1]["resolved"] = bool(resolved and resolved["success"])
            if len(rows) % 30 == 0:
                ms = s_to_ms(sol["solve_time_s"])
                where = f"{plant.s:.0f} of {route.length_m:.0f} m"
                say(f"t = {plant.t:.0f} s, {where}, last replan {ms:.0f} ms")
    arrived = plant.arrived(route.length_m)
    sim = simulate(vehicle, plant.cycle(route.name)) if arrived else None
    violations: tuple[str, ...] = ()
    if sim is not None:  # the closed loop against every rule of the route
        violations = _audit(sim, route, disturbances, trip_time_s, margin_s, comfort, step_s)
    hindsight_result = hindsight_plan = None
    if hindsight and disturbances and sim is not None and not violations:
        say("hindsight optimum (the disturbances known)")
        kw = {"comfort": comfort, "margin_s": margin_s, "step_s": step_s, "solver": solver}
        # with the loop's green phases and stop times, and with the plan's (when those
        # still fit): the lower of the two, so the loop's own choices are not forced on it
        tries = [
            hindsight_optimum(
                vehicle,
                route,
                trip_time_s,
                disturbances,
                sim,
                choices_from=drive,
                choices=who,
                **kw,
            )
            for drive, who in ((sim, "closed loop"), (plan.simulation, "plan"))
        ]
        ok = [h for h in tries if h.success]
        hindsight_result = tries[0]
        if ok:  # the lower of the two; within HINDSIGHT_TIE the first (the closed loop's)
            best = min(ok, key=lambda h: h.soc_drop)
            tie = ok[0].soc_drop <= best.soc_drop * (1 + HINDSIGHT_TIE)
            hindsight_result = ok[0] if tie else best
            drive = sim if hindsight_result.choices == "closed loop" else plan.simulation
            hindsight_result = _neighbouring_phases(
                hindsight_result, drive, vehicle, route, trip_time_s, disturbances, sim, kw, say
            )
        # the reference on the same footing: the undisturbed plan solved the same way
        hindsight_plan = hindsight_optimum(vehicle, route, trip_time_s, (), plan.simulation, **kw)
    return ReplanResult(
        hindsight=hindsight_result,
        hindsight_plan=hindsight_plan,
        route=route,
        vehicle=vehicle,
        trip_time_limit_s=float(trip_time_s),
        horizon_s=float(horizon_s),
        step_s=float(step_s),
        disturbances=disturbances,
        plan=plan,
        trace=pd.DataFrame(rows),
        simulation=sim,
        violations=violations,
        plant_soc_drop=vehicle.battery.initial_soc - plant.soc,
        arrived=arrived,
        build_time_s=nlp.build_time_s,
        resolves=pd.DataFrame(resolves, columns=list(_RESOLVE_COLUMNS)),
        resolve_lag_m=resolve_lag_m,
        grid_reserve_needed_s=needed,
        grid_reserve_s=min(kept, needed),
        depleted_at=depleted_at,
    )


#: Standing this close to a stop sign counts as standing at it [m] (the audit's tolerance).
STOP_TOLERANCE_M = TOLERANCES["position_m"]

#: The replan figures recorded per step of the closed loop.
_SOLVE_COLUMNS = (
    "solve_time_s",
    "iterations",
    "success",
    "status",
    "solver",
    "terminal_slack_m",
)


@dataclass(frozen=True)
class TrackedPlan:
    """A plan the closed loop tracks: its samples (absolute time [s], position [m], speed
    [m/s]) and the passing time of every light of the route [s] (for a re-solved rest,
    those behind kept from earlier plans)."""

    time_s: np.ndarray
    position_m: np.ndarray
    speed_mps: np.ndarray
    passing: np.ndarray
    #: the signal plans the plan was made with (a change asks for a re-solve)
    made_at_s: float = 0.0

    @classmethod
    def of_plan(cls, plan: OcpResult, route: Route) -> TrackedPlan:
        prof = plan.as_cycle()
        passing = (
            crossings(prof, route.lights)["passing_time_s"].to_numpy()
            if route.lights
            else np.zeros(0)
        )
        return cls(prof.time_s, prof.distance_m, prof.speed_mps, passing)

    def at(self, t: float, length_m: float) -> tuple[float, float]:
        """Position [m] and speed [m/s] of the plan at time ``t`` (at rest at the end)."""
        if t >= self.time_s[-1]:
            return length_m, 0.0
        return (
            float(np.interp(t, self.time_s, self.position_m)),
            float(np.interp(t, self.time_s, self.speed_mps)),
        )


def _merge(old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """Passing times: ``new`` for the last ``new.size`` lights, ``old`` for the rest."""
    out = np.array(old, dtype=float)
    if new.size:
        out[out.size - new.size :] = new
    return out


def grid_reserve_s(
    route: Route, step_s: float, limit_s: float, from_m: float = 0.0, per_stop_s: float = 0.0
) -> float:
    """What the closed loop's time grid (samples every ``step_s`` from 0) can cost a plan of
    the route from ``from_m`` on that ends at ``limit_s`` [s]: at each stop sign ahead, the
    arrival waits for a sample (up to ``step_s``) and the dwell ends on one (rounded up to
    whole steps), at least ``per_stop_s``; at the end, the arrival waits for a sample (the
    limit's part past the last sample before it). A plan ending this much before the limit
    can be tracked within it."""
    stops = [d for x, d in route.stops if x > from_m]
    per_stop = [max(per_stop_s, step_s * (1 + math.ceil(d / step_s - 1e-9)) - d) for d in stops]
    past_sample = limit_s - step_s * math.floor(limit_s / step_s + 1e-9)
    return sum(per_stop) + max(past_sample, 0.0)


def resolve_rest(
    vehicle: Vehicle,
    route: Route,
    trip_time_s: float,
    state: dict,
    windows: list[tuple[TrafficLight, float, float]],
    comfort: Comfort = DEFAULT_COMFORT,
    *,
    solver: str = "ipopt",
    step_s: float = 1.0,
) -> tuple[TrackedPlan | None, dict]:
    """The least-SOC rest of a trip from a measured state, as the plan to track.

    The trip NLP of the route from ``state["position_m"]`` on (:func:`trip_from_route`
    with the measured speed, acceleration and model state; one interval per
    :data:`RESOLVE_SPACING_M`), the rest of ``trip_time_s`` as its limit and the lights
    ahead bounded to ``windows`` (absolute times, as :func:`_light_windows` gives them),
    built and solved from the route's guess (two attempts of
    :func:`evplan.ocp.strategy.solve_with_starts`). Returns the plan (None when the solve
    fails: the loop keeps the one it had) and the figures of the solve, build included.
    """
    t0 = time.perf_counter()
    t_now, s_now = state["time_s"], state["position_m"]
    v_now = max(state["speed_mps"], 0.0)
    a_now = float(np.clip(state["acceleration_mps2"], -10.0, 10.0))
    if v_now == 0.0:
        a_now = max(a_now, 0.0)
    figures = {"time_at_s": t_now, "position_m": s_now, "success": False, "iterations": 0}
    # a reserve per stop sign ahead: the loop's dwell starts when it stands within the
    # audit's tolerance of the sign, a few seconds after the plan's, and a rest planned to
    # end exactly at the limit leaves nothing to make that up with; and the loop's grid
    reserve = grid_reserve_s(route, step_s, trip_time_s, s_now, RESOLVE_STOP_RESERVE_S)
    rest_s = trip_time_s - t_now - reserve
    if rest_s <= 0.0:  # the limit is already past: nothing fits
        return None, figures | {"time_s": time.perf_counter() - t0}
    trip, _ = trip_from_route(
        route,
        rest_s,
        start_m=s_now,
        spacing_m=RESOLVE_SPACING_M,
        min_intervals=RESOLVE_MIN_INTERVALS,
        initial_speed_mps=v_now,
        initial_acceleration_mps2=a_now,
        initial_state=state["model"],
    )
    if fastest_kinematic_s(trip, comfort) > trip.trip_time_limit_s:  # the rest cannot fit
        return None, figures | {"time_s": time.perf_counter() - t0}
    nlp = TripNLP(vehicle, trip, comfort, solver=solver)
    w = [(lo - t_now, hi - t_now) for _, lo, hi in windows] or None
    sol, _ = solve_with_starts(nlp, trip.trip_time_limit_s, windows=w, max_attempts=2)
    figures |= {
        "success": bool(sol.success),
        "iterations": sol.iterations,
        "time_s": time.perf_counter() - t0,
    }
    if not sol.success:
        return None, figures
    t = t_now + sol.time_s
    v = sol.speed_mps
    s = s_now + np.r_[0.0, np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(sol.time_s))]
    passing = t_now + sol.time_s[nlp.crossing_samples]
    return TrackedPlan(t, s, v, np.asarray(passing, float), made_at_s=t_now), figures


def resolve_from_plan(
    vehicle: Vehicle,
    route: Route,
    plan: OcpResult,
    at_s: float,
    trip_time_s: float,
    *,
    comfort: Comfort = DEFAULT_COMFORT,
    margin_s: float = DEFAULT_MARGIN_S,
    solver: str = "ipopt",
) -> tuple[TrackedPlan | None, dict]:
    """:func:`resolve_rest` from a plan's own (re-simulated) state at ``at_s``, with the
    green windows the plan passes its lights in: the rest of the trip re-solved where
    nothing went wrong (Bellman: it costs what the plan's tail costs)."""
    ts = plan.simulation.timeseries
    row = ts.iloc[int(np.searchsorted(ts["time_s"].to_numpy(), at_s))]
    names = state_names(vehicle)
    state = {
        "time_s": float(row["time_s"]),
        "position_m": float(row["distance_m"]),
        "speed_mps": float(row["speed_mps"]),
        "acceleration_mps2": float(row["acceleration_mps2"]),
        "model": {"soc": float(row["soc"])}
        | {n: float(row[n]) for n in names[1:] if n in ts.columns},
    }
    at = (state["time_s"], state["position_m"], state["speed_mps"])
    passing = TrackedPlan.of_plan(plan, route).passing
    windows = _light_windows(route, (), at, passing, margin_s, _top_speed(route), comfort)
    return resolve_rest(vehicle, route, trip_time_s, state, windows, comfort, solver=solver)


def _resolve_pays(ref: TrackedPlan, plant, route, disturbances, stop_until, lag_m) -> bool:
    """Whether the loop re-solves the rest of the trip now: the vehicle is ``lag_m`` off
    the plan's position, or a light it has still to pass changed its timing after the
    plan was made; and there is a leg to plan and the vehicle follows its commands
    (moving, not held up by a slower vehicle on the last step, not at a stop sign, at least
    :data:`RESOLVE_MIN_LEG_M` from the next stop sign, light and the end; the loop tries
    at most once per :data:`RESOLVE_COOLDOWN_S`)."""
    ends = [x for x, _ in route.stops] + [lt.position_m for lt in route.lights]
    ahead = [x - plant.s for x in [*ends, route.length_m] if x > plant.s]
    if not ahead or min(ahead) < RESOLVE_MIN_LEG_M or plant.v < AT_REST_MPS or plant.held:
        return False  # nothing to plan, or held up (a plan now would not be followed)
    if any(math.isfinite(u) and plant.t < u for u in stop_until.values()):
        return False  # dwelling at a stop sign
    off = abs(ref.at(plant.t, route.length_m)[0] - plant.s) > lag_m
    shifted = any(
        d.kind == "light"
        and ref.made_at_s < d.start_s <= plant.t
        and route.lights[d.light - 1].position_m > plant.s
        for d in disturbances
    )
    return off or shifted


def _check_plan(plan, vehicle: Vehicle, route: Route, trip_time_s: float) -> None:
    """A given plan must be a plan of this route, for this vehicle, within the limit."""
    if not isinstance(plan, OcpResult):
        raise InputError(
            f"must be the result of evplan.optimize on the route, got {type(plan).__name__}",
            source="plan",
        )
    if plan.vehicle.name != vehicle.name:
        raise InputError(
            f"is a plan for {plan.vehicle.name}, not {vehicle.name}: plan the route for "
            "this vehicle (or leave plan out)",
            source="plan",
        )
    if abs(plan.distance_m - route.length_m) > max(1.0, 1e-3 * route.length_m):
        raise InputError(
            f"covers {plan.distance_m:.0f} m, but route {route.name} is {route.length_m:.0f} m "
            "long: give a plan of this route (or leave plan out)",
            source="plan",
        )
    if plan.success and plan.duration_s > trip_time_s * (1 + 1e-6):
        raise InputError(
            f"takes {plan.duration_s:.1f} s, more than the trip-time limit of {trip_time_s:g} s",
            source="plan",
        )


def _check_replan(route, horizon_s, step_s, disturbances, comfort, trip_time_s):
    """The horizon's interval count and the disturbances, or a located error."""
    number(step_s, "step_s", lo=0.05, hi=10.0, unit="s")
    number(horizon_s, "horizon_s", lo=0.0, lo_open=True, unit="s")
    n = round(horizon_s / step_s)
    if n < 2 or abs(n * step_s - horizon_s) > 1e-6 * horizon_s:
        raise InputError(
            f"horizon_s ({horizon_s:g}) must be a multiple (≥ 2) of step_s ({step_s:g})",
            source="horizon_s",
        )
    if comfort.weight:
        raise InputError(
            "the horizon NLP minimises the SOC drop only; use a comfort weight of 0",
            source="comfort_weight",
        )
    return n, check_disturbances(route, disturbances, trip_time_s)


def check_disturbances(
    route: Route, disturbances, trip_time_s: float | None = None
) -> tuple[Disturbance, ...]:
    """The disturbances as a tuple, or a located error: a light that does not exist, a
    timing shift of zero (it changes nothing), one that starts only at or after
    ``trip_time_s`` [s] (it would never act)."""
    disturbances = tuple(disturbances)
    for d in disturbances:
        if not isinstance(d, Disturbance):
            raise InputError(f"expected a Disturbance, got {d!r}", source="disturbances")
        if trip_time_s is not None and d.start_s >= trip_time_s:
            raise InputError(
                f"starts at {d.start_s:g} s, not before the trip-time limit "
                f"({trip_time_s:g} s): it would never act; give its start in seconds "
                "from the trip's start",
                source=d.kind,
            )
        if d.kind == "light" and not 1 <= d.light <= len(route.lights):
            raise InputError(
                f"light #{d.light} does not exist: route {route.name} has "
                f"{len(route.lights)} lights",
                source="light",
            )
        if d.kind == "light" and d.value == 0:
            raise InputError(
                f"light #{d.light}: a timing shift of 0 s changes nothing", source="light"
            )
    return disturbances


def _light_windows(route, disturbances, at, passing, margin_s, v_top, comfort):
    """``(light, earliest, latest)`` passing times of every light not yet passed: the plan's
    green phase ``margin_s`` inside each end, re-read from the signal plan known now, or
    the next such window the vehicle can still reach; ``at``: the vehicle's time [s],
    position [m] and speed [m/s]."""
    t, s, v = at
    out = []
    for lt, t_plan in zip(_known_lights(route, disturbances, t), passing, strict=True):
        if s >= lt.position_m:
            continue
        lo, hi = lt.green_at(t_plan)
        if not lo + margin_s <= t_plan <= hi - margin_s:  # the timing moved: next green
            lo = lt.next_green_s(t_plan)
            hi = lo + lt.green_s
        # the plan's window out of reach (the vehicle was held up): the next reachable
        t_e = t + _earliest_arrival_s(lt.position_m - s, v, v_top, comfort)
        while t_e > hi - margin_s:
            lo = lt.next_green_s(hi + 1e-6)
            hi = lo + lt.green_s
        out.append((lt, lo + margin_s, hi - margin_s))
    return out


def _top_speed(route: Route) -> float:
    """The route's highest posted limit [m/s]."""
    return float(np.max(route.limit_at(np.linspace(0, route.length_m, 500))))


class _Plant:
    """The vehicle the loop drives: the model's exact ``step`` with the disturbances the
    planner does not know (gusts as wind, a slower vehicle ahead as a speed cap)."""

    def __init__(self, vehicle: Vehicle, grade_fn, disturbances, step_s: float):
        self.fns, self.p = model_functions(vehicle), vehicle.parameter_vector()
        self.grade_fn, self.disturbances, self.h = grade_fn, disturbances, step_s
        self.t = self.s = self.v = self.a = 0.0
        self.soc = vehicle.battery.initial_soc
        # the states after the SOC: polarisation voltages [V], a thermal model's cabin and
        # pack temperatures [°C], from the start state
        start = start_state(vehicle)
        self.state_names = state_names(vehicle)
        self.pol = np.array([start[s] for s in self.state_names[1:]])
        self.times, self.speeds = [0.0], [0.0]
        self.held = False
        self.winds = [_wind_at(disturbances, 0.0)]  # at the samples

    def arrived(self, length_m: float) -> bool:
        return self.s >= length_m - 0.05 and self.v < 0.05

    @property
    def at(self) -> tuple[float, float, float]:
        """Time [s], position [m] and speed [m/s] now."""
        return self.t, self.s, self.v

    def state(self) -> dict:
        """The measured state: time, position, speed, acceleration and the model state
        by name (for :func:`resolve_rest`)."""
        return {
            "time_s": self.t,
            "position_m": self.s,
            "speed_mps": self.v,
            "acceleration_mps2": self.a,
            "model": dict(zip(self.state_names, [self.soc, *self.pol], strict=True)),
        }

    def row(self) -> dict:
        """The state at the step's start."""
        return {
            "time_s": self.t,
            "position_m": self.s,
            "speed_mps": self.v,
            "acceleration_mps2": self.a,
            "soc": self.soc,
            "wind_speed_mps": _wind_at(self.disturbances, self.t),
        }

    def advance(self, plan_v: float | None, comfort: Comfort, length_m: float) -> float:
        """Apply one step: the plan's speed (or gentle braking without a plan), capped by a
        slower vehicle ahead and by the end of the route; returns the command [m/s]."""
        h, v, t = self.h, self.v, self.t
        v_cmd = max(plan_v if plan_v is not None else v - comfort.max_deceleration_mps2 * h, 0)
        wanted = v_cmd
        for d in self.disturbances:
            if d.kind == "lead" and d.active(t):
                v_cmd = min(v_cmd, max(d.value, v - comfort.max_deceleration_mps2 * h))
        self.held = v_cmd < wanted - 1e-9  # held up: the plant did not follow the command
        v_cmd = min(v_cmd, max(2 * (length_m - self.s) / h - v, 0.0))  # not past the end
        # the wind at the samples, its interval mean on the interval (as evplan.simulate)
        wind = 0.5 * (_wind_at(self.disturbances, t) + _wind_at(self.disturbances, t + h))
        s_next = self.s + 0.5 * (v + v_cmd) * h
        grade = interval_grade(self.grade_fn, self.s, s_next)
        a_new = (v_cmd - v) / h
        state = np.r_[self.soc, self.pol] if self.pol.size else self.soc
        x_next = np.asarray(
            self.fns.step(state, 0.5 * (v + v_cmd), a_new, grade, wind, h, self.p)[0], float
        ).ravel()
        self.soc, self.pol = float(x_next[0]), x_next[1:]
        self.s, self.v, self.a, self.t = s_next, v_cmd, a_new, t + h
        self.times.append(self.t)
        self.speeds.append(self.v)
        self.winds.append(_wind_at(self.disturbances, self.t))
        return v_cmd

    def cycle(self, route_name: str) -> DriveCycle:
        """The closed-loop trace on the planner's road, with the gusts as wind."""
        speeds = np.asarray(self.speeds)
        cyc = DriveCycle(
            name=f"{route_name}_closed_loop",
            time_s=np.asarray(self.times),
            speed_mps=np.where(speeds < 1e-9, 0.0, speeds),
            provenance=f"evplan receding-horizon closed loop on {route_name}",
        )
        return on_road(cyc, self.grade_fn).replace(wind_speed_mps=np.asarray(self.winds))


__all__ = [
    "Disturbance",
    "Hindsight",
    "HorizonNLP",
    "ReplanResult",
    "TrackedPlan",
    "check_disturbances",
    "full_plan",
    "hindsight_optimum",
    "lights_in_force",
    "parse_disturbance",
    "replan",
    "resolve_from_plan",
    "resolve_rest",
]
