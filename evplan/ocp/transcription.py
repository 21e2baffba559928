"""One transcription for every eco-driving NLP: variables, stage inputs, rows, objective,
solver options and warm starts.

Every NLP evplan solves (the full trip, :class:`evplan.ocp.problem.TripNLP`; the receding
horizon, :class:`evplan.ocp.replan.HorizonNLP`) is built with a :class:`Transcription`:

1. declare the decision variables (:meth:`Transcription.variables`) with bounds and guess;
2. say where each named stage input of every interval comes from
   (:meth:`Transcription.stage_input`): a variable, or a constant;
3. add constraint rows, each linear in the stage outputs and the variables
   (:meth:`Transcription.rows`, :meth:`Transcription.sum_row`, :meth:`Transcription.x_row`);
   the rows every NLP has in common are :func:`dynamics_rows` and :func:`vehicle_rows`;
4. set the objective (linear as well) and :meth:`Transcription.build` it into a
   :class:`BuiltNLP`, which solves it with IPOPT (cold, or warm-started primal and dual).

Adding a model state is a change of the stage (:mod:`evplan.ocp.stage`): its rows come
with :func:`dynamics_rows`. Adding a phase type or a decision is a change of the builder
that declares its variables and rows; the assembly and the solver stay as they are.
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from evplan.model.params import Vehicle
from evplan.ocp.blocks import Linear, StageBlockNLP
from evplan.ocp.stage import StageLayout, residual_output
from evplan.ocp.stageorder import Assembled, lift
from evplan.ocp.trip import Comfort


class Transcription:
    """An NLP in stage-block form, being built (see the module docstring).

    Parameters
    ----------
    layout : StageLayout
        The stage's named inputs and outputs.
    n_intervals : int
        Number of stage calls (intervals) ``N``.
    """

    def __init__(self, layout: StageLayout, n_intervals: int):
        self.layout, self.N = layout, int(n_intervals)
        self._lbx: list[np.ndarray] = []
        self._ubx: list[np.ndarray] = []
        self._x0: list[np.ndarray] = []
        self.n_x = 0
        self.index = np.full((self.N, layout.size), -1, dtype=np.int64)
        self.const = np.zeros((self.N, layout.size))
        self._ay: list[Linear] = []
        self._ax: list[Linear] = []
        self._b: list[np.ndarray] = []
        self._lbg: list[np.ndarray] = []
        self._ubg: list[np.ndarray] = []
        self.n_g = 0
        self.c_y = np.zeros((self.N, len(layout.outputs)))
        self._c_x: list[tuple[np.ndarray, np.ndarray]] = []
        self.f0 = 0.0

    # ------------------------------------------------------------- variables
    def variables(self, n: int, lo, hi, guess) -> np.ndarray:
        """Declare ``n`` variables with bounds and guess (scalars broadcast); their indices."""
        out = np.arange(self.n_x, self.n_x + n)
        for store, v in ((self._lbx, lo), (self._ubx, hi), (self._x0, guess)):
            store.append(np.broadcast_to(np.asarray(v, float), (n,)).copy())
        self.n_x += n
        return out

    def stage_input(self, name: str, index: np.ndarray, const=0.0) -> None:
        """Where stage input ``name`` of every interval comes from: variable ``index[k]``,
        or the constant ``const[k]`` where ``index[k]`` is −1."""
        col = self.layout[name]
        index = np.broadcast_to(np.asarray(index, dtype=np.int64), (self.N,))
        self.index[:, col] = index
        self.const[:, col] = np.where(
            index >= 0, 0.0, np.broadcast_to(np.asarray(const, float), (self.N,))
        )

    # ------------------------------------------------------------------ rows
    def new_rows(self, n: int, lo, hi, b=0.0) -> np.ndarray:
        """``n`` rows with bounds and constants and no terms yet (add them with
        :meth:`add_x_terms`); their indices."""
        return self._add(n, lo, hi, b)

    def add_x_terms(self, rows, x_terms: Iterable) -> None:
        """Terms ``Σ c·x[j]`` on existing ``rows`` (pairs ``(c, indices)``, one per row)."""
        self._x_terms(np.asarray(rows, dtype=np.int64), x_terms)

    def _add(self, n: int, lo, hi, b) -> np.ndarray:
        r = self.n_g + np.arange(n)
        for store, v in ((self._b, b), (self._lbg, lo), (self._ubg, hi)):
            store.append(np.broadcast_to(np.asarray(v, float), (n,)).copy())
        self.n_g += n
        return r

    def _x_terms(self, r: np.ndarray, x_terms: Iterable) -> None:
        for coef, cols in x_terms:
            cols = np.broadcast_to(np.asarray(cols, dtype=np.int64), r.shape)
            ok = cols >= 0
            self._ax.append(Linear.of(r[ok], cols[ok], coef))

    def rows(
        self,
        ks,
        output: str | None,
        lo,
        hi,
        *,
        coef: float = 1.0,
        x_terms: Iterable = (),
        b=0.0,
    ) -> np.ndarray:
        """One row per interval ``k`` of ``ks``: ``coef·y_k[output] + Σ c·x[j] + b`` within
        ``[lo, hi]``; returns the row indices. ``x_terms``: pairs ``(c, indices)`` with one
        index per row (−1: no term)."""
        ks = np.asarray(ks, dtype=np.int64)
        r = self._add(ks.size, lo, hi, b)
        if output is not None:
            self._ay.append(Linear.of(r, ks * len(self.layout.outputs) + self._out(output), coef))
        self._x_terms(r, x_terms)
        return r

    def sum_row(self, ks, output: str, lo: float, hi: float, *, b: float = 0.0) -> int:
        """One row: ``Σ_k y_k[output] + b`` over ``ks`` within ``[lo, hi]``."""
        ks = np.asarray(ks, dtype=np.int64)
        r = self._add(1, lo, hi, b)
        cols = ks * len(self.layout.outputs) + self._out(output)
        self._ay.append(Linear.of(np.full(ks.size, r[0]), cols, 1.0))
        return int(r[0])

    def x_row(self, cols, lo: float, hi: float, *, coef=1.0, b: float = 0.0) -> int:
        """One row linear in the variables only: ``Σ coef·x[cols] + b`` within ``[lo, hi]``."""
        cols = np.asarray(cols, dtype=np.int64)
        r = self._add(1, lo, hi, b)
        self._ax.append(Linear.of(np.full(cols.size, r[0]), cols, coef))
        return int(r[0])

    def _out(self, name: str) -> int:
        return self.layout.output(name)

    # ------------------------------------------------------------- objective
    def minimise(self, *, x: dict[int, float] | None = None, f0: float = 0.0) -> None:
        """Objective terms linear in the variables (``{index: coefficient}``) and a constant;
        stage-output terms go into :attr:`c_y` (``N × n_y``)."""
        for j, c in (x or {}).items():
            self._c_x.append((np.atleast_1d(j), np.atleast_1d(c)))
        self.f0 += f0

    def minimise_output(self, output: str, weight: float) -> None:
        """Add ``weight · Σ_k y_k[output]`` to the objective."""
        self.c_y[:, self._out(output)] += weight

    # ----------------------------------------------------------------- build
    def assembled(self) -> Assembled:
        """The NLP's arrays as declared."""
        c_x = np.zeros(self.n_x)
        for j, c in self._c_x:
            np.add.at(c_x, j, c)
        cat = np.concatenate
        return Assembled(
            index=self.index,
            const=self.const,
            a_y=Linear.cat(self._ay),
            a_x=Linear.cat(self._ax),
            b=cat(self._b) if self._b else np.zeros(0),
            c_y=self.c_y,
            c_x=c_x,
            f0=self.f0,
            lbx=cat(self._lbx),
            ubx=cat(self._ubx),
            x0=cat(self._x0),
            lbg=cat(self._lbg),
            ubg=cat(self._ubg),
        )

    def build(
        self,
        stage: ca.Function,
        n_p: int,
        settings: SolverSettings,
        *,
        progress=True,
        solver: str = "ipopt",
    ):
        """The assembled NLP: :class:`BuiltNLP` (IPOPT), or :class:`FatropNLP`."""
        a = self.assembled()
        if solver == "fatrop":
            return FatropNLP(a, stage, n_p, settings)
        return BuiltNLP.of(a, stage, n_p, settings, progress=progress)


