"""Forward-facing simulation: a driver commands wheel force, the vehicle responds.

Per cycle interval the closed loop is integrated in ``substeps`` explicit-Euler steps
(the loop's fastest time constant is ~1/bandwidth ≈ 1 s, so 0.1-s steps are ample) inside
one SX step Function, accumulated over the whole cycle with ``mapaccum`` — no Python loop
over time. In each substep:

* reference speed linear within the interval, error ``e = v_ref − v``;
* command ``F = F_ff + K_p e + K_i z`` (``F_ff``: the wheel force the backward model needs
  for the reference; gains scheduled on the reference speed);
* traction limited by the motor torque curve at the wheels (``traction_limit``); braking
  is not limited (regeneration first, friction brakes take the rest, as in the backward
  model); integration of ``e`` stops while traction saturates (anti-windup);
* ``dv/dt`` from the model's ``longitudinal`` Function; speed kept ≥ 0.

The driven trace is then evaluated by :func:`evplan.simulate` — the same Functions, the
same result type and energy audit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.driving.driver import DriverDesign, DriverGains, design_driver
from evplan.driving.quality import BANDS, J2951_METRICS, j2951, within_bands
from evplan.errors import InfeasibleError, InputError
from evplan.model.equations import POWER_FLOW_OUTPUTS, model_functions, road_load
from evplan.model.params import Vehicle
from evplan.model.simulate import (
    SimulationResult,
    check_inputs,
    evaluate,
    simulate,
    weather,
)
from evplan.units import MPH_TO_MPS, mps_to_kmh
from evplan.validate import number

#: Speed tolerance of dynamometer tests (±2 mph): beyond it the vehicle "falls behind".
TRACE_TOLERANCE_MPS = 2 * MPH_TO_MPS

_STEPS: dict = {}


@dataclass(frozen=True, eq=False)
class ForwardResult:
    """Result of :func:`simulate_forward`.

    Attributes
    ----------
    result : SimulationResult
        The driven trace, evaluated like any cycle (summary, audit, time series).
    backward : SimulationResult
        The target trace, backward-facing (for the SOC comparison).
    target, driven : DriveCycle
    tracking : pandas.DataFrame
        ``time_s``, ``target_speed_mps``, ``speed_mps``, ``error_mps``.
    misses : pandas.DataFrame
        Stretches where the driven speed is more than 2 mph below the target: start,
        end, largest error, distance lost.
    metrics : dict
        SAE J2951 metrics (see :mod:`evplan.driving.quality`) and ``within_bands``.
    design : DriverDesign or None
    soc_gap : float
        Forward minus backward SOC drop [-].
    """

    result: SimulationResult
    backward: SimulationResult
    target: DriveCycle
    driven: DriveCycle
    tracking: pd.DataFrame
    misses: pd.DataFrame
    metrics: dict
    design: DriverDesign | None
    gains: DriverGains
    soc_gap: float

    @property
    def soc_gap_percent(self) -> float:
        """SOC-drop difference relative to the backward-facing drop [%] (NaN without one)."""
        drop = self.backward.summary["soc_drop"]
        return 100 * self.soc_gap / drop if drop > 0 else math.nan

    @property
    def warnings(self) -> list[str]:
        """The driven run's warnings and where the driver cannot follow the trace."""
        out = list(self.result.warnings)
        if len(self.misses):
            m = self.misses
            out.append(
                f"the driver falls more than {mps_to_kmh(TRACE_TOLERANCE_MPS):.1f} km/h behind the "
                f"trace in {len(m)} stretches (first at t = {m['start_s'].iloc[0]:g} s, up to "
                f"{mps_to_kmh(m['max_error_mps'].max()):.1f} km/h), "
                f"{m['distance_behind_m'].max():.1f} m behind at worst; the vehicle drives "
                f"{self.distance_lost_m:.1f} m less than the trace"
            )
        return out

    @property
    def distance_lost_m(self) -> float:
        """Target distance minus driven distance over the run [m]."""
        k = len(self.result.timeseries) - 1
        return float(self.target.distance_m[k] - self.driven.distance_m[k])

    def summary(self) -> dict:
        """Forward-simulation digest for JSON output."""
        return {
            "warnings": self.warnings,
            "distance_lost_m": self.distance_lost_m,
            "soc_drop_forward": self.result.summary["soc_drop"],
            "soc_drop_backward": self.backward.summary["soc_drop"],
            "soc_gap_percent": self.soc_gap_percent,
            "max_speed_error_mps": float(self.tracking["error_mps"].abs().max()),
            "falls_behind_segments": len(self.misses),
            "j2951": self.metrics,
            "margins": self.design.margins.to_dict(orient="records") if self.design else None,
        }

    def report(self) -> str:
        """The driven run's figures, the gap to the backward run, tracking, J2951 and the
        driver's margins, for the console."""
        s, m = self.summary(), self.metrics
        lines = [
            self.result.report(),
            f"  forward vs backward SOC drop: {s['soc_drop_forward'] * 100:.4f} vs "
            f"{s['soc_drop_backward'] * 100:.4f} %-pt ({s['soc_gap_percent']:+.3f} % of the drop)",
            f"  tracking: max error {mps_to_kmh(s['max_speed_error_mps']):.2f} km/h, "
            f"falls behind in {s['falls_behind_segments']} stretches",
            "  J2951: " + ", ".join(f"{k} {m[k]:+.3f}" for k in J2951_METRICS),
        ]
        if self.design is not None:
            mg = self.design.margins
            lines.append(
                f"  driver: PI + feedforward, phase margin {mg.phase_margin_deg.min():.1f}-"
                f"{mg.phase_margin_deg.max():.1f} deg over {mg.speed_mps.min():g}-"
                f"{mg.speed_mps.max():g} m/s, gain margin {mg.gain_margin.min():g}"
            )
        return "\n".join(lines)

    def files(self) -> dict[str, str]:
        """The result as ``{file name: text}``: the driven run's ``timeseries.csv`` and
        ``summary.json`` (with the forward figures under ``forward``) and ``tracking.csv``
        (target, driven speed and error per sample)."""
        files = self.result.files(extra={"forward": self.summary()})
        files["tracking.csv"] = self.tracking.to_csv(index=False)
        return files


