"""Eco-driving of a whole trip as a nonlinear program on the simulator's own discretisation.

A trip (:mod:`evplan.ocp.trip`) is a sequence of *phases*: drive a distance from rest to
rest (or to a light passed at speed), then stand still for a dwell time. Phase ``i`` has
``N_i`` intervals of equal length ``h_i`` (fixed in same-schedule mode, free otherwise).
The decision variables are the speeds at the samples, the interval lengths, positions
(when road data depend on position) and the model state (SOC, polarisation voltages).
Everything else is exactly what :func:`evplan.simulate` does with a cycle:

* acceleration ``(v_k − v_{k−1})/h``, forces at the interval-mean speed, distance by the
  trapezoidal rule, SOC by coulomb counting — the catalogue's ``step`` Function (with the
  BMS charge acceptance near ``max_soc``) inside the stage (:mod:`evplan.ocp.stage`), the
  state recurrences as equality constraints, the SOC bounded by ``[min_soc, max_soc]``;
* the objective is the SOC drop ``soc_0 − soc_N``.

So re-simulating the optimal profile reproduces the predicted SOC drop up to the solver
tolerance: the discretisation cannot be exploited. See ``docs/ocp_formulation.md``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from evplan.errors import InputError
from evplan.model.equations import state_names
from evplan.model.params import Vehicle, thermal_start
from evplan.ocp.stage import TORQUE_FLOORS, Road, layout_of, stage_function
from evplan.ocp.transcription import (
    TRIP_SETTINGS,
    Transcription,
    dynamics_rows,
    vehicle_rows,
)
from evplan.ocp.trip import Comfort, Phase, Trip
from evplan.units import kw_to_w, w_to_kw
from evplan.validate import number


@dataclass
class Solution:
    """Raw NLP solution: sample times and speeds, SOC, solver statistics."""

    time_s: np.ndarray
    speed_mps: np.ndarray
    soc: np.ndarray
    predicted_soc_drop: float
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    objective: float
    x: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    comfort_term: float = 0.0
    #: the HVAC's cabin heat per interval [W] when the plan chooses it (else None)
    hvac_cabin_heat_w: np.ndarray | None = None
    #: the solver that gave it (and why FATROP handed over to IPOPT, where it did)
    solver: str = "ipopt"


#: Weight of ``Σ (ΔQ_hvac)²`` [%-pt per kW²] in the objective when the plan chooses the
#: heating: it makes the heating's timing unique where the SOC drop is indifferent to it
#: (0.0025 %-pt for a 5 kW step; the re-simulated SOC drop is reported without it).
HVAC_CHANGE_WEIGHT = 1e-4

#: The NLP keeps the cabin this far inside the band, so that the exact model's re-simulation
#: (not the smoothed one) keeps it [K].
BAND_MARGIN_K = 0.1
#: Rounds of moving the cabin band to the solution's clock (free timing).
BAND_ROUNDS = 4
#: The band holds this much before the warm-up time on the clock it was placed with, so
#: that the solution's clock (another distribution of the trip time) rarely leaves a
#: sample after the warm-up unbounded (then the band is moved and solved again) [s].
BAND_LEAD_S = 120.0

#: Bounds of the thermal states the plan may not leave [°C] (the pack: its own limits).
THERMAL_BOUNDS_C = {"cabin_temp_c": (-60.0, 80.0)}


def start_state(vehicle: Vehicle, given: dict[str, float] | None = None) -> dict[str, float]:
    """The model state at the start of a trip: the start SOC, the battery at rest, a
    thermal model's start temperatures (:func:`evplan.model.params.thermal_start`); the
    states in ``given`` (by name) replace those, each checked against its bounds."""
    out = dict.fromkeys(state_names(vehicle), 0.0)
    out["soc"] = vehicle.battery.initial_soc
    if vehicle.thermal:
        out["cabin_temp_c"], out["pack_temp_c"] = thermal_start(vehicle)
        lo, hi = _state_bounds(vehicle, "pack_temp_c")
        if not lo <= out["pack_temp_c"] <= hi and "pack_temp_c" not in (given or {}):
            # every sample of a plan keeps the pack within its bounds: from outside them
            # no plan exists, which the solver would take many iterations to find
            raise InputError(
                f"the pack starts at {out['pack_temp_c']:g} °C, outside the {lo:g} to "
                f"{hi:g} °C a plan keeps it within ({vehicle.name}'s battery_thermal."
                "min_temp_c and max_temp_c): give a pack start temperature within them, "
                "or simulate the drive (the simulation has no such bound)",
                source="pack_start_c",
            )
    for name, value in (given or {}).items():
        if name not in out:
            raise InputError(
                f"{vehicle.name} has no state {name!r}; its states are {', '.join(out)}",
                source="initial_state",
            )
        lo, hi = _state_bounds(vehicle, name)
        out[name] = number(value, name, lo=lo, hi=hi)
    return out


def _state_bounds(vehicle: Vehicle, name: str) -> tuple[float, float]:
    """The bounds a plan keeps state ``name`` within."""
    if name == "soc":
        return vehicle.battery.min_soc, vehicle.battery.max_soc
    if name == "pack_temp_c":
        bt = vehicle.battery_thermal
        return bt.min_temp_c, bt.max_temp_c
    return THERMAL_BOUNDS_C.get(name, (-1e3, 1e3))


#: NLP solvers the planner offers.
SOLVERS = ("auto", "ipopt", "fatrop")
#: What ``"auto"`` picks for each kind of NLP: the faster one measured here
#: (``benchmarks/bench_goals.py``): FATROP for the receding horizon (a replan 3.5 ms
#: median against IPOPT's 7.8 ms, the same plans), IPOPT for whole trips (FATROP's set-up
#: and its lack of a warm start with multipliers cost more than its faster step saves).
AUTO = {"trip": "ipopt", "horizon": "fatrop"}


def check_solver(solver: str) -> None:
    """Refuse a solver the planner does not offer.

    ``"fatrop"`` solves the transcription in stage order
    (:mod:`evplan.ocp.stageorder`) with FATROP, and hands a solve it does not converge
    on to IPOPT, saying so in the result's solver field; ``"auto"`` picks per kind of NLP
    (:data:`AUTO`).
    """
    if solver not in SOLVERS:
        raise InputError(f"must be one of {', '.join(SOLVERS)}, got {solver!r}", source="solver")


def solver_for(solver: str, kind: str) -> str:
    """The solver that solves an NLP of ``kind`` (``"trip"``, ``"horizon"``) when
    ``solver`` is asked for."""
    check_solver(solver)
    return AUTO[kind] if solver == "auto" else solver


#: The longest free step [s], unless the phase's distance per interval needs more at
#: :data:`SLOWEST_MEAN_MPS` [m/s].
MAX_STEP_S = 30.0
SLOWEST_MEAN_MPS = 1.0

#: IPOPT's iteration cap for one solve.
MAX_ITERATIONS = TRIP_SETTINGS.max_iter
#: The torque guess lies this far above its largest line [per peak torque] (inside).
TORQUE_GUESS_MARGIN = 0.02


class _Samples:
    """Sample-level maps of a trip: for each sample (speed, position/grade) and interval
    (length), the variable index or −1 and the constant; filled phase by phase."""

    def __init__(self):
        self.V_i, self.V_c = [-1], [0.0]  # speed at each sample
        self.H_i, self.H_c = [], []  # length of each interval
        self.Q_i, self.Q_c = [-1], [0.0]  # position (positional trips) or grade

    def dwell(self, duration: float, m: int, q_const: float) -> None:
        self.V_i.extend([-1] * m)
        self.V_c.extend([0.0] * m)
        self.H_i.extend([-1] * m)
        self.H_c.extend([duration / m] * m)
        self.Q_i.extend([-1] * m)
        self.Q_c.extend([q_const] * m)

    def arrays(self):
        return tuple(
            np.asarray(a) for a in (self.V_i, self.V_c, self.H_i, self.H_c, self.Q_i, self.Q_c)
        )


class TripNLP:
    """The NLP of a trip, built once; solve it for several time limits (warm-started).

    Decision variables: the inner speed samples of each phase, the step length of each
    interval of a free-timing phase (chained equal within the phase), the position of
    each inner sample on position-dependent trips (routes, graded cycles), and the model
    state (SOC, polarisation voltages) at the end of every interval. Every interval is one
    call of the stage Function and every constraint is linear in the stage outputs (see
    :mod:`evplan.ocp.transcription`).

    Parameters
    ----------
    vehicle : Vehicle
    trip : Trip
    comfort : Comfort, optional
    objective : {"soc", "time"}
        Minimise the SOC drop (default) or the trip time (minimum-time problem).
    solver : {"auto", "ipopt", "fatrop"}
        See :func:`check_solver` (``"auto"``: IPOPT).
    smoothing_scale : float
        Multiplies every smoothing width of the model's switches
        (:class:`evplan.model.equations.Switches`); below 1 the NLP is closer to the
        exact model and harder to solve (used to polish an optimum).
    torque_control : bool, optional
        The motor torque is a control bounded below by the lines whose largest is the
        exact model's torque (:data:`evplan.ocp.stage.TORQUE_FLOORS`), in place of
        the smoothed traction/regeneration switch: an exact relaxation wherever more
        torque costs more energy, so the blend's optimism is gone (docs/ocp_formulation.md,
        "The motor torque as a control"). Default: with IPOPT (FATROP stalls on it, and
        keeps the switch).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        trip: Trip,
        comfort: Comfort | None = None,
        *,
        objective: str = "soc",
        solver: str = "ipopt",
        smoothing_scale: float = 1.0,
        torque_control: bool | None = None,
    ):
        t0 = time.perf_counter()
        comfort = comfort or Comfort()
        if objective not in ("soc", "time"):
            raise InputError(f"objective must be 'soc' or 'time', got {objective!r}")
        solver = solver_for(solver, "trip")
        self.vehicle, self.trip, self.comfort, self.kind = vehicle, trip, comfort, objective
        self.solver_name = solver
        self.p = vehicle.parameter_vector()
        self.start = start_state(vehicle, trip.initial_state)
        self.soc0 = self.start["soc"]
        self._build_args = (vehicle, trip, comfort, objective, solver, torque_control)
        self.hvac_control = comfort.cabin_band_k is not None
        if self.hvac_control and not vehicle.thermal:
            raise InputError(
                f"{vehicle.name} has no thermal model: a cabin band (the plan choosing the "
                "heating) needs [cabin], [hvac] and [battery_thermal]",
                source="cabin_band_k",
            )
        self.torque_control = solver == "ipopt" if torque_control is None else torque_control
        layout = layout_of(vehicle, self.hvac_control, self.torque_control)
        n = _interval_count(trip)
        tr = Transcription(layout, n)
        smp, phases = self._speeds_and_steps(tr)
        V_i, V_c, H_i, H_c, Q_i, Q_c = smp.arrays()
        self._maps = (V_i, V_c, H_i, H_c)
        states = self._states(tr, n, H_i, H_c)
        self._stage_inputs(tr, smp, states)
        dynamics_rows(tr, np.arange(n))
        self._hvac_idx = self._hvac_controls(tr, n) if self.hvac_control else None
        self._torque_idx = self._torque_controls(tr, n) if self.torque_control else None
        for (first, m, h_idx, ph), entry in zip(phases, self._layout, strict=True):
            self._phase_rows(tr, first, m, h_idx, ph, entry, Q_i, Q_c)
        self.free_timing = any(h is not None for _, _, h, _ in phases)
        self.crossing_rows = self._crossing_rows(tr, phases, H_i, H_c)
        self._objective_and_time(tr, H_i, H_c, states["soc"])
        road = Road(
            positional=trip.position_dependent,
            grade=trip.phases[0].grade,
            elevation=trip.phases[0].elevation_m,
            speed_limit_mps=trip.phases[0].speed_limit_mps,
        )
        stage, _ = stage_function(
            vehicle, road, smoothing_scale, self.hvac_control, self.torque_control
        )
        self.nlp = tr.build(stage, self.p.size, TRIP_SETTINGS, solver=solver)
        self._stage, self._layout_of_stage = stage, layout
        self._stage_inputs_map = (tr.index, tr.const)
        self.blocks = self.nlp.blocks
        self.lbx, self.ubx, self.x0 = self.nlp.lbx, self.nlp.ubx, self.nlp.x0
        self.lbg, self.ubg = self.nlp.lbg, self.nlp.ubg
        self._comfort_weight = comfort.weight
        self._refined: dict[float, TripNLP] = {}
        if vehicle.thermal:
            self.x0 = self.nlp.x0 = self._thermal_guess(self.x0)
        self.x0 = self.nlp.x0 = self._torque_guess(self.x0)
        self.nlp.solver(warm=False)
        self.build_time_s = time.perf_counter() - t0

    # ------------------------------------------------------------ building
    def _speeds_and_steps(self, tr: Transcription):
        """Speed, step-length and position variables phase by phase, and the sample maps."""
        trip, smp = self.trip, _Samples()
        positional = trip.position_dependent
        phases, self._layout = [], []
        if trip.initial_dwell_s > 0:
            smp.dwell(trip.initial_dwell_s, trip.initial_dwell_intervals, 0.0)
        at_rest = trip.initial_speed_mps == 0  # the trip starts at rest, or under way
        smp.V_c[0] = trip.initial_speed_mps
        for ph in trip.phases:
            m = ph.n_intervals
            first = len(smp.H_i)
            t_guess = ph.duration_s or _free_phase_guess_s(ph, self.comfort)
            guess = _trapezoid_guess(
                m, ph.distance_m, t_guess, at_rest, ph.end_at_rest, self._ramp_mps2()
            )
            n_v = m - 1 if ph.end_at_rest else m  # a passing phase: its end speed is free
            v_idx = tr.variables(n_v, 0.0, _max_limit(ph), guess[1 : 1 + n_v])
            entry = {"v": v_idx, "starts_at_rest": at_rest}
            at_rest = ph.end_at_rest
            smp.V_i.extend([*v_idx, *([-1] if ph.end_at_rest else [])])
            smp.V_c.extend([0.0] * m)
            h_idx = None
            if ph.duration_s is not None:
                smp.H_i.extend([-1] * m)
                smp.H_c.extend([ph.duration_s / m] * m)
            else:
                # a step up to 30 s, or as long as its share of the distance takes at
                # 1 m/s (a long leg on few intervals must still be drivable at speed)
                h_max = max(MAX_STEP_S, ph.distance_m / m / SLOWEST_MEAN_MPS)
                h_idx = entry["h"] = tr.variables(m, 0.05, h_max, t_guess / m)
                smp.H_i.extend(h_idx)
                smp.H_c.extend([0.0] * m)
            lo_s, hi_s = ph.start_m, ph.start_m + ph.distance_m
            if positional:
                # the guess's positions are where its speeds take it (a uniform spread
                # broke the distance rows by up to an interval's length: 1.2 km on
                # long_highway, whose start then took 22 iterations to become feasible);
                # no bounds: the speeds (>= 0) and the distance rows keep the positions
                # in the phase, and IPOPT pushes a start off a bound by 1 % of it (5 km
                # on long_highway, and every distance row broken by as much)
                s_idx = entry["s"] = tr.variables(
                    m - 1, -np.inf, np.inf, _positions(guess, lo_s, ph.distance_m)
                )
                smp.Q_i[-1], smp.Q_c[-1] = -1, lo_s  # the phase starts at its start position
                smp.Q_i.extend([*s_idx, -1])
                smp.Q_c.extend([0.0] * (m - 1) + [hi_s])
            else:
                g0 = float(ph.grade if not callable(ph.grade) else ph.grade(ph.start_m))
                smp.Q_c[-1] = g0
                smp.Q_i.extend([-1] * m)
                smp.Q_c.extend([g0] * m)
            phases.append((first, m, h_idx, ph))
            self._layout.append(entry)
            if ph.dwell_s > 0:
                smp.dwell(ph.dwell_s, ph.dwell_intervals, hi_s if positional else 0.0)
        return smp, phases

    def _ramp_mps2(self) -> float:
        """The acceleration of the guess's ramps [m/s²]: half the comfort bounds'."""
        c = self.comfort
        return 0.5 * min(c.max_acceleration_mps2, c.max_deceleration_mps2)

    def _hvac_controls(self, tr: Transcription, n: int) -> np.ndarray:
        """The HVAC's cabin heat per interval [W] (guess: the heat that holds the set
        point's side of the band), within its limits (two rows per interval)."""
        v = self.vehicle
        q_max = v.hvac.max_thermal_power_w
        cold = v.environment.ambient_temp_c < v.hvac.set_point_c
        guess = 0.5 * min(q_max, v.hvac.max_electrical_power_w) * (1.0 if cold else -1.0)
        idx = tr.variables(n, w_to_kw(-q_max), w_to_kw(q_max), w_to_kw(guess))
        tr.stage_input("hvac_cabin_heat_kw", idx)
        ks = np.arange(n)
        tr.stage_input("hvac_cabin_heat_kw_prev", np.where(ks > 0, idx[np.maximum(ks - 1, 0)], -1))
        tr.minimise_output("hvac_change", HVAC_CHANGE_WEIGHT)
        tr.rows(ks, "hvac_heat_margin", -np.inf, 0.0)
        tr.rows(ks, "hvac_cool_margin", -np.inf, 0.0)
        return idx

    def _torque_controls(self, tr: Transcription, n: int) -> np.ndarray:
        """The motor torque per interval [per peak torque], bounded below by the lines of
        :data:`evplan.ocp.stage.TORQUE_FLOORS` (a row each per interval)."""
        idx = tr.variables(n, -3.0, 3.0, 0.0)
        tr.stage_input("motor_torque", idx)
        ks = np.arange(n)
        for name in TORQUE_FLOORS:
            tr.rows(ks, name, -np.inf, 0.0)
        return idx

    def _torque_guess(self, x0: np.ndarray) -> np.ndarray:
        """The motor torque of a guess: the largest of its lines (the exact model's torque
        at the guessed speeds and states), a little above."""
        if self._torque_idx is None:
            return x0
        x = x0.copy()
        x[self._torque_idx] = 0.0
        index, const = self._stage_inputs_map
        z = np.where(index >= 0, x[np.maximum(index, 0)], const)
        y = np.asarray(self._stage.map(index.shape[0])(z.T, self.p))
        rows = [self._layout_of_stage.output(name) for name in TORQUE_FLOORS]
        x[self._torque_idx] = y[rows, :].max(axis=0) + TORQUE_GUESS_MARGIN
        return np.clip(x, self.lbx, self.ubx)

    def _cabin_band(self, n: int, H_i, H_c, x_guess) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the cabin temperature after each interval: the comfort band from the
        warm-up time on (times of the initial guess: exact for fixed timing) [°C]."""
        lo, hi = (
            np.full(n, THERMAL_BOUNDS_C["cabin_temp_c"][0]),
            np.full(n, THERMAL_BOUNDS_C["cabin_temp_c"][1]),
        )
        if not self.hvac_control:
            return lo, hi
        h = np.where(H_i >= 0, x_guess[np.maximum(H_i, 0)], H_c)
        return self._band_at(np.cumsum(h))

    def _band_at(self, t_end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The cabin's bounds after intervals ending at ``t_end`` [s] [°C]."""
        lo, hi = (np.full(t_end.size, b) for b in THERMAL_BOUNDS_C["cabin_temp_c"])
        band, t_set = self.comfort.cabin_band_k, self.vehicle.hvac.set_point_c
        on = t_end >= self.comfort.cabin_warmup_s - BAND_LEAD_S
        band -= BAND_MARGIN_K
        lo[on], hi[on] = t_set - band, t_set + band
        return lo, hi

    def _states(self, tr: Transcription, n: int, H_i=None, H_c=None) -> dict[str, np.ndarray]:
        """The model state after every interval: the SOC within its limits (guess: a
        small linear drop), the polarisation voltages (zero at the start), a thermal
        model's cabin temperature and its pack temperature within the pack's limits."""
        b = self.vehicle.battery
        soc_guess = np.linspace(self.soc0, max(self.soc0 - 0.05, b.min_soc), n)
        out = {"soc": tr.variables(n, b.min_soc, b.max_soc, soc_guess)}
        for s in tr.layout.states:
            lo, hi = THERMAL_BOUNDS_C.get(s, (-1e3, 1e3))
            if s == "pack_temp_c":
                bt = self.vehicle.battery_thermal
                lo, hi = bt.min_temp_c, bt.max_temp_c
            guess = self.start[s]
            if s == "cabin_temp_c":
                lo, hi = self._cabin_band(n, H_i, H_c, np.concatenate(tr._x0))
                guess = np.clip(self.start[s], lo, hi)
            out[s] = tr.variables(n, lo, hi, guess)
        self._soc_offset = int(out["soc"][0])
        self._cabin_idx = out.get("cabin_temp_c")
        self._state_idx = out
        return out

    def _stage_inputs(self, tr: Transcription, smp: _Samples, states) -> None:
        """Every interval's stage inputs from the sample maps and the state variables."""
        V_i, V_c, H_i, H_c, Q_i, Q_c = smp.arrays()
        n = H_i.size
        k = np.arange(n)
        prev = np.maximum(k - 1, 0)
        first = k > 0
        # before the first interval: a trip under way carries its acceleration into the
        # jerk bound (a previous interval of 1 s); at rest, the jerk there is not bounded
        trip = self.trip
        v_before = trip.initial_speed_mps - trip.initial_acceleration_mps2 * 1.0
        tr.stage_input(
            "v_prev", np.where(first, V_i[prev], -1), np.where(first, V_c[prev], v_before)
        )
        tr.stage_input("v", V_i[k], V_c[k])
        tr.stage_input("v_next", V_i[k + 1], V_c[k + 1])
        tr.stage_input("h_prev", np.where(first, H_i[prev], -1), np.where(first, H_c[prev], 1.0))
        tr.stage_input("h", H_i[k], H_c[k])
        tr.stage_input("q", Q_i[k], Q_c[k])
        tr.stage_input("q_next", Q_i[k + 1], Q_c[k + 1])
        for s in tr.layout.state_names:
            at = np.r_[-1, states[s]]  # the start state is a constant
            tr.stage_input(s, at[k], np.where(k == 0, self.start[s], 0.0))
            tr.stage_input(f"{s}_next", at[k + 1], 0.0)

    def _phase_rows(self, tr: Transcription, first, m, h_idx, ph: Phase, entry, Q_i, Q_c):
        """A phase's rows: equal step lengths, the vehicle's limits, the distance."""
        ks = np.arange(first, first + m)
        if h_idx is not None:  # one step length per phase, chained equal
            tr.rows(ks[:-1], None, 0.0, 0.0, x_terms=((1.0, h_idx[1:]), (-1.0, h_idx[:-1])))
        # the jerk bound holds across a crossing too (no stop there)
        jk = ks[1:] if entry["starts_at_rest"] else ks
        vehicle_rows(tr, ks, self.vehicle, self.comfort, jerk_ks=jk)
        if self.trip.position_dependent:  # s_{k+1} - s_k = distance of interval k; limits
            qn, qp = Q_i[ks + 1], Q_i[ks]
            b_pos = np.where(qn < 0, Q_c[ks + 1], 0.0) - np.where(qp < 0, Q_c[ks], 0.0)
            tr.rows(ks, "distance", 0.0, 0.0, coef=-1.0, x_terms=((1.0, qn), (-1.0, qp)), b=b_pos)
            tr.rows(ks[:-1], "limit_excess", -np.inf, 0.0)
        else:  # the phase's distance
            tr.sum_row(ks, "distance", 0.0, 0.0, b=-ph.distance_m)

    def _crossing_rows(self, tr: Transcription, phases, H_i, H_c) -> list[int]:
        """The passing time of each crossing (a phase ending at speed): one row each, its
        bounds the green window chosen for it (unbounded until given to :meth:`solve`)."""
        out = []
        self.crossing_samples = []  # the sample at each crossing (index into time_s)
        for first, m, _, ph in phases:
            if not ph.end_at_rest:
                end = first + m
                self.crossing_samples.append(end)
                hv = H_i[:end][H_i[:end] >= 0]
                fixed = float(H_c[:end][H_i[:end] < 0].sum())
                out.append(tr.x_row(hv, -np.inf, np.inf, b=fixed))
        if len(out) != len(self.trip.crossings):
            raise InputError(
                f"trip {self.trip.name}: {len(out)} phases end at speed but "
                f"{len(self.trip.crossings)} crossings are named"
            )
        return out

    def _objective_and_time(self, tr: Transcription, H_i, H_c, soc_idx) -> None:
        """The trip-time row (free timing) and the objective: the SOC drop [%-pt] (plus
        the comfort term), or the trip time."""
        h_vars = H_i[H_i >= 0]
        fixed_time = float(H_c[H_i < 0].sum())
        if self.free_timing:  # last row: the trip-time limit
            limit = self.trip.trip_time_limit_s
            limit = np.inf if limit is None else limit
            self.time_row = tr.x_row(h_vars, -np.inf, limit * (1 - 1e-7), b=fixed_time)
        if self.kind == "soc":
            tr.minimise(x={int(soc_idx[-1]): -100.0}, f0=100.0 * self.soc0)
            tr.minimise_output("comfort", self.comfort.weight)
        else:
            tr.minimise(x={int(j): 0.01 for j in h_vars}, f0=fixed_time / 100.0)

    # ------------------------------------------------------------ starts
    def set_initial_speeds(
        self,
        speeds: list[np.ndarray],
        durations: list[float] | None = None,
        soc: np.ndarray | None = None,
    ) -> None:
        """Initial guess from speed samples per phase (e.g. the reference cycle's)."""
        x0 = self.x0.copy()
        for i, (ph, entry) in enumerate(zip(self.trip.phases, self._layout, strict=True)):
            m = ph.n_intervals
            v_idx = entry["v"]
            x0[v_idx] = speeds[i][1 : 1 + v_idx.size]
            if "h" in entry:
                x0[entry["h"]] = (durations[i] if durations else m) / m
            if "s" in entry:
                x0[entry["s"]] = _positions(speeds[i], ph.start_m, ph.distance_m)
        if soc is not None:
            x0[self._soc_offset : self._soc_offset + soc.size] = soc
        if self.vehicle.thermal:
            x0 = self._thermal_guess(x0)
        self.x0 = self.nlp.x0 = self._torque_guess(x0)

    def _thermal_guess(self, x0: np.ndarray) -> np.ndarray:
        """The temperatures (and the HVAC heat, when the plan chooses it) of the guess:
        the thermostat driving the guessed speeds (level road), within the bounds."""
        from evplan.cycles import DriveCycle
        from evplan.model.simulate import simulate

        v, h, _ = self.samples(x0)
        try:
            cyc = DriveCycle(
                name="guess", time_s=np.r_[0.0, np.cumsum(h)], speed_mps=np.maximum(v, 0.0)
            )
        except InputError:  # not a drivable trace (a trapezoid squeezed into a short fixed
            # phase): the temperatures keep their start values, a guess all the same
            return np.clip(x0, self.lbx, self.ubx)
        ts = simulate(self.vehicle, cyc).timeseries
        x0 = x0.copy()
        for s in ("cabin_temp_c", "pack_temp_c"):
            idx = self._state_idx[s]
            x0[idx] = ts[s].to_numpy()[1:]
        if self._hvac_idx is not None:
            x0[self._hvac_idx] = w_to_kw(ts["cabin_hvac_heat_w"].to_numpy()[1:])
        return np.clip(x0, self.lbx, self.ubx)

    def scaled_start(self, trip_time_limit_s: float) -> np.ndarray:
        """The initial guess stretched in time so that the trip takes ``trip_time_limit_s``
        (see :meth:`stretched`)."""
        return self.stretched(self.x0, trip_time_limit_s)

    def stretched(self, x: np.ndarray, trip_time_s: float) -> np.ndarray:
        """The point ``x`` stretched in time so that the trip takes ``trip_time_s``.

        Speeds are divided and step lengths multiplied by the same factor (the distances
        stay); the SOC is kept, the motor torque put on its lines at the new speeds.
        """
        x = x.copy()
        _, h, _ = self.samples(x)
        V_i, _, H_i, _ = self._maps
        free = H_i >= 0
        drive = h[free].sum()
        fixed = h[~free].sum()
        if drive <= 0 or not self.free_timing:
            return x
        f = max(trip_time_s - fixed, 1e-3) / drive
        x[H_i[free]] *= f
        x[V_i[V_i >= 0]] /= f
        return self._torque_guess(np.clip(x, self.lbx, self.ubx))

    def samples(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Speed samples [m/s], interval lengths [s] and end-of-interval SOCs of ``x``."""
        V_i, V_c, H_i, H_c = self._maps
        v = np.where(V_i >= 0, x[np.maximum(V_i, 0)], V_c)
        h = np.where(H_i >= 0, x[np.maximum(H_i, 0)], H_c)
        return v, h, x[self._soc_offset : self._soc_offset + h.size]

    def refined(self, smoothing_scale: float) -> TripNLP:
        """The same NLP (same variables and constraints, so solutions transfer) with the
        smoothing widths scaled by ``smoothing_scale``; built once per scale."""
        if smoothing_scale not in self._refined:
            vehicle, trip, comfort, objective, solver, torque = self._build_args
            self._refined[smoothing_scale] = TripNLP(
                vehicle,
                trip,
                comfort,
                objective=objective,
                solver=solver,
                smoothing_scale=smoothing_scale,
                torque_control=torque,
            )
        return self._refined[smoothing_scale]

    # ------------------------------------------------------------ solving
    def solve(
        self,
        trip_time_limit_s: float | None = None,
        warm: Solution | None = None,
        *,
        x0: np.ndarray | None = None,
        max_iter: int | None = None,
        mu: str = "monotone",
        line_search: str = "filter",
        progress: Callable[[str], None] | None = None,
        windows: list[tuple[float, float]] | None = None,
        soc_floor: float | None = None,
    ) -> Solution:
        """Solve once.

        Parameters
        ----------
        trip_time_limit_s : float, optional
            Overrides the trip-time limit (free-timing problems) [s].
        warm : Solution, optional
            Start from this solution, primal and dual (IPOPT's warm-start mode).
        x0 : array, optional
            Primal start (default: the initial guess, see :meth:`set_initial_speeds`).
        max_iter : int, optional
            Iteration cap of this attempt (default :data:`MAX_ITERATIONS`).
        mu : {"monotone", "adaptive"}
            IPOPT's barrier strategy.
        line_search : {"filter", "penalty"}
            IPOPT's globalisation: its filter or an exact-penalty merit function.
        progress : callable, optional
            Called with a short line (iteration, objective) about every second.
        windows : list of (earliest, latest), optional
            One time window per crossing (``trip.crossings``): the passing time must lie
            within it [s]. Default: unbounded (the crossings are ignored).
        soc_floor : float, optional
            Replaces ``min_soc`` as the SOC's lower bound (a relaxed problem whose optimum
            says how much SOC the trip needs).
        """
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        lbx = None
        if soc_floor is not None:
            lbx = self.lbx.copy()
            lbx[self._soc_offset : self._soc_offset + self.nlp.blocks.n_intervals] = soc_floor
        if windows is not None:
            if len(windows) != len(self.crossing_rows):
                raise InputError(
                    f"{len(windows)} windows given for {len(self.crossing_rows)} crossings"
                )
            for r, (lo, hi) in zip(self.crossing_rows, windows, strict=True):
                # IPOPT relaxes bounds by ~1e-8 relative: tighten so the result holds them
                # (an infinite bound: a crossing left free)
                lbg[r] = lo + 1e-7 * max(1.0, abs(lo)) if math.isfinite(lo) else -np.inf
                ubg[r] = hi - 1e-7 * max(1.0, abs(hi)) if math.isfinite(hi) else np.inf
        if trip_time_limit_s is not None:
            if not self.free_timing:
                raise InputError("this problem has a fixed schedule; the trip time cannot change")
            ubg[self.time_row] = trip_time_limit_s * (1 - 1e-7)  # IPOPT relaxes by ~1e-8
        start = warm.x if warm is not None else (self.x0 if x0 is None else x0)
        duals = (warm.lam_g, warm.lam_x) if warm is not None else None
        iterations, solve_s = 0, 0.0
        for _ in range(BAND_ROUNDS):
            raw = self.nlp.run(
                self.p,
                x0=start,
                lbx=lbx,
                lbg=lbg,
                ubg=ubg,
                duals=duals,
                max_iter=max_iter,
                mu=mu,
                line_search=line_search,
                progress=progress,
            )
            iterations, solve_s = iterations + raw.iterations, solve_s + raw.solve_time_s
            if not (self.hvac_control and self.free_timing and raw.success):
                break
            # the cabin band must hold from the warm-up time of the *solution*'s clock:
            # when a sample after it is not bounded, the band is moved to that clock and
            # solved again from there
            _, hh, _ = self.samples(raw.x)
            t_end = np.cumsum(hh)
            idx = self._cabin_idx
            free = self.lbx[idx] < THERMAL_BOUNDS_C["cabin_temp_c"][0] + 1.0
            if not np.any(free & (t_end >= self.comfort.cabin_warmup_s)):
                break
            lo, hi = self._band_at(t_end)
            self.lbx[idx], self.ubx[idx] = lo, hi
            if lbx is not None:
                lbx[idx] = lo
            start, duals = np.clip(raw.x, self.lbx, self.ubx), (raw.lam_g, raw.lam_x)
        raw = dataclasses.replace(raw, iterations=iterations, solve_time_s=solve_s)
        v, hh, soc = self.samples(raw.x)
        acc = np.diff(v) / hh
        return Solution(
            time_s=np.concatenate([[0.0], np.cumsum(hh)]),
            speed_mps=np.maximum(v, 0.0),
            soc=np.r_[self.soc0, soc],
            predicted_soc_drop=float(self.soc0 - soc[-1]),
            success=raw.success,
            status=raw.status,
            iterations=raw.iterations,
            solve_time_s=raw.solve_time_s,
            build_time_s=self.build_time_s,
            objective=raw.objective,
            x=raw.x,
            lam_g=raw.lam_g,
            lam_x=raw.lam_x,
            comfort_term=float(self._comfort_weight * np.sum(acc**2 * hh)),
            hvac_cabin_heat_w=None if self._hvac_idx is None else kw_to_w(raw.x[self._hvac_idx]),
            solver=raw.solver,
        )


def _interval_count(trip: Trip) -> int:
    """Intervals of a trip: its phases' and its dwells'."""
    n = trip.initial_dwell_intervals if trip.initial_dwell_s > 0 else 0
    for ph in trip.phases:
        n += ph.n_intervals + (ph.dwell_intervals if ph.dwell_s > 0 else 0)
    return n


def _limit_samples(ph: Phase) -> np.ndarray:
    s = np.linspace(ph.start_m, ph.start_m + ph.distance_m, 200)
    f = ph.speed_limit_mps
    return np.asarray(f(s) if callable(f) else f + 0 * s, dtype=float)


def _mean_limit(ph: Phase) -> float:
    return float(np.mean(_limit_samples(ph)))


def _max_limit(ph: Phase) -> float:
    return float(np.max(_limit_samples(ph)))


def _free_phase_guess_s(ph: Phase, comfort: Comfort) -> float:
    """The duration of a free phase's guess [s]: at half its mean speed limit (at least
    4 m/s), and no shorter than a trapezoid whose ramps (a fifth of the phase each) keep
    the comfort bounds' acceleration: a short phase under a high limit (a cycle's
    micro-trip in same-stops mode) would otherwise be guessed at tens of m/s²."""
    t = ph.distance_m / max(4.0, 0.5 * _mean_limit(ph))
    # (a tenth to spare: on the intervals the trapezoid's corners cut its area a little)
    a = 0.9 * min(comfort.max_acceleration_mps2, comfort.max_deceleration_mps2)
    # the trapezoid covers 0.8 V T with ramps V / (0.2 T): a = d / (0.16 T²)
    return max(t, math.sqrt(ph.distance_m / (0.16 * a)))


def _positions(speeds: np.ndarray, start_m: float, distance_m: float) -> np.ndarray:
    """The inner sample positions [m] of a phase driven at ``speeds`` on equal steps,
    scaled to cover ``distance_m`` from ``start_m``."""
    seg = np.concatenate([[0.0], np.cumsum(0.5 * (speeds[1:] + speeds[:-1]))])
    return start_m + seg[1:-1] / max(seg[-1], 1e-9) * distance_m


def _trapezoid_guess(
    n: int,
    distance_m: float,
    duration_s: float,
    from_rest: bool = True,
    to_rest: bool = True,
    ramp_mps2: float = 0.0,
) -> np.ndarray:
    """Trapezoidal speed guess with the right distance (accelerate, cruise, brake); the
    ramps only at the ends that are at rest. A ramp takes a fifth of the phase, or where
    ``ramp_mps2`` [m/s²] reaches the cruise sooner, that (at least one interval): a
    500-km leg guessed with 100-km ramps took 450 iterations, as IPOPT flattened them."""
    x = np.linspace(0, 1, n + 1)
    r = 0.2
    if ramp_mps2 > 0:
        cruise = distance_m / max(0.8 * duration_s, 1e-9)
        r = float(np.clip(cruise / ramp_mps2 / max(duration_s, 1e-9), 1.0 / n, 0.2))
    up = x / r if from_rest else np.full_like(x, np.inf)
    down = (1 - x) / r if to_rest else np.full_like(x, np.inf)
    shape = np.minimum(1.0, np.minimum(up, down))
    area = np.sum(0.5 * (shape[1:] + shape[:-1])) * duration_s / n
    return shape * distance_m / max(area, 1e-9)


__all__ = ["AUTO", "MAX_ITERATIONS", "SOLVERS", "Solution", "TripNLP", "check_solver", "solver_for"]
