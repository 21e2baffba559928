"""Estimate vehicle parameters from reported figures, on the same symbolic model.

The figures a paper reports (peak battery power, peak regeneration, final SOC, extreme
currents per cycle) are maxima, minima and end values of the simulated signals. The
calibration is a maximum-a-posteriori fit solved with IPOPT through CasADi:

``min_x  Σ_j (r_j(x) / σ)²  +  Σ_i x_i²``

* ``x_i = (p_i − prior_i) / s_i`` is the scaled deviation of estimated parameter ``i``
  from the reference vehicle (the prior), with ``s_i`` half its plausible range; the
  box bounds of the NLP are the plausible range itself;
* ``r_j = (m_j(p) − target_j) / |target_j|`` is the relative miss of figure ``j``
  (for ``soc_drop`` relative to the drop), ``σ`` the accepted relative error (5 %);
* ``m_j(p)`` is computed by the *same* chunked power-flow and SOC-recurrence Functions as
  :func:`evplan.simulate`, called on CasADi symbols, so IPOPT gets exact derivatives.

**Max and min.** A peak is the value at the sample where it occurs. We use an
active-set iteration: simulate, take the arg-max/arg-min sample of each peak figure,
fit with those samples fixed (a smooth problem), re-simulate, and repeat until the
samples no longer change. At the fixed point the fitted peaks are the true peaks of the
simulation (checked after the solve), with no smoothing error.

**Identifiability.** At the optimum, ``J = ∂r/∂x`` gives the Fisher information
``F = JᵀJ/σ²`` and, with the unit prior, the posterior covariance ``(F + I)⁻¹``. Each
parameter's *data share* ``1 − var_post/var_prior`` says how much the targets (rather
than the prior) determine it; the singular values of ``J/σ`` show the directions the
targets cannot see. An over-parameterised fit shows up as data shares near 0 and
singular values near 0.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.errors import EvplanError, InputError
from evplan.io import packaged_files, parse_toml, read_text_file, resolve
from evplan.model.params import PARAMETER_NAMES, SI_CONVERSIONS, Vehicle
from evplan.model.simulate import cycle_evaluator, simulate
from evplan.validate import number

#: Figures a target can name (keys of ``SimulationResult.summary``).
TARGET_METRICS = (
    "max_battery_power_w",
    "min_battery_power_w",
    "soc_drop",
    "max_battery_current_a",
    "min_battery_current_a",
)

#: Plausible ranges for a compact BEV, used as NLP bounds and to scale the prior.
#: Reasons: body and battery figures of compact BEVs sold 2010-2020 (Mitsubishi i-MiEV,
#: Nissan Leaf, Renault Zoe, VW e-Golf, BMW i3): test mass 1.1-1.8 t, C_d 0.28-0.36,
#: C_rr 0.006-0.013 on low-rolling-resistance tyres, packs of 80-110 cells in series
#: (NMC/LMO, 300-400 V) of 20-100 Ah, cell DC resistance 0.5-6 mΩ (large pouch cells to
#: older LMO cells), single-speed efficiency 0.90-0.98, auxiliaries 100 W (electronics
#: only) to 1.5 kW (heating/cooling), motor losses 0.5-2 times the reference map.
PLAUSIBLE_RANGES: dict[str, tuple[float, float]] = {
    "body.mass_kg": (1000.0, 1900.0),
    "body.drag_coefficient": (0.26, 0.38),
    "body.frontal_area_m2": (1.9, 2.6),
    "body.rolling_resistance_coefficient": (0.006, 0.013),
    "driveline.transmission_efficiency": (0.90, 0.98),
    "motor.loss_scale": (0.5, 2.0),
    "battery.cells_in_series": (80.0, 110.0),
    "battery.cells_in_parallel": (1.0, 4.0),
    "battery.cell_capacity_ah": (20.0, 100.0),
    "battery.cell_resistance_ohm": (0.0005, 0.006),
    "auxiliaries.power_w": (100.0, 1500.0),
}

#: Parameters estimated by default.
DEFAULT_PARAMETERS = (
    "body.mass_kg",
    "body.drag_coefficient",
    "body.rolling_resistance_coefficient",
    "battery.cells_in_series",
    "battery.cell_capacity_ah",
    "battery.cell_resistance_ohm",
    "auxiliaries.power_w",
)

#: Calibration objectives (see :func:`calibrate`).
OBJECTIVES = ("least-squares", "minimax")
#: Weight of the prior in the minimax objective (a tie-break among equal worst misses).
MINIMAX_PRIOR_WEIGHT = 1e-4

#: Accepted relative miss of a figure (σ in the objective), also the ±5 % goal.
SIGMA = 0.05


def deviation_percent(value: float, reference: float) -> float:
    """How far ``value`` is from ``reference``, in percent of its magnitude, compared as
    magnitudes: ``(|value| − |reference|)/|reference|``. Positive: a larger figure (a
    higher peak, a deeper regenerative peak, a larger SOC drop); the one convention of
    every comparison evplan prints."""
    return 100.0 * (abs(value) - abs(reference)) / abs(reference)


@dataclass(frozen=True)
class Target:
    """One reported figure: ``metric`` of the simulation of ``cycle`` should be ``value``."""

    cycle: str
    metric: str
    value: float
    label: str = ""
    approximate: bool = False


def available_target_sets() -> list[str]:
    """Names of the packaged target sets."""
    return list(_packaged_targets())


def _packaged_targets() -> dict[str, Path]:
    return packaged_files("evplan.calibration", "data/targets", ".toml")


def load_targets(name_or_path: str | Path = "urazel_keskin") -> tuple[list[Target], dict]:
    """Read targets from a packaged name (``"urazel_keskin"``) or a TOML file.

    Names and paths follow :func:`evplan.io.is_path`. Returns the targets and the
    file's ``[meta]`` table (citation).
    """
    path, src = resolve(
        name_or_path, kind="target set", suffix=".toml", packaged=_packaged_targets()
    )
    text = read_text_file(path)
    data = parse_toml(text, src)
    out = []
    entries = data.get("target", [])
    if not isinstance(entries, list) or not all(isinstance(t, dict) for t in entries):
        raise InputError("[[target]] must be an array of tables ([[target]] headers)", source=src)
    for i, t in enumerate(entries):
        unknown = set(t) - {f.name for f in dataclasses.fields(Target)}
        if unknown:
            raise InputError(f"target {i + 1}: unknown keys {sorted(unknown)}", source=src)
        for key in ("cycle", "metric", "value"):
            if key not in t:
                raise InputError(f"target {i + 1}: missing {key}", source=src)
        if not isinstance(t["cycle"], str) or not t["cycle"]:
            raise InputError(
                f"target {i + 1}: cycle must be a name, got {t['cycle']!r}", source=src
            )
        value = number(t["value"], f"target {i + 1}: value", source=src)
        if value == 0:
            raise InputError(
                f"target {i + 1}: value must not be zero (deviations are relative)", source=src
            )
        if not isinstance(t.get("label", ""), str) or not isinstance(
            t.get("approximate", False), bool
        ):
            raise InputError(f"target {i + 1}: label is text, approximate true/false", source=src)
        if t.get("metric") not in TARGET_METRICS:
            raise InputError(
                f"target {i + 1}: metric {t.get('metric')!r} is not one of "
                + ", ".join(TARGET_METRICS),
                source=src,
            )
        out.append(Target(**t))
    if not out:
        raise InputError("no [[target]] entries", source=src)
    return out, data.get("meta", {})


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Outcome of :func:`calibrate`.

    Attributes
    ----------
    vehicle : Vehicle
        The calibrated vehicle.
    parameters : pandas.DataFrame
        Per estimated parameter: ``prior``, ``estimate``, ``lower``, ``upper``,
        ``at_bound``, ``data_share`` (0 = set by the prior, 1 = set by the targets) and
        ``posterior_std``.
    residuals : pandas.DataFrame
        Per target: ``cycle``, ``metric``, ``target``, ``fitted``, ``deviation_percent``
        (for ``soc_drop``: percent of the drop).
    singular_values : numpy.ndarray
        Of ``J/σ`` at the optimum, largest first.
    success, status, iterations, solve_time_s
        Solver outcome.
    """

    vehicle: Vehicle
    parameters: pd.DataFrame
    residuals: pd.DataFrame
    singular_values: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    objective: str = "least-squares"

    def report(self) -> str:
        """A plain-text summary (fit per target, parameters, identifiability)."""
        lines = [
            f"calibration: {self.status} ({self.iterations} IPOPT iterations, "
            f"{self.solve_time_s:.2f} s)",
            "",
            "fit per target:",
        ]
        for r in self.residuals.itertuples():
            lines.append(
                f"  {r.cycle:<22} {r.metric:<24} target {r.target:>11.4g}  "
                f"fitted {r.fitted:>11.4g}  {r.deviation_percent:+6.2f} %"
            )
        lines += ["", "parameters (data share: 1 = set by the targets, 0 = by the prior):"]
        for r in self.parameters.itertuples():
            flag = "  AT BOUND" if r.at_bound else ""
            lines.append(
                f"  {r.Index:<38} prior {r.prior:>10.5g}  estimate {r.estimate:>10.5g}"
                f"  [{r.lower:g}, {r.upper:g}]  data share {r.data_share:.2f}{flag}"
            )
        sv = ", ".join(f"{s:.3g}" for s in self.singular_values)
        lines += ["", f"singular values of J/σ: {sv}"]
        return "\n".join(lines)


