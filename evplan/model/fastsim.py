"""Import a FASTSim 3 battery-electric vehicle file (YAML) as an evplan vehicle.

FASTSim (NREL, BSD-3-Clause) describes a BEV by its chassis, a motor whose efficiency
depends only on the output-power fraction, a constant-efficiency transmission without a
gear ratio and a battery with an energy-based SOC and a one-way efficiency. evplan does
not need FASTSim installed: the file is YAML and PyYAML reads it.

What maps **exactly** (wheel and motor-shaft power then agree with FASTSim's at every
step of a cycle, to round-off; see ``tests/test_fastsim_import.py``):

* ``mass_kilograms``, ``chassis.drag_coef``, ``frontal_area_square_meters``,
  ``wheel_rr_coef``, ``wheel_radius_meters``, ``wheel_inertia × num_wheels``;
* FASTSim 3.1's air density (its ``f2_const_air_density`` default: the density at its
  180 m default elevation, 1.17284769327768 kg/m³) and its g = 9.8 m/s² (both read off its drag
  and rolling-resistance power histories);
* transmission efficiency, motor power limit (both directions), battery power limit
  (both directions), ``min_soc``/``max_soc``, auxiliary power, and the initial SOC
  (FASTSim starts a BEV at ``max_soc``; the file's ``state.soc`` is not used);
* no rotor inertia (FASTSim has none), all braking regenerative within the limits.

What evplan expresses differently is translated by a stated method, with its error:

* **Motor.** FASTSim: drive loss ``P (1/η(P/P_max) − 1)``; regeneration at the fixed
  efficiency ``η(0)`` (the curve's first value), loss ``|P| (1 − η(0))``. evplan:
  ``k_c T² + k_i ω + k_w ω³``. The three coefficients are fitted (non-negative least
  squares, weighted by time) to FASTSim's loss at the motor operating points that level
  driving visits: every step of UDDS, HWFET, US06 and WLTC class 3b run through evplan's
  own power-flow Function for this vehicle (corners no cycle visits do not count). The
  fit error is reported per cycle as the loss-energy error in percent of the motor's
  electrical energy throughput.
* **Gear ratio, torque and speed limits.** FASTSim has none (power limit only): they are
  options with documented defaults; a torque limit that binds on a cycle changes the
  comparison (evplan then misses the trace where FASTSim does not).
* **Battery.** FASTSim's SOC is energy-based. A ``Constant`` efficiency η maps exactly: a
  flat OCV, a negligible resistance and coulombic efficiencies η (charge) and 1/η on the
  current (discharge) make evplan's coulomb count FASTSim's energy count. A
  ``CRateTemperature`` table is read at the initial temperature and fitted by a pack
  resistance (the R-int loss ``I² R`` against FASTSim's ``P (1/η(C) − 1)``), over the
  battery powers the same cycles visit; its error is reported like the motor's.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from evplan.errors import InputError
from evplan.model.params import (
    Auxiliaries,
    Battery,
    Body,
    Driveline,
    Environment,
    Motor,
    Vehicle,
    vehicle_to_toml,
)
from evplan.units import j_to_wh, rpm_to_radps
from evplan.validate import is_finite

#: FASTSim 3.1's constant air density [kg/m³] (``SimParams.f2_const_air_density``).
FASTSIM_AIR_DENSITY_KGPM3 = 1.17284769327768
#: FASTSim 3.1's gravitational acceleration [m/s²].
FASTSIM_GRAVITY_MPS2 = 9.8
#: Cycles whose operating points make the fitting envelope.
ENVELOPE_CYCLES = ("udds", "hwfet", "us06", "wltc_class3b")
#: Defaults where FASTSim has no number (see the module docstring).
DEFAULT_GEAR_RATIO = 9.0
DEFAULT_MAX_SPEED_RPM = 12000.0
DEFAULT_PACK_VOLTAGE_V = 360.0
DEFAULT_CELLS_IN_SERIES = 96
#: Cell resistance standing for "none" when the efficiency carries the loss [Ω].
NEGLIGIBLE_CELL_RESISTANCE_OHM = 1e-7

_SRC_FILE = "FASTSim file"


@dataclass(frozen=True)
class FastsimImport:
    """An imported vehicle and how well the translated parts fit.

    Attributes
    ----------
    vehicle : Vehicle
        The evplan vehicle (``meta.sources`` names the origin of every number).
    motor_fit : dict
        Fitted coefficients, RMS loss error [W] and, per envelope cycle, the loss-energy
        error in percent of the motor's electrical energy (``loss_energy_error_pct``).
    battery_fit : dict
        ``{"method": "constant efficiency (exact)"}`` or the fitted resistance with its
        errors, as for the motor.
    notes : list of str
        Assumptions the user should check (numbers FASTSim does not have).
    """

    vehicle: Vehicle
    motor_fit: dict
    battery_fit: dict
    notes: list[str] = field(default_factory=list)

    def toml(self) -> str:
        """The vehicle file text (loads back with :func:`evplan.load_vehicle`)."""
        header = (
            f"{self.vehicle.meta.get('description', self.vehicle.name)}\n"
            "Imported from a FASTSim 3 vehicle file by `evplan vehicles import-fastsim`;\n"
            "every number's origin is in [meta.sources], the fit errors in [meta.import]."
        )
        return vehicle_to_toml(self.vehicle, header)

    def report(self) -> str:
        """A few lines: the fits and their errors, then the notes."""
        m = self.motor_fit
        lines = [
            f"motor losses fitted to FASTSim's efficiency curve over {m['points']} operating "
            f"points of level driving ({', '.join(m['cycles'])}): RMS error {m['rms_w']:.0f} W",
            "  loss-energy error, % of the motor's electrical energy: "
            + ", ".join(f"{c} {e:+.2f} %" for c, e in m["loss_energy_error_pct"].items()),
        ]
        b = self.battery_fit
        if "loss_energy_error_pct" in b:
            lines += [
                f"battery: {b['method']}; RMS loss error {b['rms_w']:.0f} W",
                "  loss-energy error, % of the battery's energy throughput: "
                + ", ".join(f"{c} {e:+.3f} %" for c, e in b["loss_energy_error_pct"].items()),
            ]
        else:
            lines.append(f"battery: {b['method']}")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


# ------------------------------------------------------------------ reading
def read_fastsim_yaml(text: str, source: str = "<fastsim>") -> dict:
    """Parse FASTSim YAML text into a dict, with the line of a syntax error."""
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        raise InputError(
            f"not valid YAML: {exc.problem}", source=source, row=mark.line + 1 if mark else None
        ) from None
    except yaml.YAMLError as exc:
        raise InputError(f"not valid YAML: {exc}", source=source) from None
    if not isinstance(data, dict):
        raise InputError("expected a FASTSim vehicle (a YAML mapping)", source=source)
    return data


def _get(d: dict, path: str, source: str, *, kind: type | tuple = (int, float)):
    node = d
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise InputError(f"missing key {path!r} (a FASTSim 3 vehicle has it)", source=source)
        node = node[key]
    if kind in ((int, float), float) and (not is_finite(node)):
        raise InputError(f"{path} must be a finite number, got {node!r}", source=source)
    if kind is dict and not isinstance(node, dict):
        raise InputError(f"{path} must be a mapping, got {node!r}", source=source)
    return float(node) if kind in ((int, float), float) else node


def _constant(node, path: str, source: str) -> float:
    """A FASTSim constant: a number, or ``{Constant: x}``."""
    if isinstance(node, dict) and set(node) == {"Constant"}:
        node = node["Constant"]
    if isinstance(node, bool) or not isinstance(node, int | float) or not 0 < node <= 1:
        raise InputError(
            f"{path}: expected a constant efficiency in (0, 1], got {node!r}", source=source
        )
    return float(node)


@dataclass(frozen=True)
class Curve1D:
    """FASTSim's 1-D interpolator (``Linear``, ``Step: Lower/Upper`` or ``Nearest``)."""

    x: np.ndarray
    y: np.ndarray
    strategy: str

    def __call__(self, xq: np.ndarray) -> np.ndarray:
        xq = np.clip(np.asarray(xq, float), self.x[0], self.x[-1])
        if self.strategy == "linear":
            return np.interp(xq, self.x, self.y)
        if self.strategy == "nearest":
            i = np.clip(np.searchsorted(self.x, xq), 1, len(self.x) - 1)
            left = (xq - self.x[i - 1]) <= (self.x[i] - xq)
            return np.where(left, self.y[i - 1], self.y[i])
        if self.strategy == "lower":
            return self.y[np.clip(np.searchsorted(self.x, xq, side="right") - 1, 0, None)]
        return self.y[np.clip(np.searchsorted(self.x, xq, side="left"), 0, len(self.x) - 1)]