#: Files :meth:`ForwardResult.files` gives.
FORWARD_FILES: tuple[str, ...] = ("timeseries.csv", "tracking.csv", "summary.json")


def _step_function(vehicle: Vehicle, substeps: int) -> ca.Function:
    key = (vehicle.structure_key(), substeps)
    if key in _STEPS:
        return _STEPS[key]
    fns = model_functions(vehicle)
    x = ca.SX.sym("x", 2)  # speed, integral of the speed error
    u = ca.SX.sym("u", 8)  # vref0, vref1, f_ff, kp, ki, grade, wind, h
    p = ca.SX.sym("p", vehicle.parameter_vector().size)
    v, z = x[0], x[1]
    vr0, vr1, fff, kp, ki, grade, wind, h = (u[i] for i in range(8))
    dt = h / substeps
    for j in range(substeps):
        vr = vr0 + (vr1 - vr0) * (j + 1) / substeps
        e = vr - v
        f_cmd = fff + kp * e + ki * z
        f_max = fns.traction_limit(v, p)
        sat = f_cmd > f_max
        f_app = ca.fmin(f_cmd, f_max)
        acc = fns.longitudinal(v, f_app, grade, wind, p)
        v_next = ca.fmax(v + acc * dt, 0)
        z = z + ca.if_else(ca.logic_and(sat, e > 0), 0, e) * dt
        v = ca.if_else(ca.logic_and(vr <= 0, v_next < 0.05), 0, v_next)
    step = ca.Function("closed_loop_step", [x, u, p], [ca.vertcat(v, z)])
    _STEPS[key] = step
    return step