def _to_si(name: str, value):
    return SI_CONVERSIONS[name][1](value) if name in SI_CONVERSIONS else value


#: Parameters that are counts: estimated as continuous, then rounded and the rest re-fitted.
INTEGER_PARAMETERS = ("battery.cells_in_series", "battery.cells_in_parallel")


def calibrate(
    reference: Vehicle,
    targets: list[Target],
    cycles: dict[str, DriveCycle],
    *,
    parameters: tuple[str, ...] = DEFAULT_PARAMETERS,
    bounds: dict[str, tuple[float, float]] | None = None,
    sigma: float = SIGMA,
    objective: str = "least-squares",
    max_rounds: int = 8,
    progress: Callable[[str], None] | None = None,
) -> CalibrationResult:
    """Fit ``parameters`` of ``reference`` so that simulations match ``targets``.

    Parameters
    ----------
    reference : Vehicle
        Prior vehicle: the starting point, and the values the prior pulls towards.
    targets : list of Target
        Figures to match; each names a key of ``cycles``.
    cycles : dict of str to DriveCycle
        The cycles the targets refer to.
    parameters : tuple of str
        Dotted names of the parameters to estimate (see :data:`PLAUSIBLE_RANGES`).
        Counts (:data:`INTEGER_PARAMETERS`) are fitted as continuous, rounded, and the
        other parameters fitted again with the counts fixed.
    bounds : dict, optional
        Plausible ``(lower, upper)`` per parameter; defaults to :data:`PLAUSIBLE_RANGES`.
    sigma : float
        Accepted relative miss of a figure [-].
    objective : {"least-squares", "minimax"}
        Least squares with the prior (the MAP fit of the module docstring), or the
        largest relative miss of any figure, with the prior as a small tie-break
        (:data:`MINIMAX_PRIOR_WEIGHT`).
    max_rounds : int
        Active-set rounds (see module docstring).
    progress : callable, optional
        Called with a short message after each round.

    Returns
    -------
    CalibrationResult
    """
    bounds = {**PLAUSIBLE_RANGES, **(bounds or {})}
    if not parameters:
        raise InputError("give at least one parameter to estimate", source="parameters")
    if len(set(parameters)) != len(parameters):
        raise InputError("a parameter is named twice", source="parameters")
    if not targets:
        raise InputError("no target figure is on the cycles given", source="targets")
    for name in parameters:
        reference.get(name)  # validates the name (suggests the closest)
        if name not in bounds:
            raise InputError(f"no plausible range for {name!r}; pass bounds={{{name!r}: (lo, hi)}}")
        lo, hi = bounds[name]
        if not lo < hi:
            raise InputError(f"bounds for {name!r} must satisfy lower < upper, got {lo}, {hi}")
    for t in targets:
        if t.cycle not in cycles:
            raise InputError(
                f"target {t.label or t.metric!r} refers to cycle {t.cycle!r}, "
                f"which is not given (have: {', '.join(cycles)})"
            )
    t0 = time.perf_counter()
    if objective not in OBJECTIVES:
        raise InputError(
            f"must be one of {', '.join(OBJECTIVES)}, got {objective!r}", source="objective"
        )
    fit = _Fit(reference, targets, cycles, tuple(parameters), bounds, sigma, objective)
    x, status, success, iters = fit.solve(np.zeros(len(parameters)), max_rounds, progress)
    table = fit.table(x)
    counts = [n for n in parameters if n in INTEGER_PARAMETERS]
    if counts:
        rounded = {n: float(np.round(table.loc[n, "estimate"])) for n in counts}
        rest = tuple(n for n in parameters if n not in rounded)
        if progress:
            progress(
                "rounded "
                + ", ".join(f"{k} = {v:g}" for k, v in rounded.items())
                + "; fitting the others again"
            )
        if rest:
            fit2 = _Fit(
                reference.replace(**rounded), targets, cycles, rest, bounds, sigma, objective
            )
            x0 = np.array([x[parameters.index(n)] for n in rest])
            x2, status, success, it2 = fit2.solve(x0, max_rounds, progress)
            iters += it2
            t2 = fit2.table(x2)
            for n, v in rounded.items():
                row = table.loc[n].copy()
                row["estimate"] = v
                row["at_bound"] = bool(v <= row["lower"] or v >= row["upper"])
                t2.loc[n] = row
            table = t2.loc[list(parameters)]
            fit, x = fit2, x2
    fitted = fit.vehicle_at(x)
    fitted = dataclasses.replace(fitted, name=reference.name, meta=dict(reference.meta))
    rv, J = fit.residuals_and_jacobian(x)
    sv = np.linalg.svd(J / sigma, compute_uv=False) if J.size else np.zeros(0)
    rows = []
    for t in targets:  # checked with a plain simulation, not the symbolic expression
        s = simulate(fitted, cycles[t.cycle]).summary
        rows.append(
            {
                "cycle": t.cycle,
                "metric": t.metric,
                "label": t.label,
                "target": t.value,
                "fitted": s[t.metric],
                "deviation_percent": deviation_percent(s[t.metric], t.value),
            }
        )
    rtab = pd.DataFrame(rows)
    signs = np.sign([t.value for t in targets])  # the residual is signed: (fitted − target)/|t|
    if not np.allclose(signs * rtab["deviation_percent"].to_numpy() / 100, rv, atol=1e-6):
        raise EvplanError("internal check failed: symbolic and simulated figures disagree")
    return CalibrationResult(
        vehicle=fitted,
        parameters=table,
        residuals=rtab,
        singular_values=sv,
        success=success,
        status=status,
        iterations=iters,
        solve_time_s=time.perf_counter() - t0,
        objective=objective,
    )