def stage_blocks(a: Assembled, stage: ca.Function, n_p: int, *, full: bool = False):
    """The :class:`~evplan.ocp.blocks.StageBlockNLP` of an NLP's arrays."""
    return StageBlockNLP(
        stage, a.index, a.const, a.a_y, a.a_x, a.b, a.c_y, a.c_x, a.f0, a.n_x, n_p, full=full
    )


# ---------------------------------------------------------------- common rows
def dynamics_rows(tr: Transcription, ks) -> None:
    """The model-state recurrences: every state's residual is zero on every interval."""
    for s in tr.layout.state_names:
        tr.rows(ks, residual_output(s), 0.0, 0.0)


def vehicle_rows(
    tr: Transcription, ks, vehicle: Vehicle, comfort: Comfort, *, jerk_ks=None
) -> None:
    """The vehicle's limits on intervals ``ks``: the motor's torque curve and speed, the
    battery's power in both directions, the comfort bounds on acceleration, and on jerk
    over ``jerk_ks`` (default ``ks``)."""
    b = vehicle.battery
    tr.rows(ks, "torque_margin", -np.inf, 0.0)
    tr.rows(ks, "motor_speed", -np.inf, 1.0)
    tr.rows(ks, "battery_power", -b.max_charge_power_w / b.max_discharge_power_w, 1.0)
    tr.rows(ks, "acceleration", -comfort.max_deceleration_mps2, comfort.max_acceleration_mps2)
    jk = ks if jerk_ks is None else np.asarray(jerk_ks)
    if comfort.max_jerk_mps3 is not None and np.size(jk):
        tr.rows(jk, "jerk", -comfort.max_jerk_mps3, comfort.max_jerk_mps3)


