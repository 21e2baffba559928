"""Eco-driving as a nonlinear program on the simulator's own discretisation.

A trip is a sequence of *phases*: drive a distance from rest to rest, then stand still
for a dwell time. Phase ``i`` has ``N_i`` intervals of equal length ``h_i`` (fixed in
same-schedule mode, free otherwise). The decision variables are the speeds at the
samples, the interval lengths, positions (when road data depend on position) and SOC.
Everything else is exactly what :func:`evplan.simulate` does with a cycle:

* acceleration ``(v_k − v_{k−1})/h``, forces at the interval-mean speed, distance by the
  trapezoidal rule, SOC by coulomb counting — the same :func:`evplan.model.equations`
  ``step`` Function (with the BMS charge acceptance near ``max_soc``), the SOC chain as
  equality constraints, the SOC bounded by ``[min_soc, max_soc]``;
* the objective is the SOC drop ``soc_0 − soc_N``.

So re-simulating the optimal profile reproduces the predicted SOC drop up to the solver
tolerance: the discretisation cannot be exploited. See ``docs/ocp_formulation.md``.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from evplan.errors import InputError
from evplan.model.equations import POWER_FLOW_OUTPUTS, Params, model_functions
from evplan.model.params import Vehicle
from evplan.ocp.blocks import Linear, StageBlockNLP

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

    def __post_init__(self) -> None:
        for name, hi in (("max_acceleration_mps2", 10.0), ("max_deceleration_mps2", 10.0)):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, int | float) or not 0 < x <= hi:
                raise InputError(f"must be a number in (0, {hi:g}], got {x!r}", source=name)
        j = self.max_jerk_mps3
        if j is not None and (
            isinstance(j, bool) or not isinstance(j, int | float) or not 0 < j <= 100
        ):
            raise InputError(
                f"must be a number in (0, 100] or None (no bound), got {j!r}",
                source="max_jerk_mps3",
            )
        w = self.weight
        if isinstance(w, bool) or not isinstance(w, int | float) or not 0 <= w < 1e6:
            raise InputError(f"must be a number ≥ 0, got {w!r}", source="weight")


@dataclass(frozen=True)
class Phase:
    """Drive ``distance_m`` in ``n_intervals`` steps, then dwell.

    A phase starts where the previous one ended (at rest for the first) and ends at rest,
    or, with ``end_at_rest=False``, at speed (a traffic light passed on green: the next
    phase continues from the speed reached; no dwell). ``duration_s`` fixed
    (same-schedule) or None (free). ``speed_limit_mps`` and ``grade`` are callables of
    position within the whole trip [m] (``np``/``ca`` generic), or constants.
    ``start_m`` is the phase's start position along the trip.
    """

    distance_m: float
    n_intervals: int
    duration_s: float | None
    dwell_s: float
    start_m: float = 0.0
    speed_limit_mps: float | Callable = 40.0
    grade: float | Callable = 0.0
    dwell_intervals: int = 1
    end_at_rest: bool = True


@dataclass
class Trip:
    """A sequence of phases and the overall time limit."""

    phases: list[Phase]
    name: str
    trip_time_limit_s: float | None = None
    initial_dwell_s: float = 0.0
    initial_dwell_intervals: int = 1
    position_dependent: bool = False
    #: end minus start elevation along the trip [m] (negative: net descent)
    net_elevation_change_m: float = 0.0
    #: steepest |grade| of the trip (rise over run) [-]
    max_abs_grade: float = 0.0
    #: names of the crossings (traffic lights), one per phase that ends at speed, in
    #: order; their passing times get a row each (see :meth:`TripNLP.solve`)
    crossings: tuple[str, ...] = ()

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


#: NLP solvers the planner offers.
SOLVERS = ("ipopt",)


def check_solver(solver: str) -> None:
    """Refuse a solver the planner does not offer, saying why.

    FATROP was tried: its structure detection rejects this formulation (variables are
    grouped by kind, not interleaved stage by stage, and the per-phase distance sums
    couple stages), so it is not offered.
    """
    if solver == "fatrop":
        raise InputError(
            "FATROP is not offered: its structure detection rejects this formulation "
            "(variables grouped by kind, not stage by stage; per-phase sums couple stages); "
            "use 'ipopt'",
            source="solver",
        )
    if solver not in SOLVERS:
        raise InputError(f"must be one of {', '.join(SOLVERS)}, got {solver!r}", source="solver")


def _const_or_call(f, s):
    return f(s) if callable(f) else f + 0 * s


class TripNLP:
    """The NLP of a trip, built once; solve it for several time limits (warm-started).

    Decision variables: the inner speed samples of each phase, the step length of each
    interval of a free-timing phase (chained equal within the phase), the position of
    each inner sample on position-dependent trips (routes, graded cycles), and the SOC at
    the end of every interval. Every interval is one call of the ``stage`` Function (the
    model's ``step`` with the SOC-dependent charge acceptance, the model's own torque
    curve, speed and battery limits, distance, comfort and jerk), and every constraint is
    linear in the stage outputs, so the NLP is assembled from stage blocks
    (:class:`evplan.ocp.blocks.StageBlockNLP`): no symbolic differentiation of the whole
    problem.

    Parameters
    ----------
    vehicle : Vehicle
    trip : Trip
    comfort : Comfort, optional
    objective : {"soc", "time"}
        Minimise the SOC drop (default) or the trip time (minimum-time problem).
    solver : {"ipopt"}
        See :func:`check_solver`.
    smoothing_scale : float
        Multiplies every smoothing width of the model's switches
        (:class:`evplan.model.equations.Switches`); below 1 the NLP is closer to the
        exact model and harder to solve (used to polish an optimum).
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
    ):
        t0 = time.perf_counter()
        comfort = comfort or Comfort()
        if objective not in ("soc", "time"):
            raise InputError(f"objective must be 'soc' or 'time', got {objective!r}")
        check_solver(solver)
        self.vehicle, self.trip, self.comfort, self.kind = vehicle, trip, comfort, objective
        self.solver_name = solver
        self.p = vehicle.parameter_vector()
        b = vehicle.battery
        soc0 = self.soc0 = b.initial_soc
        positional = trip.position_dependent

        # ---- variables and the sample layout (numpy index maps; -1: a constant)
        lbx, ubx, x0 = [], [], []

        def var(n, lo, hi, guess) -> int:
            off = sum(a.size for a in lbx)
            lbx.append(np.broadcast_to(np.asarray(lo, float), (n,)).copy())
            ubx.append(np.broadcast_to(np.asarray(hi, float), (n,)).copy())
            x0.append(np.broadcast_to(np.asarray(guess, float), (n,)).copy())
            return off

        V_i, V_c = [-1], [0.0]  # speed samples
        H_i, H_c = [], []  # interval lengths
        Q_i, Q_c = [-1], [0.0]  # position (positional trips) or grade at each sample
        phases = []  # (first interval, n, h offset or None, phase)
        self._layout = []

        def dwell(duration, m, q_const):
            V_i.extend([-1] * m)
            V_c.extend([0.0] * m)
            H_i.extend([-1] * m)
            H_c.extend([duration / m] * m)
            Q_i.extend([-1] * m)
            Q_c.extend([q_const] * m)

        if trip.initial_dwell_s > 0:
            dwell(trip.initial_dwell_s, trip.initial_dwell_intervals, 0.0)
        at_rest = True  # the trip starts at rest
        for ph in trip.phases:
            n = ph.n_intervals
            first = len(H_i)
            t_guess = ph.duration_s or ph.distance_m / max(4.0, 0.5 * _mean_limit(ph))
            guess = _trapezoid_guess(n, ph.distance_m, t_guess, at_rest, ph.end_at_rest)
            n_v = n - 1 if ph.end_at_rest else n  # a passing phase: its end speed is free
            v_off = var(n_v, 0.0, _max_limit(ph), guess[1 : 1 + n_v])
            entry = {"v": (v_off, n_v), "starts_at_rest": at_rest}
            at_rest = ph.end_at_rest
            V_i.extend([*range(v_off, v_off + n_v), *([-1] if ph.end_at_rest else [])])
            V_c.extend([0.0] * n)
            if ph.duration_s is not None:
                h_off = None
                H_i.extend([-1] * n)
                H_c.extend([ph.duration_s / n] * n)
            else:
                h_off = var(n, 0.05, 30.0, t_guess / n)
                entry["h"] = (h_off, n)
                H_i.extend(range(h_off, h_off + n))
                H_c.extend([0.0] * n)
            lo_s, hi_s = ph.start_m, ph.start_m + ph.distance_m
            if positional:
                s_off = var(n - 1, lo_s, hi_s, np.linspace(lo_s, hi_s, n + 1)[1:-1])
                entry["s"] = (s_off, n - 1)
                Q_i[-1], Q_c[-1] = -1, lo_s  # the phase starts at its start position
                Q_i.extend([*range(s_off, s_off + n - 1), -1])
                Q_c.extend([0.0] * (n - 1) + [hi_s])
            else:
                g0 = float(ph.grade if not callable(ph.grade) else ph.grade(ph.start_m))
                Q_c[-1] = g0
                Q_i.extend([-1] * n)
                Q_c.extend([g0] * n)
            phases.append((first, n, h_off, ph))
            self._layout.append(entry)
            if ph.dwell_s > 0:
                dwell(ph.dwell_s, ph.dwell_intervals, hi_s if positional else 0.0)
        N = len(H_i)
        soc_off = var(N, b.min_soc, b.max_soc, np.linspace(soc0, max(soc0 - 0.05, b.min_soc), N))
        self._soc_offset = soc_off
        # an RC battery: its polarisation voltages at every sample (zero at the start)
        pairs = vehicle.battery.rc_pairs
        u_offs = [var(N, -1e3, 1e3, 0.0) for _ in range(pairs)]
        n_x = sum(a.size for a in lbx)
        V_i, V_c, H_i, H_c, Q_i, Q_c = (np.asarray(a) for a in (V_i, V_c, H_i, H_c, Q_i, Q_c))
        S_i = np.r_[-1, np.arange(soc_off, soc_off + N)]
        S_c = np.r_[soc0, np.zeros(N)]
        k = np.arange(N)
        prev = np.maximum(k - 1, 0)
        # stage inputs: v_{k-1}, v_k, v_{k+1}, h_{k-1}, h_k, soc_k, soc_{k+1}, q_k, q_{k+1}
        U_i = [np.r_[-1, np.arange(u, u + N)] for u in u_offs]
        index = np.column_stack(
            [
                np.where(k > 0, V_i[prev], -1),
                V_i[k],
                V_i[k + 1],
                np.where(k > 0, H_i[prev], -1),
                H_i[k],
                S_i[k],
                S_i[k + 1],
                Q_i[k],
                Q_i[k + 1],
                *[c for ui in U_i for c in (ui[k], ui[k + 1])],
            ]
        )
        const = np.column_stack(
            [
                np.where(k > 0, V_c[prev], 0.0),
                V_c[k],
                V_c[k + 1],
                np.where(k > 0, H_c[prev], 1.0),
                H_c[k],
                S_c[k],
                S_c[k + 1],
                Q_c[k],
                Q_c[k + 1],
                *[np.zeros(N) for _ in range(2 * pairs)],
            ]
        )
        self._maps = (V_i, V_c, H_i, H_c)

        # ---- constraints: linear in the stage outputs Y[k, i] and in x
        ny = len(STAGE_OUTPUTS)
        Y = {name: i for i, name in enumerate(STAGE_OUTPUTS)}
        ay, ax, bb, lbg, ubg = [], [], [], [], []
        row = 0

        def rows(ks, out, lo, hi, *, x_terms=(), b_val=0.0):
            """One row per interval in ``ks``: ``Y[k, out] + Σ c x[j] + b`` within bounds."""
            nonlocal row
            ks = np.asarray(ks, dtype=np.int64)
            r = row + np.arange(ks.size)
            if out is not None:
                ay.append(Linear.of(r, ks * ny + Y[out], 1.0))
            for coef, cols in x_terms:
                cols = np.asarray(cols, dtype=np.int64)
                ok = cols >= 0
                ax.append(Linear.of(r[ok], cols[ok], coef))
            bb.append(np.broadcast_to(np.asarray(b_val, float), ks.shape))
            lbg.append(np.broadcast_to(np.asarray(lo, float), ks.shape))
            ubg.append(np.broadcast_to(np.asarray(hi, float), ks.shape))
            row += ks.size

        rows(k, "soc_residual", 0.0, 0.0)
        for j in range(pairs):
            rows(k, f"polarization_residual_{j + 1}", 0.0, 0.0)
        for (first, n, h_off, ph), entry in zip(phases, self._layout, strict=True):
            ks = np.arange(first, first + n)
            if h_off is not None:  # one step length per phase, chained equal
                hs = np.arange(h_off, h_off + n)
                rows(ks[:-1], None, 0.0, 0.0, x_terms=((1.0, hs[1:]), (-1.0, hs[:-1])))
            rows(ks, "torque_margin", -np.inf, 0.0)
            rows(ks, "motor_speed", -np.inf, 1.0)
            rows(ks, "battery_power", -b.max_charge_power_w / b.max_discharge_power_w, 1.0)
            rows(ks, "acceleration", -comfort.max_deceleration_mps2, comfort.max_acceleration_mps2)
            if comfort.max_jerk_mps3 is not None:  # across a crossing too (no stop there)
                jk = ks[1:] if entry["starts_at_rest"] else ks
                if jk.size:
                    rows(jk, "jerk", -comfort.max_jerk_mps3, comfort.max_jerk_mps3)
            if positional:  # s_{k+1} - s_k = distance of interval k; v within the limit
                qn, qp = Q_i[ks + 1], Q_i[ks]
                b_pos = np.where(qn < 0, Q_c[ks + 1], 0.0) - np.where(qp < 0, Q_c[ks], 0.0)
                ay.append(Linear.of(row + np.arange(n), ks * ny + Y["distance"], -1.0))
                rows(ks, None, 0.0, 0.0, x_terms=((1.0, qn), (-1.0, qp)), b_val=b_pos)
                rows(ks[:-1], "limit_excess", -np.inf, 0.0)
            else:  # the phase's distance
                ay.append(Linear.of(np.full(n, row), ks * ny + Y["distance"], 1.0))
                bb.append(np.array([-ph.distance_m]))
                lbg.append(np.zeros(1))
                ubg.append(np.zeros(1))
                row += 1
        self.free_timing = any(h is not None for _, _, h, _ in phases)
        # the passing time of each crossing (a phase ending at speed): one row each, its
        # bounds the green window chosen for it (unbounded until given to solve())
        self.crossing_rows = []
        for first, n, _, ph in phases:
            if not ph.end_at_rest:
                end = first + n
                hv = H_i[:end][H_i[:end] >= 0]
                ax.append(Linear.of(np.full(hv.size, row), hv, 1.0))
                bb.append(np.array([float(H_c[:end][H_i[:end] < 0].sum())]))
                lbg.append(np.array([-np.inf]))
                ubg.append(np.array([np.inf]))
                self.crossing_rows.append(row)
                row += 1
        if len(self.crossing_rows) != len(trip.crossings):
            raise InputError(
                f"trip {trip.name}: {len(self.crossing_rows)} phases end at speed but "
                f"{len(trip.crossings)} crossings are named"
            )
        h_vars = H_i[H_i >= 0]
        fixed_time = float(H_c[H_i < 0].sum())
        if self.free_timing:  # last row: the trip-time limit
            limit = trip.trip_time_limit_s if trip.trip_time_limit_s is not None else np.inf
            ax.append(Linear.of(np.full(h_vars.size, row), h_vars, 1.0))
            bb.append(np.array([fixed_time]))
            lbg.append(np.array([-np.inf]))
            ubg.append(np.array([limit * (1 - 1e-7)]))  # IPOPT relaxes bounds by ~1e-8
            row += 1

        # ---- objective
        c_y = np.zeros((N, ny))
        c_x = np.zeros(n_x)
        if objective == "soc":
            c_x[soc_off + N - 1] = -100.0
            f0 = 100.0 * soc0
            c_y[:, Y["comfort"]] = comfort.weight
        else:
            c_x[h_vars] = 0.01
            f0 = fixed_time / 100.0
        stage = stage_function(vehicle, trip, smoothing_scale)
        self.blocks = StageBlockNLP(
            stage,
            index,
            const,
            Linear.cat(ay),
            Linear.cat(ax),
            np.concatenate(bb),
            c_y,
            c_x,
            f0,
            n_x,
            self.p.size,
        )
        self._comfort_weight = comfort.weight
        self.lbx, self.ubx = np.concatenate(lbx), np.concatenate(ubx)
        self.x0 = np.concatenate(x0)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._solvers: dict = {}
        self._refined: dict[float, TripNLP] = {}
        self._build_args = (vehicle, trip, comfort, objective, solver)
        self._progress: Callable[[str], None] | None = None
        self._callback = _IterationCallback(self, n_x, self.lbg.size)
        self.solver = self._solver(warm=False, max_iter=None)
        self.build_time_s = time.perf_counter() - t0

    def set_initial_speeds(
        self,
        speeds: list[np.ndarray],
        durations: list[float] | None = None,
        soc: np.ndarray | None = None,
    ) -> None:
        """Initial guess from speed samples per phase (e.g. the reference cycle's)."""
        x0 = self.x0.copy()
        for i, (ph, entry) in enumerate(zip(self.trip.phases, self._layout, strict=True)):
            n = ph.n_intervals
            off, cnt = entry["v"]
            x0[off : off + cnt] = speeds[i][1 : 1 + cnt]
            if "h" in entry:
                off, cnt = entry["h"]
                x0[off : off + cnt] = (durations[i] if durations else n) / n
            if "s" in entry:
                sp = speeds[i]
                seg = np.concatenate([[0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]))])
                seg = seg / max(seg[-1], 1e-9) * ph.distance_m
                off, cnt = entry["s"]
                x0[off : off + cnt] = ph.start_m + seg[1:-1]
        if soc is not None:
            x0[self._soc_offset : self._soc_offset + soc.size] = soc
        self.x0 = x0

    def scaled_start(self, trip_time_limit_s: float) -> np.ndarray:
        """The initial guess stretched in time so that the trip takes ``trip_time_limit_s``.

        Speeds are divided and step lengths multiplied by the same factor (the distances
        stay); the SOC guess is kept.
        """
        x = self.x0.copy()
        _, h, _ = self.samples(x)
        V_i, _, H_i, _ = self._maps
        free = H_i >= 0
        drive = h[free].sum()
        fixed = h[~free].sum()
        if drive <= 0 or not self.free_timing:
            return x
        f = max(trip_time_limit_s - fixed, 1e-3) / drive
        x[H_i[free]] *= f
        x[V_i[V_i >= 0]] /= f
        return np.clip(x, self.lbx, self.ubx)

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
            vehicle, trip, comfort, objective, solver = self._build_args
            self._refined[smoothing_scale] = TripNLP(
                vehicle,
                trip,
                comfort,
                objective=objective,
                solver=solver,
                smoothing_scale=smoothing_scale,
            )
        return self._refined[smoothing_scale]

    def _solver(self, *, warm: bool, max_iter: int | None, mu: str = "monotone") -> ca.Function:
        """IPOPT for a cold or a warm (primal and dual) start, built once per setting."""
        key = (warm, max_iter, mu)
        if key not in self._solvers:
            opts = {
                "print_time": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.max_iter": max_iter or MAX_ITERATIONS,
                "ipopt.tol": 1e-9,
                "ipopt.acceptable_tol": 1e-6,
                # monotone converges on every packaged cycle and trip time tried; adaptive
                # is the fallback (see docs/ocp_formulation.md)
                "ipopt.mu_strategy": mu,
                "ipopt.linear_solver": "mumps",
                "ipopt.mumps_pivot_order": 0,  # AMD: about 25 % less per iteration here
                "iteration_callback": self._callback,
            }
            if warm:  # IPOPT ignores the duals it is given unless told to use them
                opts.update(
                    {
                        "ipopt.warm_start_init_point": "yes",
                        "ipopt.warm_start_bound_push": 1e-6,
                        "ipopt.warm_start_slack_bound_push": 1e-6,
                        "ipopt.warm_start_mult_bound_push": 1e-6,
                        "ipopt.mu_init": 1e-5,
                    }
                )
            self._solvers[key] = self.blocks.solver("eco", opts)
        return self._solvers[key]

    def solve(
        self,
        trip_time_limit_s: float | None = None,
        warm: Solution | None = None,
        *,
        x0: np.ndarray | None = None,
        max_iter: int | None = None,
        mu: str = "monotone",
        progress: Callable[[str], None] | None = None,
        windows: list[tuple[float, float]] | None = None,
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
        progress : callable, optional
            Called with a short line (iteration, objective) about every second.
        windows : list of (earliest, latest), optional
            One time window per crossing (``trip.crossings``): the passing time must lie
            within it [s]. Default: unbounded (the crossings are ignored).
        """
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        if windows is not None:
            if len(windows) != len(self.crossing_rows):
                raise InputError(
                    f"{len(windows)} windows given for {len(self.crossing_rows)} crossings"
                )
            for r, (lo, hi) in zip(self.crossing_rows, windows, strict=True):
                # IPOPT relaxes bounds by ~1e-8 relative: tighten so the result holds them
                lbg[r] = lo + 1e-7 * max(1.0, abs(lo))
                ubg[r] = hi - 1e-7 * max(1.0, abs(hi))
        if trip_time_limit_s is not None:
            if not self.free_timing:
                raise InputError("this problem has a fixed schedule; the trip time cannot change")
            ubg[-1] = trip_time_limit_s * (1 - 1e-7)  # IPOPT relaxes bounds by ~1e-8
        args = {"lbx": self.lbx, "ubx": self.ubx, "lbg": lbg, "ubg": ubg, "p": self.p}
        args["x0"] = self.x0 if x0 is None else x0
        if warm is not None:
            args.update(x0=warm.x, lam_g0=warm.lam_g, lam_x0=warm.lam_x)
        solver = self._solver(warm=warm is not None, max_iter=max_iter, mu=mu)
        self._progress = progress
        self._callback.reset()
        t0 = time.perf_counter()
        with _interruptible(self._callback):
            sol = solver(**args)
        self._progress = None
        dt = time.perf_counter() - t0
        st = solver.stats()
        x = np.asarray(sol["x"]).ravel()
        v, hh, soc = self.samples(x)
        acc = np.diff(v) / hh
        return Solution(
            time_s=np.concatenate([[0.0], np.cumsum(hh)]),
            speed_mps=np.maximum(v, 0.0),
            soc=np.r_[self.soc0, soc],
            predicted_soc_drop=float(self.soc0 - soc[-1]),
            success=bool(st.get("success", False)),
            status=str(st.get("return_status", "unknown")),
            iterations=int(st.get("iter_count", 0)),
            solve_time_s=dt,
            build_time_s=self.build_time_s,
            objective=float(sol["f"]),
            x=x,
            lam_g=np.asarray(sol["lam_g"]).ravel(),
            lam_x=np.asarray(sol["lam_x"]).ravel(),
            comfort_term=float(self._comfort_weight * np.sum(acc**2 * hh)),
        )


#: IPOPT's iteration cap for one solve.
MAX_ITERATIONS = 3000


class _IterationCallback(ca.Callback):
    """Reports IPOPT's progress (iteration, objective) to ``nlp._progress``, about 1/s."""

    def __init__(self, nlp: TripNLP, n_x: int, n_g: int):
        ca.Callback.__init__(self)
        self.nlp, self.n_x, self.n_g = nlp, n_x, n_g
        self.reset()
        self.construct("iteration_callback", {})

    def reset(self) -> None:
        self.iteration, self.last, self.t0 = 0, time.perf_counter(), time.perf_counter()
        self.interrupted = False

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n in ("f",):
            return ca.Sparsity.dense(1)
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.n_x)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.n_g)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list) -> list:
        self.iteration += 1
        now = time.perf_counter()
        report = self.nlp._progress
        if report is not None and now - self.last >= 1.0:
            self.last = now
            report(
                f"iteration {self.iteration}, objective {float(arg[1]):.6g} ({now - self.t0:.0f} s)"
            )
        return [1 if self.interrupted else 0]  # non-zero: IPOPT stops (User_Requested_Stop)