class _Fit:
    """The NLP of one calibration: symbolic figures of the estimated parameters."""

    def __init__(self, reference, targets, cycles, parameters, bounds, sigma, objective):
        self.objective = objective
        self.reference, self.targets, self.cycles = reference, targets, cycles
        self.parameters, self.sigma = parameters, sigma
        self.used = sorted({t.cycle for t in targets})
        self.prior = np.array([reference.get(n) for n in parameters], dtype=float)
        self.lo = np.array([bounds[n][0] for n in parameters])
        self.hi = np.array([bounds[n][1] for n in parameters])
        self.center = np.clip(self.prior, self.lo, self.hi)
        self.scale = 0.5 * (self.hi - self.lo)
        ev = cycle_evaluator(reference, ("battery_power_w", "battery_current_a"), compile=False)
        self.soc0 = reference.battery.initial_soc
        self.x = ca.MX.sym("x", len(parameters))
        p_sym = ca.MX(reference.parameter_vector())
        for j, name in enumerate(parameters):
            p_sym[PARAMETER_NAMES.index(name)] = _to_si(
                name, self.center[j] + self.scale[j] * self.x[j]
            )
        self.signals = {}
        for name in self.used:
            n, nc, U = ev.inputs(cycles[name])
            _, soc, Y = ev.function(nc)(ev.initial_state(self.soc0), U, p_sym)
            pb, cur = Y[0, :], Y[1, :]
            self.signals[name] = (n, pb, soc, cur)
        self.peaks = None

    def vehicle_at(self, x) -> Vehicle:
        values = np.clip(self.center + self.scale * np.asarray(x, float), self.lo, self.hi)
        return self.reference.replace(**dict(zip(self.parameters, map(float, values), strict=True)))

    def peak_indices(self, x) -> dict:
        veh = self.vehicle_at(x)
        out = {}
        for name in self.used:
            ts = simulate(veh, self.cycles[name]).timeseries.iloc[1:]
            pb, cur = ts["battery_power_w"].to_numpy(), ts["battery_current_a"].to_numpy()
            out[name] = {
                "max_battery_power_w": int(pb.argmax()),
                "min_battery_power_w": int(pb.argmin()),
                "max_battery_current_a": int(cur.argmax()),
                "min_battery_current_a": int(cur.argmin()),
            }
        return out

    def residual_expr(self):
        r = []
        for t in self.targets:
            n, pb, soc, cur = self.signals[t.cycle]
            if t.metric == "soc_drop":
                m = self.soc0 - soc[n - 1]
            elif t.metric.endswith("power_w"):
                m = pb[self.peaks[t.cycle][t.metric]]
            else:
                m = cur[self.peaks[t.cycle][t.metric]]
            r.append((m - t.value) / abs(t.value))
        return ca.vertcat(*r)

    def solve(self, x0, max_rounds, progress):
        xk = np.asarray(x0, float)
        self.peaks = self.peak_indices(xk)
        iters, status, success = 0, "not run", False
        for rnd in range(max_rounds):
            r = self.residual_expr()
            lbx, ubx = (self.lo - self.center) / self.scale, (self.hi - self.center) / self.scale
            opts = {
                "ipopt.print_level": 0,
                "print_time": False,
                "ipopt.sb": "yes",
                "ipopt.tol": 1e-10,
                "ipopt.max_iter": 300,
                "ipopt.bound_relax_factor": 0.0,
            }
            if self.objective == "minimax":  # the largest |relative miss|, prior as tie-break
                t = ca.MX.sym("t")
                z = ca.vertcat(self.x, t)
                nlp = {
                    "x": z,
                    "f": t + MINIMAX_PRIOR_WEIGHT * ca.sumsqr(self.x),
                    "g": ca.vertcat(t - r, t + r),
                }
                solver = ca.nlpsol("calibration", "ipopt", nlp, opts)
                t0 = float(np.max(np.abs(np.asarray(ca.Function("r0", [self.x], [r])(xk)))))
                sol = solver(
                    x0=np.r_[xk, t0],
                    lbx=np.r_[lbx, 0.0],
                    ubx=np.r_[ubx, np.inf],
                    lbg=0.0,
                    ubg=np.inf,
                )
                x_new = np.asarray(sol["x"]).ravel()[:-1]
            else:
                nlp = {"x": self.x, "f": ca.sumsqr(r / self.sigma) + ca.sumsqr(self.x)}
                solver = ca.nlpsol("calibration", "ipopt", nlp, opts)
                sol = solver(x0=xk, lbx=lbx, ubx=ubx)
                x_new = np.asarray(sol["x"]).ravel()
            st = solver.stats()
            iters += int(st.get("iter_count", 0))
            status = str(st.get("return_status", "unknown"))
            xk = x_new
            new = self.peak_indices(xk)
            if progress:
                progress(f"calibration round {rnd + 1}: {status}, objective {float(sol['f']):.4g}")
            stable = new == self.peaks
            self.peaks = new
            success = bool(st.get("success", False)) and stable
            if stable:
                break
        return xk, status, success, iters

    def residuals_and_jacobian(self, x):
        r = self.residual_expr()
        f = ca.Function("r", [self.x], [r, ca.jacobian(r, self.x)])
        rv, J = (np.asarray(m) for m in f(x))
        return rv.ravel(), J

    def table(self, x) -> pd.DataFrame:
        _, J = self.residuals_and_jacobian(x)
        Js = J / self.sigma
        post = np.linalg.inv(Js.T @ Js + np.eye(len(self.parameters)))
        est = np.clip(self.center + self.scale * np.asarray(x), self.lo, self.hi)
        tol = 1e-6 * self.scale
        return pd.DataFrame(
            {
                "prior": self.prior,
                "estimate": est,
                "lower": self.lo,
                "upper": self.hi,
                "at_bound": (np.abs(est - self.lo) < tol) | (np.abs(est - self.hi) < tol),
                "data_share": 1.0 - np.diag(post),
                "posterior_std": self.scale * np.sqrt(np.diag(post)),
            },
            index=pd.Index(self.parameters, name="parameter"),
        )