def _strategy(node, path: str, source: str) -> str:
    if node == "Linear":
        return "linear"
    if node == "Nearest":
        return "nearest"
    if isinstance(node, dict) and node.get("Step") in ("Lower", "Upper"):
        return node["Step"].lower()
    raise InputError(
        f"{path}: interpolation strategy {node!r} is not supported "
        "(Linear, Nearest, Step: Lower, Step: Upper)",
        source=source,
    )


def _axis(values, path: str, source: str, *, increasing: bool) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{path} must be a list of numbers", source=source) from None
    if a.ndim != 1 or a.size < 2 or not np.all(np.isfinite(a)):
        raise InputError(f"{path} must be a list of at least 2 finite numbers", source=source)
    if increasing and np.any(np.diff(a) <= 0):
        raise InputError(f"{path} must increase strictly", source=source)
    return a


def motor_curve(em: dict, source: str) -> Curve1D:
    """FASTSim's motor efficiency vs output-power fraction (``eff_interp_achieved``)."""
    path = "pt_type.BEV.em.eff_interp_achieved"
    node = em.get("eff_interp_achieved")
    if isinstance(node, dict) and set(node) == {"Interp1D"}:  # older FASTSim 3 layout
        node = node["Interp1D"]
    if isinstance(node, dict) and "x" in node and "f_x" in node:  # {x, f_x, strategy}
        x = _axis(node["x"], f"{path}.x", source, increasing=True)
        y = _axis(node["f_x"], f"{path}.f_x", source, increasing=False)
    elif isinstance(node, dict) and isinstance(node.get("data"), dict):
        data = node["data"]
        grid = data.get("grid")
        if not isinstance(grid, list) or len(grid) != 1:
            raise InputError(
                f"{path}: expected a 1-D curve over the power fraction (grid: [[...]])",
                source=source,
            )
        x = _axis(grid[0], f"{path}.data.grid", source, increasing=True)
        y = _axis(data.get("values"), f"{path}.data.values", source, increasing=False)
    else:
        raise InputError(
            f"missing {path} (a 1-D efficiency curve: data.grid/values or x/f_x)", source=source
        )
    if x.size != y.size:
        raise InputError(f"{path}: grid and values differ in length", source=source)
    if np.any(y <= 0) or np.any(y > 1):
        raise InputError(f"{path}: efficiencies must be in (0, 1]", source=source)
    if x[0] > 0 or x[-1] < 1:
        raise InputError(f"{path}: the power fraction must span 0 to 1", source=source)
    return Curve1D(x, y, _strategy(node.get("strategy"), f"{path}.strategy", source))