def simulate_forward(
    vehicle: Vehicle,
    cycle: DriveCycle,
    driver: DriverDesign | DriverGains | None = None,
    *,
    substeps: int = 10,
    initial_speed_mps: float | None = None,
    ambient_temp_c: float | None = None,
    cabin_start_c: float | None = None,
    pack_start_c: float | None = None,
    precondition_min: float | None = None,
    precondition_kw: float | None = None,
) -> ForwardResult:
    """Closed-loop (forward-facing) simulation of ``vehicle`` driven along ``cycle``.

    Parameters
    ----------
    vehicle : Vehicle
    cycle : DriveCycle
        Target trace.
    driver : DriverDesign or DriverGains, optional
        Default: :func:`evplan.driving.driver.design_driver` for the vehicle.
    substeps : int
        Integration substeps per cycle interval.
    initial_speed_mps : float, optional
        Speed at the start [m/s]; default: the target's first speed.
    ambient_temp_c, cabin_start_c, pack_start_c, precondition_min, precondition_kw
        A thermal vehicle's ambient and start temperatures [°C], preconditioning [min, kW]
        (see :func:`evplan.model.simulate.weather`): the driven trace is simulated with them.

    Returns
    -------
    ForwardResult
        Never fails because the vehicle cannot keep up: ``misses`` says where and by how
        much it falls behind.
    """
    vehicle, cycle = check_inputs(vehicle, cycle)
    vehicle, _ = weather(
        vehicle, ambient_temp_c, cabin_start_c, pack_start_c, precondition_min, precondition_kw
    )
    if not isinstance(substeps, int) or substeps < 1:
        raise InputError(f"substeps must be an integer ≥ 1, got {substeps!r}", source="substeps")
    design = None
    if driver is None:
        design = design_driver(vehicle)
        gains = design.gains
    elif isinstance(driver, DriverDesign):
        design, gains = driver, driver.gains
    elif isinstance(driver, DriverGains):
        gains = driver
    else:
        raise InputError(
            f"must be a DriverDesign or DriverGains (see evplan.driving.driver.design_driver), "
            f"or None for the designed default, got {type(driver).__name__}",
            source="driver",
        )
    backward = simulate(vehicle, cycle)
    n = cycle.n_samples - 1
    p = vehicle.parameter_vector()
    vmean = cycle.interval_speed_mps
    kp, ki = gains.at(vmean)
    grade, wind = cycle.interval_grade, cycle.interval_wind_speed_mps
    if gains.feedforward:  # the wheel force the backward model needs for the reference
        fns = model_functions(vehicle)
        pf = evaluate(
            fns.power_flow.map("feedforward", "serial", n, [4], []),
            vmean,
            cycle.acceleration_mps2[1:],
            grade,
            wind,
            p,
        )
        fff = pf[POWER_FLOW_OUTPUTS.index("tractive_force_n")].ravel()
    else:
        fff = np.zeros(n)
    u = np.vstack(
        [
            cycle.speed_mps[:-1],
            cycle.speed_mps[1:],
            fff,
            kp,
            ki,
            grade,
            wind,
            cycle.dt_s,
        ]
    )
    step = _step_function(vehicle, substeps)
    acc = step.mapaccum("closed_loop", n)
    v0 = float(
        cycle.speed_mps[0]
        if initial_speed_mps is None
        else number(initial_speed_mps, "initial_speed_mps", lo=0.0, hi=120.0, unit="m/s")
    )
    (X,) = evaluate(acc, np.array([v0, 0.0]), u, np.tile(p[:, None], (1, n)))
    v = np.concatenate([[v0], X[0]])
    try:
        driven = cycle.replace(
            name=f"{cycle.name}_driven",
            speed_mps=v,
            provenance=f"forward simulation of {vehicle.name} on {cycle.name}",
        )
    except InputError as exc:  # the closed loop, not the user's trace, is at fault
        raise InfeasibleError(
            f"the driver does not follow {cycle.name!r}: the driven speed is no physical "
            f"trace ({exc.detail}); the loop is too fast for this time step: lower the "
            "driver bandwidth"
        ) from None
    result = simulate(vehicle, driven)
    err = cycle.speed_mps - v
    tracking = pd.DataFrame(
        {
            "time_s": cycle.time_s,
            "target_speed_mps": cycle.speed_mps,
            "speed_mps": v,
            "error_mps": err,
        }
    )
    rl = road_load(vehicle)
    metrics = j2951(
        cycle.time_s,
        cycle.speed_mps,
        v,
        f0_n=rl["f0_n"],
        f1_n_per_mps=rl["f1_n_per_mps"],
        f2_n_s2_per_m2=rl["f2_n_s2_per_m2"],
        mass_kg=rl["effective_mass_kg"],
    )
    metrics["within_bands"] = within_bands(metrics)
    metrics["bands"] = {k: list(b) for k, b in BANDS.items()}
    return ForwardResult(
        result=result,
        backward=backward,
        target=cycle,
        driven=driven,
        tracking=tracking,
        misses=_behind(cycle, v),
        metrics=metrics,
        design=design,
        gains=gains,
        soc_gap=(
            result.summary["soc_drop"] - backward.summary["soc_drop"]
            if result.summary["completed"] and backward.summary["completed"]
            else float("nan")
        ),
    )


def _behind(cycle: DriveCycle, v: np.ndarray) -> pd.DataFrame:
    err = cycle.speed_mps - v
    bad = err > TRACE_TOLERANCE_MPS
    rows = []
    k, n = 0, bad.size
    d_t, d_v = cycle.distance_m, DriveCycle(name="x", time_s=cycle.time_s, speed_mps=v).distance_m
    while k < n:
        if not bad[k]:
            k += 1
            continue
        s = k
        while k < n and bad[k]:
            k += 1
        e = k - 1
        rows.append(
            {
                "start_s": cycle.time_s[s],
                "end_s": cycle.time_s[e],
                "max_error_mps": float(err[s : e + 1].max()),
                "distance_behind_m": float(d_t[e] - d_v[e]),
            }
        )
    return pd.DataFrame(rows, columns=["start_s", "end_s", "max_error_mps", "distance_behind_m"])