def constant_ocv(vehicle: Vehicle) -> Vehicle:
    """``vehicle`` with the open-circuit voltage held constant at its mean over SOC 0–1
    (the R-int battery of Urazel & Keskin, whose Voc does not depend on SOC)."""
    b = vehicle.battery
    mean = round(b.mean_cell_ocv_v, 6)
    flat = vehicle.replace(**{"battery.cell_ocv_v": tuple([mean] * len(b.cell_ocv_v))})
    meta = dict(vehicle.meta)
    meta["sources"] = {
        **meta.get("sources", {}),
        "battery.cell_ocv_v": f"held constant at {mean:g} V, the mean of {vehicle.name}'s "
        "curve over SOC 0-1 (the paper's R-int battery has a constant Voc)",
    }
    return dataclasses.replace(flat, meta=meta)


def implied_battery_model(targets: list[Target]) -> pd.DataFrame:
    """What an R-int battery would need for the reported peak powers and currents.

    For each cycle with all four peak figures, the terminal voltage at the peaks is
    ``V = P/I`` (the power and current peaks coincide in time); a discharge/charge pair
    then fixes ``Voc`` and ``R`` through ``V = Voc - I R``. Comparing cycles shows whether
    one battery can produce all the reported figures.

    Returns
    -------
    pandas.DataFrame
        Per cycle: ``discharge_voltage_v``, ``charge_voltage_v``, ``ocv_v``,
        ``resistance_ohm``.
    """
    by = {}
    for t in targets:
        by.setdefault(t.cycle, {})[t.metric] = t.value
    rows = []
    for cycle, m in by.items():
        need = (
            "max_battery_power_w",
            "min_battery_power_w",
            "max_battery_current_a",
            "min_battery_current_a",
        )
        if not all(k in m for k in need):
            continue
        i_d, i_c = m["max_battery_current_a"], -m["min_battery_current_a"]
        v_d = m["max_battery_power_w"] / m["max_battery_current_a"]
        v_c = m["min_battery_power_w"] / m["min_battery_current_a"]
        r = (v_c - v_d) / (i_d + i_c)
        rows.append(
            {
                "cycle": cycle,
                "discharge_voltage_v": v_d,
                "charge_voltage_v": v_c,
                "ocv_v": v_d + i_d * r,
                "resistance_ohm": r,
            }
        )
    return pd.DataFrame(rows).set_index("cycle")


