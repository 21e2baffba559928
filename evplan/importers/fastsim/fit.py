"""Fitting evplan's loss models to FASTSim's efficiencies over level-driving operating points.

Both fits evaluate the catalogue's own Functions (``power_flow`` for the operating points,
``motor_loss`` and ``battery`` for the fitted losses): no model equation is restated here.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from evplan.cycles import load_cycle
from evplan.errors import InputError
from evplan.importers.fastsim.reader import Curve1D
from evplan.model.equations import BATTERY_OUTPUTS, POWER_FLOW_OUTPUTS, model_functions
from evplan.model.params import SI_PARAMETER_NAMES, Motor, Vehicle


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


def envelope(vehicle: Vehicle, cycles) -> dict[str, dict[str, np.ndarray]]:
    """Motor and battery operating points of each cycle (evplan's own power flow):
    shaft torque (within the torque curve), shaft speed, battery power (within its
    limits) and the interval durations."""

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

    f = model_functions(vehicle).motor_loss
    p = vehicle.parameter_vector() if p is None else p
    n = np.size(torque_nm)
    out = f.map(n)(np.reshape(torque_nm, (1, -1)), np.reshape(speed_radps, (1, -1)), p)
    return np.asarray(out, dtype=float).ravel()


def fit_motor(vehicle: Vehicle, curve: Curve1D, cycles) -> tuple[Vehicle, dict]:
    """Non-negative least squares of the model's loss coefficients on FASTSim's loss.

    The model's loss is linear in its three coefficients, so its basis columns are the
    catalogue's ``motor_loss`` with one coefficient 1 and the others 0."""

    env = envelope(vehicle, cycles)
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
                "ratio or speed limit given does not suit this motor; try another gear ratio",
                source="gear_ratio",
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


def fit_battery(vehicle: Vehicle, curve: Curve1D, energy_wh: float, cycles) -> tuple[Vehicle, dict]:
    """Pack resistance whose ``I² R`` matches FASTSim's ``P(1/η(C)−1)`` (first order)."""
    b = vehicle.battery
    v_pack = b.cells_in_series * b.cell_ocv_v[0]
    pts = {n: (e["battery_power_w"], e["dt_s"]) for n, e in envelope(vehicle, cycles).items()}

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
