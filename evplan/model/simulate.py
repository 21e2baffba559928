"""Backward-facing simulation: the vehicle follows the cycle; what does it take?

:func:`simulate` evaluates the CasADi model Functions over the whole cycle at once
(``map`` over chunks for the algebraic power flow, ``mapaccum`` for the SOC recurrence;
no Python loop over time steps) and returns a :class:`SimulationResult`.

Time-discretisation (see :mod:`evplan.cycles.cycle`): row ``k ≥ 1`` of the time series
holds interval ``(t_{k-1}, t_k]`` — the interval-mean speed, the backward-difference
acceleration, the powers, and the SOC at its end; row 0 is the initial state. Energies
are ``Σ P_k Δt_k``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.errors import BatteryPowerError, InputError
from evplan.model.equations import (
    BATTERY_OUTPUTS,
    CHUNK,
    POWER_FLOW_OUTPUTS,
    ModelFunctions,
    model_functions,
)
from evplan.model.params import PARAMETER_NAMES, Vehicle
from evplan.units import J_PER_WH

#: Parts of the energy audit that add up to the battery's internal (Voc·I) energy.
AUDIT_PARTS: tuple[str, ...] = (
    "aero_wh",
    "rolling_wh",
    "grade_wh",
    "inertia_wh",
    "friction_brake_wh",
    "driveline_loss_wh",
    "motor_loss_wh",
    "auxiliaries_wh",
    "battery_loss_wh",
)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Result of :func:`simulate`.

    Attributes
    ----------
    vehicle, cycle
        What was simulated.
    timeseries : pandas.DataFrame
        One row per cycle sample, unit-suffixed columns (see module docstring).
    summary : dict
        Scalars: ``final_soc``, ``soc_drop``, ``distance_m``, ``duration_s``,
        ``battery_energy_wh`` (net at the terminals), ``energy_wh_per_km``, peak battery
        power and current (``max_``/``min_``), trace-miss count, …
    audit : dict
        Energy audit [Wh]: :data:`AUDIT_PARTS` add up to ``battery_internal_wh``
        (``Σ Voc·I·Δt``); also ``traction_wh`` (positive wheel work), ``regenerated_wh``
        (energy into the battery terminals) and ``closure_relative_error``.
    trace_misses : pandas.DataFrame
        Rows where the vehicle cannot follow the trace (torque, speed or battery-power
        limit), with the shortfall; empty when it can.
    """

    vehicle: Vehicle
    cycle: DriveCycle
    timeseries: pd.DataFrame
    summary: dict
    audit: dict
    trace_misses: pd.DataFrame = field(repr=False)

    def to_json_dict(self) -> dict:
        """Summary, audit, trace-miss digest, vehicle parameters and cycle provenance."""
        return {
            "summary": self.summary,
            "audit": self.audit,
            "trace_misses": _miss_digest(self.trace_misses),
            "vehicle": self.vehicle.to_dict(),
            "cycle": {
                "name": self.cycle.name,
                "surrogate": self.cycle.surrogate,
                "provenance": self.cycle.provenance,
                "stats": self.cycle.stats().to_dict(),
            },
        }

    def write(self, out_dir: str | Path) -> Path:
        """Write ``timeseries.csv`` and ``summary.json`` into ``out_dir`` (created if needed).

        Files are written to temporary names and renamed, so an interrupted run never
        leaves a half-written file.
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(out / "timeseries.csv", self.timeseries.to_csv(index=False))
        atomic_write(
            out / "summary.json",
            json.dumps(self.to_json_dict(), indent=2, default=_json_default) + "\n",
        )
        return out


_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write(path: Path, text: str | bytes) -> None:
    """Write ``text`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    mode = "wb" if isinstance(text, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as fh:
            fh.write(text)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def _miss_digest(misses: pd.DataFrame) -> dict:
    if misses.empty:
        return {"steps": 0}
    return {
        "steps": len(misses),
        "first_time_s": float(misses["time_s"].iloc[0]),
        "max_torque_shortfall_nm": float(misses["torque_shortfall_nm"].max()),
        "max_power_shortfall_w": float(misses["power_shortfall_w"].max()),
        "max_speed_excess_radps": float(misses["speed_excess_radps"].max()),
        "times_s": misses["time_s"].tolist()[:200],
    }


# ----------------------------------------------------------------- evaluation
class _Evaluator:
    """Mapped chunk Functions for one vehicle structure, cached by chunk count."""

    def __init__(self, fns: ModelFunctions, outputs=None):
        self.pf_chunk, self.bat_chunk = fns.chunked(outputs)
        self._pf: dict[tuple[int, bool], ca.Function] = {}
        self._bat: dict[tuple[int, int], ca.Function] = {}

    def power_flow(self, n_chunks: int, repeat_p: bool = False) -> ca.Function:
        """``pf_chunk`` mapped over ``n_chunks`` chunks.

        ``p`` is one column, or with ``repeat_p`` one column per chunk (batch runs).
        """
        key = (n_chunks, repeat_p)
        f = self._pf.get(key)
        if f is None:
            reduce_in = [] if repeat_p else [4]
            f = self.pf_chunk.map("power_flow_cycle", "serial", n_chunks, reduce_in, [])
            self._pf[key] = f
        return f

    def battery(self, n_chunks: int, n_sims: int = 1) -> ca.Function:
        """``bat_chunk`` accumulated over ``n_chunks`` (SOC carried), mapped over ``n_sims``."""
        key = (n_chunks, n_sims)
        f = self._bat.get(key)
        if f is None:
            acc = self.bat_chunk.mapaccum(n_chunks)
            soc0 = ca.MX.sym("soc0")
            pb = ca.MX.sym("pb", 1, n_chunks * CHUNK)
            dt = ca.MX.sym("dt", 1, n_chunks * CHUNK)
            p = ca.MX.sym("p", self.bat_chunk.size1_in(3))
            f = ca.Function(
                "battery_cycle", [soc0, pb, dt, p], acc(soc0, pb, dt, ca.repmat(p, 1, n_chunks))
            )
            if n_sims > 1:
                f = f.map(n_sims)
            self._bat[key] = f
        return f


_EVALUATORS: dict[tuple, _Evaluator] = {}


def evaluate(fn: ca.Function, *args) -> list[np.ndarray]:
    """Evaluate a dense numeric ``casadi.Function`` on numpy arrays without copies.

    Passing numpy arrays through CasADi's Python call converts them element by element
    (about 0.1 µs per number, more than the model costs); the buffer interface hands the
    memory over directly. Scalars and arrays are broadcast only where ``fn`` expects them.
    """
    if len(args) != fn.n_in():
        raise TypeError(f"{fn.name()} takes {fn.n_in()} inputs, got {len(args)}")
    buf, run = fn.buffer()
    keep = []
    for i, a in enumerate(args):
        arr = np.ascontiguousarray(np.asarray(a, dtype=float).ravel(order="F"))
        if arr.size != fn.nnz_in(i):
            raise ValueError(
                f"{fn.name()} input {fn.name_in(i)}: expected {fn.size_in(i)}, got {np.shape(a)}"
            )
        keep.append(arr)
        buf.set_arg(i, memoryview(arr))
    outs = []
    for i in range(fn.n_out()):
        r = np.empty(fn.nnz_out(i))
        buf.set_res(i, memoryview(r))
        outs.append(r)
    run()
    return [r.reshape(fn.size_out(i), order="F") for i, r in enumerate(outs)]


def _evaluator(vehicle: Vehicle, outputs=None) -> _Evaluator:
    key = (vehicle.structure_key(), outputs)
    ev = _EVALUATORS.get(key)
    if ev is None:
        ev = _EVALUATORS[key] = _Evaluator(model_functions(vehicle), outputs)
    return ev


def _interval_inputs(cycle: DriveCycle):
    """Per-interval model inputs, padded to a whole number of chunks."""
    n = cycle.n_samples - 1
    n_chunks = math.ceil(n / CHUNK)
    pad = n_chunks * CHUNK - n

    def padded(x):
        return np.concatenate([x, np.zeros(pad)]).reshape(1, -1)

    v = padded(cycle.interval_speed_mps)
    a = padded(cycle.acceleration_mps2[1:])
    g = padded(0.5 * (cycle.grade[1:] + cycle.grade[:-1]))
    w = padded(0.5 * (cycle.wind_speed_mps[1:] + cycle.wind_speed_mps[:-1]))
    dt = padded(cycle.dt_s)
    return n, n_chunks, v, a, g, w, dt


def simulate(
    vehicle: Vehicle,
    cycle: DriveCycle,
    *,
    initial_soc: float | None = None,
) -> SimulationResult:
    """Simulate ``vehicle`` following ``cycle`` exactly (backward-facing).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (see :func:`evplan.load_vehicle`).
    cycle : DriveCycle
        The speed trace (see :func:`evplan.load_cycle`).
    initial_soc : float, optional
        SOC at the start [-]; default ``vehicle.battery.initial_soc``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    BatteryPowerError
        If at some step the demanded battery power exceeds ``Voc²/(4R)``, the most the
        battery can deliver; the message names the time step.

    Notes
    -----
    Where the motor cannot deliver the torque or speed the trace demands, or the
    battery power exceeds its discharge limit, the demanded values are kept (the power
    shown is what following the trace *would* take) and the steps are listed in
    ``trace_misses`` and counted in ``summary["trace_miss_steps"]``.
    """
    soc0 = vehicle.battery.initial_soc if initial_soc is None else float(initial_soc)
    if not 0.0 <= soc0 <= 1.0:
        raise InputError(f"initial_soc must be in [0, 1], got {soc0}", source="initial_soc")
    ev = _evaluator(vehicle)
    p = vehicle.parameter_vector()
    n, n_chunks, v, a, g, w, dt = _interval_inputs(cycle)
    pf = evaluate(ev.power_flow(n_chunks), v, a, g, w, p)
    flow = {name: x.ravel()[:n] for name, x in zip(POWER_FLOW_OUTPUTS, pf, strict=True)}
    pb = pf[POWER_FLOW_OUTPUTS.index("battery_power_w")]
    bat = evaluate(ev.battery(n_chunks), soc0, pb, dt, p)
    soc = bat[1].ravel()[:n]
    batt = {name: x.ravel()[:n] for name, x in zip(BATTERY_OUTPUTS, bat[2:], strict=True)}
    return _assemble(vehicle, cycle, soc0, flow, soc, batt)


def _assemble(vehicle, cycle, soc0, flow, soc, batt) -> SimulationResult:
    t = cycle.time_s
    dt = cycle.dt_s
    over = flow["battery_power_w"] - batt["battery_max_power_w"]
    if np.any(over > 0):
        k = int(np.argmax(over > 0))
        raise BatteryPowerError(
            f"cycle {cycle.name!r}, step {k + 1} (t = {t[k + 1]:g} s): the demanded battery "
            f"power {flow['battery_power_w'][k] / 1000:.1f} kW exceeds the most this battery "
            f"can deliver at SOC {soc[k - 1] if k else soc0:.3f}, "
            f"Voc²/4R = {batt['battery_max_power_w'][k] / 1000:.1f} kW. Use a battery with "
            "more cells or lower resistance, or a gentler cycle"
        )

    def col(x, first=0.0):
        return np.concatenate([[first], x])

    data = {
        "time_s": t,
        "speed_mps": cycle.speed_mps,
        "interval_speed_mps": col(cycle.interval_speed_mps),
        "acceleration_mps2": cycle.acceleration_mps2,
        "distance_m": cycle.distance_m,
        "grade": cycle.grade,
        "wind_speed_mps": cycle.wind_speed_mps,
    }
    for name in POWER_FLOW_OUTPUTS:
        data[name] = col(flow[name])
    data["soc"] = col(soc, soc0)
    for name in BATTERY_OUTPUTS:
        data[name] = col(batt[name])
    # row 0 is the initial state: at rest, the battery at open circuit
    data["ocv_v"][0] = data["terminal_voltage_v"][0] = batt["ocv_v"][0]
    data["battery_max_power_w"][0] = batt["battery_max_power_w"][0]
    p_max = vehicle.battery.max_discharge_power_w
    data["power_shortfall_w"] = col(np.maximum(flow["battery_power_w"] - p_max, 0.0))
    miss = (
        (data["torque_shortfall_nm"] > 1e-9)
        | (data["speed_excess_radps"] > 1e-9)
        | (data["power_shortfall_w"] > 1e-9)
    )
    ts = pd.DataFrame(np.column_stack(list(data.values())), columns=list(data))
    ts["trace_miss"] = miss

    def energy(x):
        return float(np.sum(x * dt) / J_PER_WH)

    audit = {
        "traction_wh": energy(np.maximum(flow["wheel_power_w"], 0)),
        "aero_wh": energy(flow["aero_power_w"]),
        "rolling_wh": energy(flow["rolling_power_w"]),
        "grade_wh": energy(flow["grade_power_w"]),
        "inertia_wh": energy(flow["inertia_power_w"]),
        "friction_brake_wh": energy(flow["friction_brake_power_w"]),
        "driveline_loss_wh": energy(flow["driveline_loss_w"]),
        "motor_loss_wh": energy(flow["motor_loss_w"]),
        "auxiliaries_wh": energy(flow["aux_power_w"]),
        "battery_loss_wh": energy(batt["battery_loss_w"]),
        "regenerated_wh": energy(np.maximum(-flow["battery_power_w"], 0)),
        "battery_terminal_wh": energy(flow["battery_power_w"]),
        "battery_internal_wh": energy(batt["ocv_v"] * batt["battery_current_a"]),
    }
    parts = sum(audit[k] for k in AUDIT_PARTS)
    total = audit["battery_internal_wh"]
    audit["closure_relative_error"] = abs(parts - total) / max(abs(total), 1e-12)

    dist_m = cycle.total_distance_m
    final_soc = float(soc[-1]) if len(soc) else soc0
    pb, cur = flow["battery_power_w"], batt["battery_current_a"]
    summary = {
        "vehicle": vehicle.name,
        "cycle": cycle.name,
        "cycle_is_surrogate": cycle.surrogate,
        "duration_s": cycle.duration_s,
        "distance_m": dist_m,
        "initial_soc": soc0,
        "final_soc": final_soc,
        "soc_drop": soc0 - final_soc,
        "battery_energy_wh": audit["battery_terminal_wh"],
        "energy_wh_per_km": audit["battery_terminal_wh"] / (dist_m / 1000) if dist_m else math.nan,
        "max_battery_power_w": float(pb.max()),
        "min_battery_power_w": float(pb.min()),
        "max_battery_current_a": float(cur.max()),
        "min_battery_current_a": float(cur.min()),
        "min_terminal_voltage_v": float(batt["terminal_voltage_v"].min()),
        "max_terminal_voltage_v": float(batt["terminal_voltage_v"].max()),
        "max_motor_torque_nm": float(flow["motor_torque_nm"].max()),
        "max_motor_speed_rpm": float(flow["motor_speed_radps"].max() * 60 / (2 * math.pi)),
        "max_soc": float(max(soc.max(), soc0)),
        "trace_miss_steps": int(miss.sum()),
    }
    misses = ts.loc[
        miss,
        ["time_s", "speed_mps", "torque_shortfall_nm", "speed_excess_radps", "power_shortfall_w"],
    ].reset_index(drop=True)
    return SimulationResult(vehicle, cycle, ts, summary, audit, misses)


def simulate_batch(
    vehicle: Vehicle,
    cycle: DriveCycle,
    variants: dict[str, np.ndarray],
    *,
    initial_soc: float | None = None,
) -> pd.DataFrame:
    """Simulate many parameter variants of one vehicle on one cycle in one mapped call.

    Parameters
    ----------
    vehicle : Vehicle
        Base vehicle; its structure (motor and OCV tables) is shared by all variants.
    cycle : DriveCycle
        The speed trace.
    variants : dict of str to array_like
        Dotted parameter names (e.g. ``"body.mass_kg"``) mapped to equally long arrays;
        variant ``i`` sets every named parameter to its ``i``-th value.
    initial_soc : float, optional
        SOC at the start [-]; default from the vehicle.

    Returns
    -------
    pandas.DataFrame
        One row per variant: the varied parameters, ``final_soc``, ``soc_drop``,
        ``battery_energy_wh``, ``energy_wh_per_km``, ``max_battery_power_w``,
        ``min_battery_power_w``, ``max_battery_current_a``, ``min_battery_current_a``.
    """
    if not variants:
        raise InputError("variants is empty: give at least one parameter array")
    arrays = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in variants.items()}
    sizes = {a.size for a in arrays.values()}
    if len(sizes) != 1:
        raise InputError(
            f"variant arrays differ in length: { {k: a.size for k, a in arrays.items()} }"
        )
    n_sims = sizes.pop()
    base = vehicle.parameter_vector()
    P = np.tile(base[:, None], (1, n_sims))
    for name, values in arrays.items():
        vehicle.get(name)  # validates the name, with a suggestion if misspelt
        if name == "motor.max_speed_rpm":
            values = values * 2 * math.pi / 60
        P[PARAMETER_NAMES.index(name)] = values
    soc0 = vehicle.battery.initial_soc if initial_soc is None else float(initial_soc)
    ev = _evaluator(vehicle, ("battery_power_w",))
    n, n_chunks, v, a, g, w, dt = _interval_inputs(cycle)
    tile = (1, n_sims)
    (pb,) = evaluate(
        ev.power_flow(n_chunks * n_sims, repeat_p=True),
        np.tile(v, tile),
        np.tile(a, tile),
        np.tile(g, tile),
        np.tile(w, tile),
        np.repeat(P, n_chunks, axis=1),
    )
    bat = evaluate(
        ev.battery(n_chunks, n_sims), np.full((1, n_sims), soc0), pb, np.tile(dt, tile), P
    )
    L = n_chunks * CHUNK
    soc = bat[1].reshape(n_sims, L)[:, :n]
    cur = bat[2].reshape(n_sims, L)[:, :n]
    pbm = pb.reshape(n_sims, L)[:, :n]
    e_wh = (pbm * cycle.dt_s).sum(axis=1) / J_PER_WH
    out = pd.DataFrame(arrays)
    out["final_soc"] = soc[:, -1]
    out["soc_drop"] = soc0 - soc[:, -1]
    out["battery_energy_wh"] = e_wh
    out["energy_wh_per_km"] = e_wh / (cycle.total_distance_m / 1000)
    out["max_battery_power_w"] = pbm.max(axis=1)
    out["min_battery_power_w"] = pbm.min(axis=1)
    out["max_battery_current_a"] = cur.max(axis=1)
    out["min_battery_current_a"] = cur.min(axis=1)
    return out
