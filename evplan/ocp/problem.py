"""Eco-driving as a nonlinear program on the simulator's own discretisation.

A trip is a sequence of *phases*: drive a distance from rest to rest, then stand still
for a dwell time. Phase ``i`` has ``N_i`` intervals of equal length ``h_i`` (fixed in
same-schedule mode, free otherwise). The decision variables are the speeds at the
samples, the interval lengths, positions (when road data depend on position) and SOC.
Everything else is exactly what :func:`evplan.simulate` does with a cycle:

* acceleration ``(v_k − v_{k−1})/h``, forces at the interval-mean speed, distance by the
  trapezoidal rule — the same :func:`evplan.model.equations` ``power_flow`` Function;
* SOC by the same explicit ``battery_step`` Function, as equality constraints;
* the objective is the SOC drop ``soc_0 − soc_N``.

So re-simulating the optimal profile reproduces the predicted SOC drop up to the solver
tolerance: the discretisation cannot be exploited. See ``docs/ocp_formulation.md``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from evplan.errors import EvplanError, InputError
from evplan.model.equations import POWER_FLOW_OUTPUTS, model_functions
from evplan.model.params import Vehicle

_OUT = {n: i for i, n in enumerate(POWER_FLOW_OUTPUTS)}


@dataclass(frozen=True, kw_only=True)
class Comfort:
    """Comfort bounds and the optional comfort weight.

    Parameters
    ----------
    max_acceleration_mps2 : float
        Upper bound on acceleration [m/s²].
    max_deceleration_mps2 : float
        Upper bound on deceleration (positive number) [m/s²].
    max_jerk_mps3 : float or None
        Bound on the change of acceleration between intervals [m/s³]; None: no bound.
    weight : float
        Weight on ``Σ a² h`` added to the objective (SOC drop in %-points), off (0) by
        default; reported when on [%-pt·s³/m²].
    """

    max_acceleration_mps2: float = 2.0
    max_deceleration_mps2: float = 2.5
    max_jerk_mps3: float | None = 2.5
    weight: float = 0.0


@dataclass(frozen=True)
class Phase:
    """Drive ``distance_m`` from rest to rest in ``n_intervals`` steps, then dwell.

    ``duration_s`` fixed (same-schedule) or None (free). ``speed_limit_mps`` and
    ``grade`` are callables of position within the whole trip [m] (``np``/``ca`` generic),
    or constants. ``start_m`` is the phase's start position along the trip.
    """

    distance_m: float
    n_intervals: int
    duration_s: float | None
    dwell_s: float
    start_m: float = 0.0
    speed_limit_mps: float | Callable = 40.0
    grade: float | Callable = 0.0
    dwell_intervals: int = 1


@dataclass
class Trip:
    """A sequence of phases and the overall time limit."""

    phases: list[Phase]
    name: str
    trip_time_limit_s: float | None = None
    initial_dwell_s: float = 0.0
    initial_dwell_intervals: int = 1
    position_dependent: bool = False
    meta: dict = field(default_factory=dict)

    @property
    def distance_m(self) -> float:
        return float(sum(p.distance_m for p in self.phases))

    @property
    def dwell_total_s(self) -> float:
        return float(self.initial_dwell_s + sum(p.dwell_s for p in self.phases))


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


def _const_or_call(f, s):
    return f(s) if callable(f) else f + 0 * s


class TripNLP:
    """The NLP of a trip, built once; solve it for several time limits (warm-started).

    Parameters
    ----------
    vehicle : Vehicle
    trip : Trip
    comfort : Comfort
    objective : {"soc", "time"}
        Minimise the SOC drop (default) or the trip time (minimum-time problem).
    solver : {"ipopt", "fatrop"}
    """

    def __init__(
        self,
        vehicle: Vehicle,
        trip: Trip,
        comfort: Comfort = Comfort(),
        *,
        objective: str = "soc",
        solver: str = "ipopt",
    ):
        t0 = time.perf_counter()
        comfort = comfort or Comfort()
        if objective not in ("soc", "time"):
            raise InputError(f"objective must be 'soc' or 'time', got {objective!r}")
        self.vehicle, self.trip, self.comfort, self.kind = vehicle, trip, comfort, objective
        fns = model_functions(vehicle, smooth=True)
        p = vehicle.parameter_vector()
        b = vehicle.battery
        soc0 = b.initial_soc

        xs, lbx, ubx, x0 = [], [], [], []  # decision variables (blocks)
        gs, lbg, ubg = [], [], []

        def var(name, n, lo, hi, guess):
            v = ca.SX.sym(name, n)
            xs.append(v)
            lbx.append(np.broadcast_to(lo, (n,)).astype(float))
            ubx.append(np.broadcast_to(hi, (n,)).astype(float))
            x0.append(np.broadcast_to(guess, (n,)).astype(float))
            return v

        def con(expr, lo, hi):
            n = expr.numel()
            gs.append(ca.vec(expr))
            lbg.append(np.broadcast_to(lo, (n,)).astype(float))
            ubg.append(np.broadcast_to(hi, (n,)).astype(float))

        # sample speeds, sample grades and interval lengths of the whole trip, in order
        samples, grades, steps = [ca.SX(0.0)], [ca.SX(0.0)], []
        if trip.initial_dwell_s > 0:
            m0 = trip.initial_dwell_intervals
            samples += [ca.SX(0.0)] * m0
            grades += [ca.SX(0.0)] * m0
            steps += [ca.SX(trip.initial_dwell_s / m0)] * m0
        total_time = ca.SX(trip.dwell_total_s)
        a_max, d_max = comfort.max_acceleration_mps2, comfort.max_deceleration_mps2
        self._speed_vars = []
        for i, ph in enumerate(trip.phases):
            n = ph.n_intervals
            t_guess = ph.duration_s or ph.distance_m / max(4.0, 0.5 * _mean_limit(ph))
            cap = _max_limit(ph)
            v = var(
                f"v{i}",
                n + 1,
                0.0,
                np.r_[0.0, np.full(n - 1, cap), 0.0],
                _trapezoid_guess(n, ph.distance_m, t_guess),
            )
            self._speed_vars.append(v)
            if ph.duration_s is not None:
                h = ca.SX(ph.duration_s / n)
            else:
                h = var(f"h{i}", 1, 0.05, 30.0, t_guess / n)
            total_time = total_time + h * n
            vbar = 0.5 * (v[1:] + v[:-1])
            acc = (v[1:] - v[:-1]) / h
            con(acc, -d_max, a_max)
            if comfort.max_jerk_mps3 is not None and n > 1:
                con((acc[1:] - acc[:-1]) / h, -comfort.max_jerk_mps3, comfort.max_jerk_mps3)
            if trip.position_dependent:
                lo_s, hi_s = ph.start_m, ph.start_m + ph.distance_m
                s = var(
                    f"s{i}",
                    n + 1,
                    np.r_[lo_s, np.full(n - 1, lo_s), hi_s],
                    np.r_[lo_s, np.full(n - 1, hi_s), hi_s],
                    np.linspace(lo_s, hi_s, n + 1),
                )
                con(s[1:] - s[:-1] - vbar * h, 0.0, 0.0)
                con(v[1:-1] - _const_or_call(ph.speed_limit_mps, s[1:-1]), -np.inf, 0.0)
                g = _const_or_call(ph.grade, s)
            else:
                con(ca.sum1(vbar) * h - ph.distance_m, 0.0, 0.0)
                g = ca.SX.zeros(n + 1) + (
                    ph.grade if not callable(ph.grade) else ph.grade(ph.start_m)
                )
            grades[-1] = g[0]
            samples += ca.vertsplit(v[1:])
            grades += ca.vertsplit(g[1:])
            steps += [h] * n
            if ph.dwell_s > 0:
                m = ph.dwell_intervals
                samples += [ca.SX(0.0)] * m
                grades += [g[-1]] * m
                steps += [ca.SX(ph.dwell_s / m)] * m
        V, G, HH = ca.vertcat(*samples), ca.vertcat(*grades), ca.vertcat(*steps)
        VB, AC, GR = 0.5 * (V[1:] + V[:-1]), (V[1:] - V[:-1]) / HH, 0.5 * (G[1:] + G[:-1])
        N = VB.numel()
        pf = fns.power_flow.map(N)(VB.T, AC.T, GR.T, ca.SX.zeros(1, N), p)
        pb = pf[_OUT["battery_power_w"]].T
        soc = var("soc", N, 0.0, 1.0, np.linspace(soc0, soc0 - 0.05, N))
        soc_prev = ca.vertcat(soc0, soc[:-1])
        step = fns.battery_step.map(N)(soc_prev.T, pb.T, HH.T, p)
        con(100 * (soc - step[0].T), 0.0, 0.0)
        # limits: motor torque and power (traction), battery power
        t_m = pf[_OUT["motor_torque_nm"]]
        w_m = pf[_OUT["motor_speed_radps"]]
        con(t_m / vehicle.motor.peak_torque_nm, -np.inf, 1.0)
        con(t_m * w_m / vehicle.motor.peak_power_w, -np.inf, 1.0)
        con(pb / b.max_discharge_power_w, -b.max_charge_power_w / b.max_discharge_power_w, 1.0)
        self.free_timing = any(ph.duration_s is None for ph in trip.phases)
        if self.free_timing:
            limit = trip.trip_time_limit_s if trip.trip_time_limit_s is not None else np.inf
            con(total_time, -np.inf, limit * (1 - 1e-7))  # IPOPT relaxes bounds by ~1e-8

        soc_drop_pct = 100 * (soc0 - soc[-1])
        comfort_term = comfort.weight * ca.sum1(AC**2 * HH)
        f = soc_drop_pct + comfort_term if objective == "soc" else total_time / 100
        self.x = ca.vertcat(*xs)
        self.g = ca.vertcat(*gs)
        self.lbx, self.ubx = np.concatenate(lbx), np.concatenate(ubx)
        self.x0 = np.concatenate(x0)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._outputs = ca.Function(
            "outputs", [self.x], [V, HH, soc, soc_drop_pct, comfort_term, total_time, pb]
        )
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": 3000,
            "ipopt.tol": 1e-9,
            "ipopt.acceptable_tol": 1e-6,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
        }
        if solver == "fatrop":
            opts = {"print_time": False, "structure_detection": "auto", "fatrop.print_level": 0}
        elif solver != "ipopt":
            raise InputError(f"solver must be 'ipopt' or 'fatrop', got {solver!r}")
        self.solver_name = solver
        self.solver = ca.nlpsol("eco", solver, {"x": self.x, "f": f, "g": self.g}, opts)
        self.soc0 = soc0
        self.build_time_s = time.perf_counter() - t0

    def set_initial_speeds(
        self,
        speeds: list[np.ndarray],
        durations: list[float] | None = None,
        soc: np.ndarray | None = None,
    ) -> None:
        """Initial guess from given speed samples per phase (e.g. the reference cycle)."""
        x0 = self.x0.copy()
        off = 0
        for i, ph in enumerate(self.trip.phases):
            n = ph.n_intervals
            x0[off : off + n + 1] = speeds[i]
            off += n + 1
            if ph.duration_s is None:
                x0[off] = (durations[i] if durations else x0[off] * n) / n
                off += 1
            if self.trip.position_dependent:
                seg = np.concatenate([[0.0], np.cumsum(0.5 * (speeds[i][1:] + speeds[i][:-1]))])
                seg = seg / max(seg[-1], 1e-9) * ph.distance_m
                x0[off : off + n + 1] = ph.start_m + seg
                off += n + 1
        if soc is not None:
            x0[off : off + soc.size] = soc
        self.x0 = x0

    def solve(
        self, trip_time_limit_s: float | None = None, warm: Solution | None = None
    ) -> Solution:
        """Solve; ``trip_time_limit_s`` overrides the limit (free-timing problems)."""
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        if trip_time_limit_s is not None:
            if not self.free_timing:
                raise InputError("this problem has a fixed schedule; the trip time cannot change")
            ubg[-1] = trip_time_limit_s * (1 - 1e-7)  # IPOPT relaxes bounds by ~1e-8
        args = {"x0": self.x0, "lbx": self.lbx, "ubx": self.ubx, "lbg": lbg, "ubg": ubg}
        if warm is not None:
            args.update(x0=warm.x, lam_g0=warm.lam_g, lam_x0=warm.lam_x)
        t0 = time.perf_counter()
        sol = self.solver(**args)
        dt = time.perf_counter() - t0
        st = self.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        v, hh, soc, drop, comfort_term, _, _ = (np.asarray(o).ravel() for o in self._outputs(x))
        times = np.concatenate([[0.0], np.cumsum(hh)])
        speeds = v
        success = bool(st.get("success", False))
        return Solution(
            time_s=times,
            speed_mps=np.maximum(speeds, 0.0),
            soc=np.r_[self.soc0, soc],
            predicted_soc_drop=float(drop[0]) / 100,
            success=success,
            status=str(st.get("return_status", "unknown")),
            iterations=int(st.get("iter_count", 0)),
            solve_time_s=dt,
            build_time_s=self.build_time_s,
            objective=float(sol["f"]),
            x=x,
            lam_g=np.asarray(sol["lam_g"]).ravel(),
            lam_x=np.asarray(sol["lam_x"]).ravel(),
            comfort_term=float(comfort_term[0]),
        )


def _limit_samples(ph: Phase) -> np.ndarray:
    s = np.linspace(ph.start_m, ph.start_m + ph.distance_m, 200)
    return np.asarray(_const_or_call(ph.speed_limit_mps, s), dtype=float)


def _mean_limit(ph: Phase) -> float:
    return float(np.mean(_limit_samples(ph)))


def _max_limit(ph: Phase) -> float:
    return float(np.max(_limit_samples(ph)))


def _trapezoid_guess(n: int, distance_m: float, duration_s: float) -> np.ndarray:
    """Trapezoidal speed guess with the right distance (accelerate, cruise, brake)."""
    x = np.linspace(0, 1, n + 1)
    shape = np.minimum(1.0, np.minimum(x, 1 - x) / 0.2)
    area = np.sum(0.5 * (shape[1:] + shape[:-1])) * duration_s / n
    return shape * distance_m / max(area, 1e-9)


__all__ = ["Comfort", "EvplanError", "Phase", "Solution", "Trip", "TripNLP"]