@contextlib.contextmanager
def _interruptible(callback: _IterationCallback):
    """Ctrl-C during a solve stops IPOPT at its next iteration, then raises
    ``KeyboardInterrupt`` (IPOPT itself never sees the signal)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(_signum, _frame):
        callback.interrupted = True

    previous = signal.signal(signal.SIGINT, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if callback.interrupted:
        raise KeyboardInterrupt


#: Outputs of the OCP's per-interval ``stage`` Function, in order.
STAGE_OUTPUTS: tuple[str, ...] = (
    "soc_residual",  # 100 (soc_{k+1} - step(soc_k, ...)) [%-pt]
    "acceleration",  # (v_{k+1} - v_k)/h_k [m/s²]
    "torque_margin",  # (T_m - T_lim(ω))/T_peak: the model's torque curve, <= 0 [-]
    "motor_speed",  # ω_m/ω_max, <= 1 [-]
    "battery_power",  # P_b/P_discharge_max [-]
    "distance",  # v̄ h [m]
    "comfort",  # a² h [m²/s³]
    "jerk",  # (a_k - a_{k-1})/h_k [m/s³]
    "limit_excess",  # v_{k+1} - limit(s_{k+1}) (positional trips) [m/s]
    "polarization_residual_1",  # u1_{k+1} - step(...) of an RC battery (else 0) [V]
    "polarization_residual_2",  # the same, second RC pair [V]
)


def stage_function(vehicle: Vehicle, trip: Trip, smoothing_scale: float = 1.0) -> ca.Function:
    """One interval of the OCP: the model's ``step`` and the quantities constrained."""
    fns = model_functions(vehicle, smooth=True, smoothing_scale=smoothing_scale)
    pairs = fns.n_states - 1
    z = ca.SX.sym("z", 9 + 2 * pairs)  # + (u_j,k, u_j,k+1) per RC pair
    p = ca.SX.sym("p", vehicle.parameter_vector().size)
    P = Params(p)
    vpp, vp, vn, hp, hn, sp, sn, qp, qn = ca.vertsplit(z[:9])
    up = [z[9 + 2 * j] for j in range(pairs)]
    un = [z[10 + 2 * j] for j in range(pairs)]
    vbar, acc = 0.5 * (vp + vn), (vn - vp) / hn
    acc_prev = (vp - vpp) / hp
    if trip.position_dependent:  # q is the position along the trip
        ph = trip.phases[0]
        gp, gn = _const_or_call(ph.grade, qp), _const_or_call(ph.grade, qn)
        excess = vn - _const_or_call(ph.speed_limit_mps, qn)
    else:  # q is the grade itself
        gp, gn, excess = qp, qn, 0.0 * vn
    # the simulator's step: power flow with the SOC-dependent charge acceptance (a full
    # battery takes no regeneration) and the coulomb-counting SOC update
    st = fns.step(ca.vertcat(sp, *up), vbar, acc, 0.5 * (gp + gn), 0, hn, p)
    pf = st[1:]
    out = pf.__getitem__
    pol = [un[j] - st[0][1 + j] for j in range(pairs)] + [0.0 * vn] * (2 - pairs)
    y = ca.vertcat(
        100 * (sn - st[0][0]),
        acc,
        (out(_OUT["motor_torque_nm"]) - out(_OUT["motor_torque_limit_nm"]))
        / P["motor.peak_torque_nm"],
        out(_OUT["motor_speed_radps"]) / P["motor.max_speed_radps"],
        out(_OUT["battery_power_w"]) / P["battery.max_discharge_power_w"],
        vbar * hn,
        acc**2 * hn,
        (acc - acc_prev) / hn,
        excess,
        *pol,
    )
    return ca.Function("stage", [z, p], [y], ["z", "p"], ["y"])


def _limit_samples(ph: Phase) -> np.ndarray:
    s = np.linspace(ph.start_m, ph.start_m + ph.distance_m, 200)
    return np.asarray(_const_or_call(ph.speed_limit_mps, s), dtype=float)


def _mean_limit(ph: Phase) -> float:
    return float(np.mean(_limit_samples(ph)))


def _max_limit(ph: Phase) -> float:
    return float(np.max(_limit_samples(ph)))


def _trapezoid_guess(
    n: int, distance_m: float, duration_s: float, from_rest: bool = True, to_rest: bool = True
) -> np.ndarray:
    """Trapezoidal speed guess with the right distance (accelerate, cruise, brake); the
    ramps only at the ends that are at rest."""
    x = np.linspace(0, 1, n + 1)
    up = x / 0.2 if from_rest else np.full_like(x, np.inf)
    down = (1 - x) / 0.2 if to_rest else np.full_like(x, np.inf)
    shape = np.minimum(1.0, np.minimum(up, down))
    area = np.sum(0.5 * (shape[1:] + shape[:-1])) * duration_s / n
    return shape * distance_m / max(area, 1e-9)


__all__ = ["Comfort", "Phase", "Solution", "Trip", "TripNLP"]