# --------------------------------------------------------------------- solving
@dataclass(frozen=True)
class SolverSettings:
    """IPOPT's tolerances and budget for one kind of NLP.

    ``warm_mu_init`` is the barrier parameter a warm start begins with (a small value: the
    start is near the optimum); ``always_warm`` solves every call warm-started (the
    receding horizon, whose previous plan is always a good start).
    """

    tol: float
    acceptable_tol: float
    max_iter: int
    warm_mu_init: float
    always_warm: bool = False


#: The full-trip NLP: tight tolerance (optima are compared to 1e-6), a generous budget.
TRIP_SETTINGS = SolverSettings(tol=1e-9, acceptable_tol=1e-6, max_iter=3000, warm_mu_init=1e-5)
#: The receding horizon: a short budget, always warm-started from the previous plan.
HORIZON_SETTINGS = SolverSettings(
    tol=1e-7, acceptable_tol=1e-5, max_iter=200, warm_mu_init=1e-4, always_warm=True
)


def ipopt_options(
    settings: SolverSettings,
    *,
    warm: bool,
    max_iter: int | None = None,
    mu: str = "monotone",
    line_search: str = "filter",
    callback: ca.Callback | None = None,
) -> dict:
    """The IPOPT options of a solve: MUMPS with AMD ordering (about 25 % less per iteration
    here than METIS); a warm start uses the duals it is given (IPOPT ignores them unless
    told) and pushes bounds only slightly."""
    opts = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": max_iter or settings.max_iter,
        "ipopt.tol": settings.tol,
        "ipopt.acceptable_tol": settings.acceptable_tol,
        # which barrier strategy and line search, in which order: solve_with_starts
        "ipopt.mu_strategy": mu,
        # "penalty": an exact-penalty merit function instead of the filter, which can
        # accept a two-cycle of full Newton steps for ever (docs/ocp_formulation.md)
        "ipopt.line_search_method": line_search,
        "ipopt.linear_solver": "mumps",
        "ipopt.mumps_pivot_order": 0,
    }
    if callback is not None:
        opts["iteration_callback"] = callback
    if warm or settings.always_warm:
        opts.update(
            {
                "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": 1e-6,
                "ipopt.warm_start_slack_bound_push": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6,
                "ipopt.mu_init": settings.warm_mu_init,
            }
        )
    return opts


@dataclass(frozen=True)
class RawSolve:
    """What one IPOPT call returned: primal and dual point, objective, statistics."""

    x: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    objective: float
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    #: which solver gave this point (and why, when FATROP handed over to IPOPT)
    solver: str = "ipopt"