def _battery_curve(eff, temp_c: float, source: str) -> Curve1D | float:
    """A constant one-way efficiency, or η(C-rate) of a CRateTemperature table at ``temp_c``."""
    path = "pt_type.BEV.res.eff_interp"
    if isinstance(eff, dict) and "CRateTemperature" in eff:
        node = eff["CRateTemperature"]
        try:
            c_rates, temps = node["data"]["grid"]
            values = np.asarray(node["data"]["values"], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise InputError(
                f"{path}.CRateTemperature: expected data.grid [[C-rates], [temperatures]] "
                "and data.values",
                source=source,
            ) from None
        c = _axis(c_rates, f"{path}...grid[0]", source, increasing=True)
        t = _axis(temps, f"{path}...grid[1]", source, increasing=True)
        if values.shape != (c.size, t.size) or np.any(values <= 0) or np.any(values > 1):
            raise InputError(
                f"{path}.CRateTemperature: values must be a {c.size} x {t.size} table "
                "of efficiencies in (0, 1]",
                source=source,
            )
        y = np.array([np.interp(temp_c, t, row) for row in values])
        return Curve1D(c, y, "linear")
    return _constant(eff, path, source)


# ------------------------------------------------------------------ fitting
def _nnls(X: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted least squares with non-negative coefficients (exhaustive active sets)."""
    sw = np.sqrt(w)
    A, b = X * sw[:, None], y * sw
    scale = np.maximum(np.linalg.norm(A, axis=0), 1e-300)
    best, best_res = np.zeros(X.shape[1]), float(b @ b)
    for k in range(1, X.shape[1] + 1):
        for cols in itertools.combinations(range(X.shape[1]), k):
            sol, *_ = np.linalg.lstsq(A[:, cols] / scale[list(cols)], b, rcond=None)
            coef = sol / scale[list(cols)]
            if np.any(coef < 0):
                continue
            full = np.zeros(X.shape[1])
            full[list(cols)] = coef
            res = float(np.sum((A @ full - b) ** 2))
            if res < best_res:
                best, best_res = full, res
    return best


def _envelope(vehicle: Vehicle, cycles) -> dict[str, dict[str, np.ndarray]]:
    """Motor and battery operating points of each cycle (evplan's own power flow):
    shaft torque (within the torque curve), shaft speed, battery power (within its
    limits) and the interval durations."""
    from evplan.cycles import load_cycle
    from evplan.model.equations import POWER_FLOW_OUTPUTS, model_functions

    flow = model_functions(vehicle).power_flow
    p = vehicle.parameter_vector()
    b = vehicle.battery
    out = {}
    for name in cycles:
        cyc = load_cycle(name)
        y = flow.map(cyc.n_samples - 1)(
            cyc.interval_speed_mps,
            cyc.acceleration_mps2[1:],
            cyc.interval_grade,
            cyc.interval_wind_speed_mps,
            p,
        )
        res = {k: np.asarray(v).ravel() for k, v in zip(POWER_FLOW_OUTPUTS, y, strict=True)}
        lim = res["motor_torque_limit_nm"]
        out[name] = {
            "torque_nm": np.clip(res["motor_torque_nm"], -lim, lim),
            "speed_radps": res["motor_speed_radps"],
            "battery_power_w": np.clip(
                res["battery_power_w"], -b.max_charge_power_w, b.max_discharge_power_w
            ),
            "dt_s": np.asarray(cyc.dt_s, float),
        }
    return out


def fastsim_motor_loss_w(
    shaft_power_w: np.ndarray, curve: Curve1D, max_power_w: float
) -> np.ndarray:
    """FASTSim's motor loss [W] at a shaft power: drive ``P(1/η−1)``, regen ``|P|(1−η(0))``."""
    P = np.asarray(shaft_power_w, float)
    eta = curve(np.abs(P) / max_power_w)
    return np.where(P >= 0, P * (1 / eta - 1), -P * (1 - curve.y[0]))


_LOSS_FIELDS = (
    "copper_loss_coefficient_w_per_nm2",
    "iron_loss_coefficient_w_per_radps",
    "windage_loss_coefficient_w_per_radps3",
)


def _motor_loss_w(vehicle: Vehicle, torque_nm, speed_radps, p=None) -> np.ndarray:
    """The catalogue's ``motor_loss`` Function at the points [W] (``p``: a parameter
    vector, default the vehicle's)."""
    from evplan.model.equations import model_functions

    f = model_functions(vehicle).motor_loss
    p = vehicle.parameter_vector() if p is None else p
    n = np.size(torque_nm)
    out = f.map(n)(np.reshape(torque_nm, (1, -1)), np.reshape(speed_radps, (1, -1)), p)
    return np.asarray(out, dtype=float).ravel()


def _fit_motor(vehicle: Vehicle, curve: Curve1D, cycles) -> tuple[Vehicle, dict]:
    """Non-negative least squares of the model's loss coefficients on FASTSim's loss.

    The model's loss is linear in its three coefficients, so its basis columns are the
    catalogue's ``motor_loss`` with one coefficient 1 and the others 0."""
    from evplan.model.params import SI_PARAMETER_NAMES

    env = _envelope(vehicle, cycles)
    pmax = vehicle.motor.peak_power_w
    T = np.concatenate([e["torque_nm"] for e in env.values()])
    W = np.concatenate([e["speed_radps"] for e in env.values()])
    dt = np.concatenate([e["dt_s"] for e in env.values()])
    moving = W > 0
    columns = []
    for f in _LOSS_FIELDS:
        p = vehicle.parameter_vector()
        p[[SI_PARAMETER_NAMES.index(f"motor.{g}") for g in _LOSS_FIELDS]] = 0.0
        p[SI_PARAMETER_NAMES.index(f"motor.{f}")] = 1.0
        p[SI_PARAMETER_NAMES.index("motor.loss_scale")] = 1.0
        columns.append(_motor_loss_w(vehicle, T[moving], W[moving], p))
    target = fastsim_motor_loss_w(T * W, curve, pmax)[moving]
    coef = _nnls(np.column_stack(columns), target, dt[moving])
    for f, c in zip(_LOSS_FIELDS, coef, strict=True):
        hi = next(x for x in dataclasses.fields(Motor) if x.name == f).metadata["range"][1]
        if c > hi:
            raise InputError(
                f"the fitted motor.{f} = {c:.3g} exceeds its range (<= {hi:g}): the gear "
                "ratio or speed limit given does not suit this motor; try another --gear-ratio",
                source=_SRC_FILE,
            )
    fitted = vehicle.replace(
        **{"motor.loss_scale": 1.0},
        **{f"motor.{f}": float(c) for f, c in zip(_LOSS_FIELDS, coef, strict=True)},
    )
    errors = {}
    for name, e in env.items():
        T_, W_, dt_ = e["torque_nm"], e["speed_radps"], e["dt_s"]
        mv = W_ > 0
        fit = _motor_loss_w(fitted, T_, W_) * mv
        ref = fastsim_motor_loss_w(T_ * W_, curve, pmax) * mv
        throughput = np.sum(np.abs(T_ * W_ + ref) * dt_)
        errors[name] = float(100 * np.sum((fit - ref) * dt_) / max(throughput, 1e-9))
    resid = _motor_loss_w(fitted, T[moving], W[moving]) - target
    w = dt[moving]
    return fitted, {
        "method": "non-negative least squares of k_c T² + k_i ω + k_w ω³ on FASTSim's loss",
        "cycles": list(cycles),
        "points": int(moving.sum()),
        "coefficients": dict(zip(_LOSS_FIELDS, (float(c) for c in coef), strict=True)),
        "rms_w": float(np.sqrt(np.sum(w * resid**2) / np.sum(w))),
        "loss_energy_error_pct": errors,
    }


def _fit_battery(
    vehicle: Vehicle, curve: Curve1D, energy_wh: float, cycles
) -> tuple[Vehicle, dict]:
    """Pack resistance whose ``I² R`` matches FASTSim's ``P(1/η(C)−1)`` (first order)."""
    b = vehicle.battery
    v_pack = b.cells_in_series * b.cell_ocv_v[0]
    pts = {n: (e["battery_power_w"], e["dt_s"]) for n, e in _envelope(vehicle, cycles).items()}

    def fs_loss(P):  # FASTSim: chemical minus electrical power
        eta = curve(P / energy_wh)
        return np.where(P >= 0, P * (1 / eta - 1), -P * (1 - eta))

    P = np.concatenate([x[0] for x in pts.values()])
    dt = np.concatenate([x[1] for x in pts.values()])
    feat = P**2 / v_pack**2  # I² for the pack, first order in R
    r_pack = float(np.sum(dt * feat * fs_loss(P)) / np.sum(dt * feat**2))
    r_cell = r_pack * b.cells_in_parallel / b.cells_in_series
    fitted = vehicle.replace(**{"battery.cell_resistance_ohm": r_cell})

    def ev_loss(P):  # the catalogue's battery Function (R-int, flat OCV: any SOC)
        from evplan.model.equations import BATTERY_OUTPUTS, model_functions

        out = model_functions(fitted).battery.map(P.size)(
            b.initial_soc, P.reshape(1, -1), fitted.parameter_vector()
        )
        return np.asarray(out[BATTERY_OUTPUTS.index("battery_loss_w")], dtype=float).ravel()

    errors = {
        name: float(
            100 * np.sum((ev_loss(P_) - fs_loss(P_)) * d) / max(np.sum(np.abs(P_) * d), 1e-9)
        )
        for name, (P_, d) in pts.items()
    }
    resid = ev_loss(P) - fs_loss(P)
    return fitted, {
        "method": "pack resistance fitted to FASTSim's efficiency vs C-rate",
        "pack_resistance_ohm": r_pack,
        "rms_w": float(np.sqrt(np.sum(dt * resid**2) / np.sum(dt))),
        "loss_energy_error_pct": errors,
    }


# ------------------------------------------------------------------ import
def import_fastsim(
    path: str | Path,
    *,
    name: str | None = None,
    gear_ratio: float | None = None,
    peak_torque_nm: float | None = None,
    max_speed_rpm: float | None = None,
    pack_voltage_v: float | None = None,
    cells_in_series: int | None = None,
    sources: dict[str, str] | None = None,
    envelope_cycles: tuple[str, ...] = ENVELOPE_CYCLES,
) -> FastsimImport:
    """Read a FASTSim 3 BEV file and translate it (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The FASTSim vehicle YAML (e.g. from ``fastsim.Vehicle.to_yaml()``).
    name : str, optional
        The evplan vehicle name (default: from the file's ``name``).
    gear_ratio, peak_torque_nm, max_speed_rpm : float, optional
        Numbers FASTSim does not have [-, N·m, rpm]. Defaults: 9.0, 12 000 rpm and the
        torque that makes the peak power at a third of the maximum speed.
    pack_voltage_v : float, optional
        Nominal pack voltage [V] (default 360 V); with FASTSim's energy-based battery it
        sets the current, not the energy.
    cells_in_series : int, optional
        Cells in series (default 96).
    sources : dict, optional
        ``{"driveline.gear_ratio": "where it comes from", ...}``: replaces the entries of
        ``[meta.sources]`` for numbers given here (default: "given to the importer").
    """
    from evplan.io import read_text_file

    given = {
        "gear_ratio": gear_ratio,
        "peak_torque_nm": peak_torque_nm,
        "max_speed_rpm": max_speed_rpm,
        "pack_voltage_v": pack_voltage_v,
        "cells_in_series": cells_in_series,
    }
    for key, x in given.items():
        if x is not None and (
            isinstance(x, bool) or not isinstance(x, int | float) or not 0 < x < math.inf
        ):
            raise InputError(f"must be a positive number, got {x!r}", source=key)
    if cells_in_series is not None and int(cells_in_series) != cells_in_series:
        raise InputError(
            f"must be a whole number, got {cells_in_series!r}", source="cells_in_series"
        )
    path = Path(path)
    source = str(path)
    d = read_fastsim_yaml(read_text_file(path), source)
    pt = _get(d, "pt_type", source, kind=dict)
    if "BEV" not in pt:
        kinds = ", ".join(map(str, pt)) or "none"
        raise InputError(
            f"pt_type is {kinds}, not BEV: evplan models battery-electric vehicles only",
            source=source,
        )
    _get(d, "pt_type.BEV", source, kind=dict)
    if d.get("mass_kilograms") is None:
        raise InputError(
            "mass_kilograms is not given: FASTSim would derive it from component masses, "
            "which evplan does not model; add the test mass (kg) to the file",
            source=source,
        )
    g = lambda p: _get(d, p, source)  # noqa: E731
    ch = "chassis."
    em = _get(d, "pt_type.BEV.em", source, kind=dict)
    res = _get(d, "pt_type.BEV.res", source, kind=dict)
    curve = motor_curve(em, source)
    eta_t = _constant(
        _get(d, "pt_type.BEV.transmission.eff_interp", source, kind=object),
        "pt_type.BEV.transmission.eff_interp",
        source,
    )
    p_motor = g("pt_type.BEV.em.pwr_out_max_watts")
    p_batt = g("pt_type.BEV.res.pwr_out_max_watts")
    e_j = g("pt_type.BEV.res.energy_capacity_joules")
    min_soc, max_soc = g("pt_type.BEV.res.min_soc"), g("pt_type.BEV.res.max_soc")
    temp_k = 295.15
    thrml = res.get("thrml")
    if isinstance(thrml, dict) and thrml:
        inner = next(iter(thrml.values()))
        if isinstance(inner, dict):
            temp_k = float(inner.get("state", {}).get("temperature_kelvin", temp_k))
    batt_eff = _battery_curve(
        _get(d, "pt_type.BEV.res.eff_interp", source, kind=object), temp_k - 273.15, source
    )

    ratio = gear_ratio if gear_ratio is not None else DEFAULT_GEAR_RATIO
    n_max = max_speed_rpm if max_speed_rpm is not None else DEFAULT_MAX_SPEED_RPM
    w_max = rpm_to_radps(n_max)
    t_peak = peak_torque_nm if peak_torque_nm is not None else p_motor / (w_max / 3)
    v_pack = pack_voltage_v if pack_voltage_v is not None else DEFAULT_PACK_VOLTAGE_V
    n_series = cells_in_series if cells_in_series is not None else DEFAULT_CELLS_IN_SERIES
    cap_ah = j_to_wh(e_j) / v_pack
    const_eff = isinstance(batt_eff, float)
    fname = path.name
    vname = name or "fastsim_" + "".join(
        c if c.isalnum() else "_" for c in str(d.get("name") or path.stem).lower()
    ).strip("_")
    fs = f"FASTSim file '{fname}'"
    spec = "given to the importer (FASTSim has no such number)"
    origin = {
        "body.mass_kg": f"{fs}: mass_kilograms",
        "body.drag_coefficient": f"{fs}: chassis.drag_coef",
        "body.frontal_area_m2": f"{fs}: chassis.frontal_area_square_meters",
        "body.rolling_resistance_coefficient": f"{fs}: chassis.wheel_rr_coef",
        "body.wheel_radius_m": f"{fs}: chassis.wheel_radius_meters",
        "body.wheel_inertia_kgm2": f"{fs}: chassis.wheel_inertia_kilogram_square_meters x "
        "num_wheels",
        "environment.air_density_kgpm3": "FASTSim 3.1 SimParams f2_const_air_density: the "
        "density at its 180 m default elevation (read off its drag-power history)",
        "environment.gravity_mps2": "FASTSim 3.1's g (read off its rolling-resistance power)",
        "driveline.gear_ratio": spec
        if gear_ratio is not None
        else f"assumption: {DEFAULT_GEAR_RATIO:g}, a typical single-speed BEV reduction "
        "(FASTSim has no gear ratio; it sets the torque/speed split of the loss fit only)",
        "driveline.final_drive_ratio": "included in gear_ratio",
        "driveline.transmission_efficiency": f"{fs}: pt_type.BEV.transmission.eff_interp",
        "driveline.regen_gain": "FASTSim brakes regeneratively first, within the motor and "
        "battery limits",
        "motor.peak_torque_nm": spec
        if peak_torque_nm is not None
        else "assumption: peak power reached at a third of the maximum speed (FASTSim "
        "limits power only)",
        "motor.peak_power_w": f"{fs}: pt_type.BEV.em.pwr_out_max_watts",
        "motor.max_speed_rpm": spec
        if max_speed_rpm is not None
        else f"assumption: {DEFAULT_MAX_SPEED_RPM:g} rpm (FASTSim has no speed limit)",
        "motor.rotor_inertia_kgm2": "FASTSim models no rotor inertia",
        "motor.copper_loss_coefficient_w_per_nm2": "fitted to FASTSim's efficiency vs power "
        "fraction over level driving (see [meta.import])",
        "motor.iron_loss_coefficient_w_per_radps": "fitted, as the copper loss coefficient",
        "motor.windage_loss_coefficient_w_per_radps3": "fitted, as the copper loss coefficient",
        "motor.loss_scale": "1: losses as fitted",
        "battery.cells_in_series": "assumption: FASTSim has no cell layout; with its "
        "energy-based battery the layout sets current and voltage, not energy"
        if cells_in_series is None
        else spec,
        "battery.cells_in_parallel": "1: the capacity is given per string",
        "battery.cell_capacity_ah": f"{fs}: pt_type.BEV.res.energy_capacity_joules / "
        f"3600 / the {v_pack:g} V pack voltage",
        "battery.cell_resistance_ohm": (
            "negligible: FASTSim's constant efficiency carries the loss (charge/discharge "
            "efficiency)"
            if const_eff
            else "fitted: pack I² R against FASTSim's efficiency vs C-rate at "
            f"{temp_k - 273.15:.1f} degC (see [meta.import])"
        ),
        "battery.cell_ocv_soc": "flat curve: FASTSim's SOC is energy-based",
        "battery.cell_ocv_v": f"{'assumption' if pack_voltage_v is None else spec}: "
        f"{v_pack:g} V pack / {n_series} cells, flat so that the coulomb count is "
        "FASTSim's energy count",
        "battery.charge_efficiency": f"{fs}: pt_type.BEV.res.eff_interp (one-way)"
        if const_eff
        else "1: the fitted resistance carries the loss",
        "battery.discharge_efficiency": f"{fs}: pt_type.BEV.res.eff_interp (one-way)"
        if const_eff
        else "1: the fitted resistance carries the loss",
        "battery.max_discharge_power_w": f"{fs}: pt_type.BEV.res.pwr_out_max_watts",
        "battery.max_charge_power_w": f"{fs}: pt_type.BEV.res.pwr_out_max_watts (FASTSim "
        "uses it both ways)",
        "battery.initial_soc": f"{fs}: pt_type.BEV.res.max_soc (FASTSim starts a BEV full)",
        "battery.min_soc": f"{fs}: pt_type.BEV.res.min_soc",
        "battery.max_soc": f"{fs}: pt_type.BEV.res.max_soc",
        "auxiliaries.power_w": f"{fs}: pwr_aux_base_watts",
    }
    for key, text in (sources or {}).items():
        if key not in origin:
            raise InputError(
                f"no parameter {key!r} to give a source for (e.g. 'driveline.gear_ratio')",
                source="sources",
            )
        origin[key] = str(text)
    meta = {
        "name": vname,
        "description": f"{d.get('name') or path.stem} (FASTSim 3 vehicle, imported)",
        "status": "imported from FASTSim (NREL, BSD-3-Clause); translated parts fitted",
        "sources": origin,
    }
    try:
        vehicle = Vehicle(
            name=vname,
            meta=meta,
            body=Body(
                mass_kg=g("mass_kilograms"),
                drag_coefficient=g(ch + "drag_coef"),
                frontal_area_m2=g(ch + "frontal_area_square_meters"),
                rolling_resistance_coefficient=g(ch + "wheel_rr_coef"),
                wheel_radius_m=g(ch + "wheel_radius_meters"),
                wheel_inertia_kgm2=g(ch + "wheel_inertia_kilogram_square_meters")
                * g(ch + "num_wheels"),
            ),
            environment=Environment(
                air_density_kgpm3=FASTSIM_AIR_DENSITY_KGPM3, gravity_mps2=FASTSIM_GRAVITY_MPS2
            ),
            driveline=Driveline(
                gear_ratio=float(ratio), transmission_efficiency=eta_t, regen_gain=1.0
            ),
            motor=Motor(
                peak_torque_nm=float(t_peak),
                peak_power_w=p_motor,
                max_speed_rpm=float(n_max),
                rotor_inertia_kgm2=0.0,
                copper_loss_coefficient_w_per_nm2=0.0,
                iron_loss_coefficient_w_per_radps=0.0,
                windage_loss_coefficient_w_per_radps3=0.0,
            ),
            battery=Battery(
                cells_in_series=float(n_series),
                cells_in_parallel=1.0,
                cell_capacity_ah=cap_ah,
                cell_resistance_ohm=NEGLIGIBLE_CELL_RESISTANCE_OHM,
                cell_ocv_soc=(0.0, 1.0),
                cell_ocv_v=(v_pack / n_series, v_pack / n_series),
                charge_efficiency=batt_eff if const_eff else 1.0,
                discharge_efficiency=batt_eff if const_eff else 1.0,
                max_discharge_power_w=p_batt,
                max_charge_power_w=p_batt,
                initial_soc=max_soc,
                min_soc=min_soc,
                max_soc=max_soc,
            ),
            auxiliaries=Auxiliaries(power_w=g("pwr_aux_base_watts")),
        )
    except InputError as exc:
        raise InputError(f"cannot be translated: {exc}", source=source) from None

    vehicle, motor_fit = _fit_motor(vehicle, curve, envelope_cycles)
    if const_eff:
        battery_fit = {"method": f"constant one-way efficiency {batt_eff:.6g} (exact)"}
    else:
        vehicle, battery_fit = _fit_battery(vehicle, batt_eff, j_to_wh(e_j), envelope_cycles)
    notes = []
    if gear_ratio is None or peak_torque_nm is None or max_speed_rpm is None:
        notes.append(
            "FASTSim has no gear ratio or torque/speed limits: the defaults used are "
            "assumptions; give the motor's published figures with --gear-ratio, "
            "--peak-torque-nm and --max-speed-rpm"
        )
    summary = {
        "source_file": fname,
        "fastsim_name": str(d.get("name")),
        "motor_fit_rms_w": round(motor_fit["rms_w"], 3),
        **{
            f"motor_loss_energy_error_pct_{c}": round(e, 4)
            for c, e in motor_fit["loss_energy_error_pct"].items()
        },
        "battery_method": battery_fit["method"],
    }
    if "loss_energy_error_pct" in battery_fit:
        summary.update(
            {
                f"battery_loss_energy_error_pct_{c}": round(e, 4)
                for c, e in battery_fit["loss_energy_error_pct"].items()
            }
        )
    meta = {**vehicle.meta, "import": summary}
    vehicle = dataclasses.replace(vehicle, meta=meta)
    return FastsimImport(vehicle, motor_fit, battery_fit, notes)