def calibrated_vehicle_toml(
    result: CalibrationResult,
    reference: Vehicle,
    *,
    name: str,
    description: str,
    command: str,
    targets_source: str,
    time_step_s: float,
) -> str:
    """TOML text of the calibrated vehicle, with provenance for every number in ``[meta]``."""
    from evplan.model.params import vehicle_to_toml

    ref_sources = reference.meta.get("sources", {})
    sources = {}
    for key, src in ref_sources.items():
        if key in result.parameters.index:
            row = result.parameters.loc[key]
            sources[key] = (
                f"CALIBRATED to {targets_source} (prior {row.prior:.6g} from {reference.name}, "
                f"plausible range [{row.lower:g}, {row.upper:g}], data share "
                f"{row.data_share:.2f}{', at bound' if row.at_bound else ''})"
            )
        else:
            sources[key] = f"from reference {reference.name}: {src}"
    calib = {
        "command": command,
        "reference_vehicle": reference.name,
        "targets": targets_source,
        "time_step_s": time_step_s,
        "objective": result.objective,
        "sigma": SIGMA,
        "status": result.status,
        "iterations": result.iterations,
        "singular_values": [float(s) for s in result.singular_values],
        "max_abs_deviation_percent": float(result.residuals["deviation_percent"].abs().max()),
    }
    fit = {
        f"{r.cycle}.{r.metric}": {
            "target": float(r.target),
            "fitted": float(r.fitted),
            "deviation_percent": float(r.deviation_percent),
        }
        for r in result.residuals.itertuples()
    }
    est = {
        k: {
            "prior": float(r.prior),
            "estimate": float(r.estimate),
            "lower": float(r.lower),
            "upper": float(r.upper),
            "data_share": float(r.data_share),
            "at_bound": bool(r.at_bound),
        }
        for k, r in result.parameters.iterrows()
    }
    meta = {
        "name": name,
        "description": description,
        "status": "calibrated by evplan (see [meta.calibration])",
        "sources": sources,
        "calibration": calib,
        "calibration_fit": fit,
        "calibration_parameters": est,
    }
    # estimates to 6 significant digits: far below their posterior spread, and readable
    rounded = {k: float(f"{result.vehicle.get(k):.6g}") for k in result.parameters.index}
    veh = dataclasses.replace(result.vehicle.replace(**rounded), name=name, meta=meta)
    header = (
        f"{description}\nGenerated by: {command}\nDo not edit by hand; re-run the "
        "command to regenerate."
    )
    return vehicle_to_toml(veh, header=header)