class BuiltNLP:
    """An assembled NLP (:class:`~evplan.ocp.blocks.StageBlockNLP`) with its bounds and
    guess, and the IPOPT solvers for it (built once per setting).

    Attributes
    ----------
    lbx, ubx, x0, lbg, ubg : numpy.ndarray
        Variable bounds, the guess, constraint bounds (change them per solve by passing
        copies to :meth:`run`).
    """

    def __init__(self, blocks, lbx, ubx, x0, lbg, ubg, settings: SolverSettings, *, progress):
        self.blocks, self.settings = blocks, settings
        self.assembled: Assembled | None = None  # the arrays it was built from (see of)
        self.stage: ca.Function | None = None
        self.lbx, self.ubx, self.x0, self.lbg, self.ubg = lbx, ubx, x0, lbg, ubg
        self._solvers: dict = {}
        self._progress: Callable[[str], None] | None = None
        self._callback = _IterationCallback(self, blocks.n_x, blocks.n_g) if progress else None

    @classmethod
    def of(cls, a: Assembled, stage: ca.Function, n_p: int, settings, *, progress=True):
        """The NLP of the arrays ``a`` with the stage Function ``stage``."""
        built = cls(
            stage_blocks(a, stage, n_p),
            a.lbx,
            a.ubx,
            a.x0,
            a.lbg,
            a.ubg,
            settings,
            progress=progress,
        )
        built.assembled, built.stage = a, stage
        return built

    def solver(
        self,
        *,
        warm: bool,
        max_iter: int | None = None,
        mu: str = "monotone",
        line_search: str = "filter",
    ):
        """IPOPT for a cold or a warm start, built once per setting."""
        key = (warm, max_iter, mu, line_search)
        if key not in self._solvers:
            opts = ipopt_options(
                self.settings,
                warm=warm,
                max_iter=max_iter,
                mu=mu,
                line_search=line_search,
                callback=self._callback,
            )
            self._solvers[key] = self.blocks.solver("eco", opts)
        return self._solvers[key]

    def run(
        self,
        p: np.ndarray,
        *,
        x0: np.ndarray | None = None,
        lbx: np.ndarray | None = None,
        ubx: np.ndarray | None = None,
        lbg: np.ndarray | None = None,
        ubg: np.ndarray | None = None,
        duals: tuple[np.ndarray, np.ndarray] | None = None,
        max_iter: int | None = None,
        mu: str = "monotone",
        line_search: str = "filter",
        progress: Callable[[str], None] | None = None,
    ) -> RawSolve:
        """Solve once from ``x0`` (default the guess), warm-started with ``duals =
        (lam_g, lam_x)`` when given. Ctrl-C stops IPOPT at its next iteration and raises
        ``KeyboardInterrupt``."""
        args = {
            "x0": self.x0 if x0 is None else x0,
            "lbx": self.lbx if lbx is None else lbx,
            "ubx": self.ubx if ubx is None else ubx,
            "lbg": self.lbg if lbg is None else lbg,
            "ubg": self.ubg if ubg is None else ubg,
            "p": p,
        }
        if duals is not None:
            args.update(lam_g0=duals[0], lam_x0=duals[1])
        warm = duals is not None or self.settings.always_warm
        solver = self.solver(warm=warm, max_iter=max_iter, mu=mu, line_search=line_search)
        self._progress = progress
        t0 = time.perf_counter()
        if self._callback is not None:
            self._callback.reset()
        with interruptible(self._callback):
            sol = solver(**args)
        dt = time.perf_counter() - t0
        self._progress = None
        st = solver.stats()
        return RawSolve(
            x=np.asarray(sol["x"]).ravel(),
            lam_g=np.asarray(sol["lam_g"]).ravel(),
            lam_x=np.asarray(sol["lam_x"]).ravel(),
            objective=float(sol["f"]),
            success=bool(st.get("success", False)),
            status=str(st.get("return_status", "unknown")),
            iterations=int(st.get("iter_count", 0)),
            solve_time_s=dt,
        )


#: Intervals per FATROP stage: at most this many stages (CasADi's FATROP interface takes
#: a time quadratic in the number of stages to set up: 0.7 s at 1200 stages here).
FATROP_MAX_STAGES = 200
#: FATROP's iteration cap: beyond it IPOPT takes over (with the caller's budget).
FATROP_MAX_ITER = 80
#: A receding-horizon FATROP that needed more iterations than this (or stopped) is
#: replaced by a fresh one before the next solve. CasADi's FATROP keeps its solver's state
#: from call to call: on three_lights' closed loop a reused solver and a fresh one give the
#: same iterates for 270 replans, then the reused one needs 25 iterations where a fresh
#: one needs 16, ends 2e-4 (relative) elsewhere, and no longer keeps its iteration cap
#: (1001 iterations on flat_town). A fresh solver costs 3.7 ms to build; after every
#: solve over 20 iterations the replans take 2.8 instead of 5.3 ms median on
#: hilly_commute and 3.3 instead of 5.3 on flat_town (median iterations 16 -> 8, 18 -> 10),
#: build included; after every solve over 12, more in total (docs/ocp_formulation.md).
FATROP_FRESH_AFTER_ITER = 20


class FatropNLP:
    """The NLP of a :class:`Transcription` in stage order (:func:`evplan.ocp.stageorder.lift`),
    solved by FATROP; where FATROP does not converge, IPOPT solves the original NLP from
    the same start and says why (:attr:`RawSolve.solver`).

    The interface is :class:`BuiltNLP`'s: points, bounds and multipliers are those of
    the original NLP; the map to the stage-ordered one stays inside.
    """

    def __init__(
        self,
        a: Assembled,
        stage: ca.Function,
        n_p: int,
        settings: SolverSettings,
        *,
        group: int | None = None,
    ):
        t0 = time.perf_counter()
        n_calls = a.index.shape[0]
        # intervals per stage (default: at most FATROP_MAX_STAGES stages)
        self.group = group or max(1, -(-n_calls // FATROP_MAX_STAGES))
        self.lifted = lift(a, stage.size1_out(0), self.group)
        self.blocks = stage_blocks(self.lifted.nlp, stage, n_p, full=True)
        self.blocks.n_intervals = n_calls
        self.assembled, self.stage, self.n_p, self.settings = a, stage, n_p, settings
        self.lbx, self.ubx, self.x0, self.lbg, self.ubg = a.lbx, a.ubx, a.x0, a.lbg, a.ubg
        self._solver: ca.Function | None = None
        self._ipopt: BuiltNLP | None = None
        self._failed: dict[bytes, str] = {}
        self.build_time_s = time.perf_counter() - t0

    def solver(self, **_) -> ca.Function:
        """FATROP for this NLP, built once (its options are fixed when it is built; the
        keywords of :meth:`BuiltNLP.solver` do not apply)."""
        if self._solver is None:
            L, lf = self.lifted, self.lifted.nlp
            s = self.settings
            fatrop = {"print_level": 0, "tol": s.tol, "max_iter": min(s.max_iter, FATROP_MAX_ITER)}
            # a small initial barrier only where the start is always the previous optimum
            # shifted (the horizon): FATROP takes no multipliers, and from a trip's
            # neighbour without them a small barrier stalls (three_lights' window search)
            if s.always_warm:
                fatrop["mu_init"] = s.warm_mu_init
            opts = {
                "structure_detection": "manual",
                "N": len(L.nx) - 1,
                "nx": L.nx,
                "nu": L.nu,
                "ng": L.ng,
                "equality": [bool(e) for e in lf.lbg == lf.ubg],
                "fatrop": fatrop,
                "print_time": False,
                "error_on_fail": False,
            }
            self._solver = self.blocks.solver("eco_fatrop", opts, "fatrop")
        return self._solver

    def ipopt(self) -> BuiltNLP:
        """IPOPT on the original NLP (built when first needed)."""
        if self._ipopt is None:
            self._ipopt = BuiltNLP.of(self.assembled, self.stage, self.n_p, self.settings)
        return self._ipopt

    def run(self, p: np.ndarray, **kw) -> RawSolve:
        """Solve once (arguments of :meth:`BuiltNLP.run`): FATROP from ``x0``, then IPOPT
        with the given settings if FATROP does not converge (or did not before from the
        same start and bounds)."""
        args = {k: kw.get(k) for k in ("x0", "lbx", "ubx", "lbg", "ubg")}
        for k, v in args.items():
            if v is None:
                args[k] = getattr(self, k)
        key = b"".join(np.ascontiguousarray(args[k], float).tobytes() for k in args)
        why = self._failed.get(key)
        if kw.get("duals") is not None and not self.settings.always_warm:
            # CasADi's FATROP takes no multipliers: from a neighbour's optimum (a Pareto
            # point, a window sequence) it needs 11-80 iterations where IPOPT, given the
            # neighbour's multipliers too, needs a few (measured on UDDS and three_lights)
            why, raw = WARM_REASON, None
        elif why is None:
            raw = self._fatrop(p, **args)
            if raw.success:
                return raw
            why = self._failed[key] = (
                f"FATROP stopped after {raw.iterations} iterations ({raw.status})"
            )
        else:
            raw = None
            why = f"{why}, before, from this start"
        out = self.ipopt().run(p, **{**kw, **args})  # this NLP's guess and bounds
        spent = (raw.iterations, raw.solve_time_s) if raw is not None else (0, 0.0)
        return dataclasses.replace(
            out,
            iterations=out.iterations + spent[0],
            solve_time_s=out.solve_time_s + spent[1],
            solver=f"ipopt ({why})",
        )

    def _fatrop(self, p, *, x0, lbx, ubx, lbg, ubg) -> RawSolve:
        L, lf = self.lifted, self.lifted.nlp
        t0 = time.perf_counter()
        solver = self.solver()
        # the lifted start: the copies, then the running sums from the stage outputs
        xl = L.x_to_lifted(x0, np.zeros(L.n_calls * L.n_y))
        y = np.asarray(self.blocks.outputs_y(xl, p))
        xl = L.x_to_lifted(x0, y.T.reshape(-1))
        lbx_l, ubx_l = lf.lbx.copy(), lf.ubx.copy()
        lbx_l[L.home], ubx_l[L.home] = lbx, ubx
        lbg_l, ubg_l = lf.lbg.copy(), lf.ubg.copy()
        lbg_l[L.row_of], ubg_l[L.row_of] = lbg, ubg
        try:
            with interruptible(None):
                sol = solver(x0=xl, lbx=lbx_l, ubx=ubx_l, lbg=lbg_l, ubg=ubg_l, p=p)
        except RuntimeError as exc:  # FATROP raised (e.g. a singular step)
            self._solver = None  # not reused after that (see FATROP_FRESH_AFTER_ITER)
            if "KeyboardInterrupt" in str(exc):
                raise KeyboardInterrupt from None
            return RawSolve(
                x=np.asarray(x0, float),
                lam_g=np.zeros(self.lbg.size),
                lam_x=np.zeros(self.lbx.size),
                objective=np.nan,
                success=False,
                status=f"raised {' '.join(str(exc).split())[-120:]}",
                iterations=0,
                solve_time_s=time.perf_counter() - t0,
                solver="fatrop",
            )
        dt = time.perf_counter() - t0
        st = solver.stats()
        x = np.asarray(sol["x"]).ravel()
        lam_g, lam_x = L.lam_from_lifted(
            np.asarray(sol["lam_g"]).ravel(), np.asarray(sol["lam_x"]).ravel()
        )
        ok = converged = bool(st.get("success", False))
        iterations = int(st.get("iter_count", 0))
        if not converged or (self.settings.always_warm and iterations > FATROP_FRESH_AFTER_ITER):
            self._solver = None  # the next solve starts from a fresh FATROP (see there)
        if not ok:  # FATROP's stop short of its own tolerance, judged as IPOPT's acceptable
            ok = self._acceptable(x, p, lbx_l, ubx_l, lbg_l, ubg_l, sol)
        status = "Solve_Succeeded" if converged else f"return flag {st.get('return_status')}"
        if ok and not converged:
            status = "Solved_To_Acceptable_Level"
        return RawSolve(
            x=L.x_from_lifted(x),
            lam_g=lam_g,
            lam_x=lam_x,
            objective=float(sol["f"]),
            success=ok,
            status=status,
            iterations=iterations,
            solve_time_s=dt,
            solver="fatrop",
        )

    def _acceptable(self, x, p, lbx, ubx, lbg, ubg, sol) -> bool:
        """The point FATROP stopped at is an optimum to IPOPT's acceptable tolerance:
        bounds and rows held to :data:`FATROP_FEASIBILITY_TOL` (relative), and the gradient of the
        Lagrangian (with FATROP's multipliers) below ``acceptable_tol`` relative to the
        multipliers' size, as IPOPT scales it."""
        b = self.blocks
        g, jac = b.jac_g(x, p)
        g = np.asarray(g).ravel()

        def excess(v, lo, hi):  # beyond a bound, relative to its size (as IPOPT relaxes)
            with np.errstate(invalid="ignore"):
                out = np.maximum(lo - v, 0.0) / np.maximum(1.0, np.abs(lo))
                out = np.maximum(out, np.maximum(v - hi, 0.0) / np.maximum(1.0, np.abs(hi)))
            return float(np.max(np.nan_to_num(out, nan=np.inf), initial=0.0))

        viol = max(excess(x, lbx, ubx), excess(g, lbg, ubg))
        if not np.isfinite(viol) or viol > FATROP_FEASIBILITY_TOL:
            return False
        lam_g = np.asarray(sol["lam_g"]).ravel()
        lam_x = np.asarray(sol["lam_x"]).ravel()
        grad = np.asarray(b.grad_f(x, p)[1]).ravel()
        r = grad + np.asarray(ca.mtimes(jac.T, lam_g)).ravel() + lam_x
        # IPOPT's scaling of the dual infeasibility: by the multipliers' mean size over 100
        s_max = 100.0
        n = lam_g.size + lam_x.size
        s_d = max(s_max, (np.abs(lam_g).sum() + np.abs(lam_x).sum()) / max(n, 1)) / s_max
        return bool(np.max(np.abs(r), initial=0.0) / s_d <= self.settings.acceptable_tol)


#: Why a warm start with multipliers goes to IPOPT.
WARM_REASON = "a warm start with multipliers, which FATROP does not take"

#: Largest bound or row violation (relative to the bound, at least 1) of a FATROP point
#: accepted short of its tolerance: IPOPT's own bound relaxation.
FATROP_FEASIBILITY_TOL = 1e-8


class _IterationCallback(ca.Callback):
    """Reports IPOPT's progress (iteration, objective) about once a second; stops IPOPT
    when interrupted."""

    def __init__(self, nlp: BuiltNLP, n_x: int, n_g: int):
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
def interruptible(callback: _IterationCallback | None = None):
    """Ctrl-C (or SIGTERM) inside the block is held until the block ends, then the signal's
    own handler runs (``KeyboardInterrupt`` for Ctrl-C, the CLI's for SIGTERM). CasADi
    never sees the signal: raised inside one of its calls, it is printed and dropped (a
    solve fails and the caller goes on; a closed loop once drove 11 minutes past SIGTERM).

    During an IPOPT solve, ``callback`` stops IPOPT at its next iteration; without one, a
    solve runs to its end (a horizon's few milliseconds). Yields the list of signals
    caught so far, so that a long loop can stop between its steps (``if caught: raise
    KeyboardInterrupt``). Nested blocks pass a signal on to the enclosing one.
    """
    if threading.current_thread() is not threading.main_thread():
        yield []
        return
    caught: list[int] = []

    def stop(signum, _frame):
        if callback is not None:
            callback.interrupted = True
        caught.append(signum)

    previous = {  # a signal the process ignores (e.g. SIGINT in a background job) stays so
        sig: signal.signal(sig, stop)
        for sig in (signal.SIGINT, signal.SIGTERM)
        if signal.getsignal(sig) is not signal.SIG_IGN
    }
    try:
        yield caught
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if caught:
            handler = previous[caught[0]]
            if callable(handler):
                handler(caught[0], None)  # raises (Ctrl-C, the CLI's SIGTERM) or records
            raise KeyboardInterrupt


__all__ = [
    "HORIZON_SETTINGS",
    "TRIP_SETTINGS",
    "BuiltNLP",
    "FatropNLP",
    "RawSolve",
    "SolverSettings",
    "Transcription",
    "dynamics_rows",
    "interruptible",
    "ipopt_options",
    "vehicle_rows",
]
