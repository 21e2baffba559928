"""Backward-facing simulation: the vehicle follows the cycle; what does it take?

:func:`simulate` evaluates the CasADi model Functions over the whole cycle at once
(the catalogue's ``step`` unrolled over chunks of intervals, ``mapaccum`` over the chunks
with the SOC carried; no Python loop over time steps) and returns a
:class:`SimulationResult`.

Battery limits: near ``max_soc`` the battery accepts only what fills it to ``max_soc``
(regeneration is cut back, friction brakes take the rest; reported as
``time_at_max_soc_s`` and ``soc_limit_friction_wh``). When the SOC would fall below
``min_soc`` the vehicle cannot go on: the run stops there, the time series ends at the
last complete interval, and the summary says ``depleted`` with ``depleted_at_s`` and
``range_m`` (the time and distance at which the SOC reaches ``min_soc``, interpolated
within the interval).

Time-discretisation (see :mod:`evplan.cycles.cycle`): row ``k ≥ 1`` of the time series
holds interval ``(t_{k-1}, t_k]`` — the interval-mean speed, the backward-difference
acceleration, the powers, and the SOC at its end; row 0 is the initial state. Energies
are ``Σ P_k Δt_k``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from evplan.cycles import DriveCycle
from evplan.errors import BatteryPowerError, InputError
from evplan.io import to_json, write_files
from evplan.kernels import compiled, kernel_path
from evplan.model.equations import (
    BATTERY_OUTPUTS,
    CHUNK,
    STEP_OUTPUTS,
    THERMAL_OUTPUTS,
    ModelFunctions,
    model_functions,
)
from evplan.model.params import (
    SI_PARAMETER_NAMES,
    TABLE_PARAMETERS,
    Vehicle,
    thermal_name,
    thermal_start,
)
from evplan.units import J_PER_WH, m_to_km, radps_to_rpm, w_to_kw
from evplan.validate import did_you_mean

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
    "hvac_wh",
    "battery_loss_wh",
)


#: Below this driven distance the energy per km is not defined (NaN) [m].
MIN_DISTANCE_M = 1e-3

#: Files :meth:`SimulationResult.write` writes.
SIMULATION_FILES: tuple[str, ...] = ("timeseries.csv", "summary.json")


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Result of :func:`simulate`.

    Attributes
    ----------
    vehicle, cycle
        What was simulated (the whole cycle, also when the battery ran out on it).
    timeseries : pandas.DataFrame
        One row per cycle sample up to the end of the run (see module docstring).
    summary : dict
        Scalars: ``final_soc``, ``soc_drop``, ``distance_m`` and ``duration_s`` (driven),
        ``battery_energy_wh`` (net at the terminals), ``energy_wh_per_km``, peak battery
        power and current (``max_``/``min_``), ``trace_miss_steps``, ``depleted``,
        ``depleted_at_s``, ``range_m``, ``time_at_max_soc_s``, ``soc_limit_friction_wh``,
        ``warnings`` (one line each), …
    audit : dict
        Energy audit [Wh]: :data:`AUDIT_PARTS` add up to ``battery_internal_wh``
        (``Σ Voc·I·Δt``); also ``traction_wh`` (positive wheel work), ``regenerated_wh``
        (energy into the battery terminals), ``soc_limit_friction_wh`` (the part of
        ``friction_brake_wh`` the full battery refused) and ``closure_relative_error``.
    trace_misses : pandas.DataFrame
        Rows where the vehicle cannot follow the trace (torque, speed or battery-power
        limit), with the shortfall; empty when it can.
    """

    vehicle: Vehicle
    cycle: DriveCycle
    summary: dict
    audit: dict
    #: the time series as one block: column names, values (rows × columns), flags
    _columns: tuple[str, ...] = field(repr=False)
    _block: np.ndarray = field(repr=False)
    _flags: dict[str, np.ndarray] = field(repr=False)

    @functools.cached_property
    def timeseries(self) -> pd.DataFrame:
        """The time series as a DataFrame (built on first access)."""
        ts = pd.DataFrame(self._block, columns=list(self._columns))
        for name, flag in self._flags.items():
            ts[name] = flag
        return ts

    @functools.cached_property
    def trace_misses(self) -> pd.DataFrame:
        """The rows where the vehicle cannot follow the trace (built on first access)."""
        miss = self._flags["trace_miss"]
        cols = (
            "time_s",
            "speed_mps",
            "torque_shortfall_nm",
            "speed_excess_radps",
            "power_shortfall_w",
        )
        return pd.DataFrame({k: self._block[miss, self._columns.index(k)] for k in cols})

    @property
    def warnings(self) -> list[str]:
        """What a user must know about this run, one line each (also in the summary)."""
        return list(self.summary.get("warnings", []))

    def report(self) -> str:
        """The run's figures, one line each, for the console."""
        s = self.summary
        rows = [
            ("vehicle", s["vehicle"]),
            (
                "cycle",
                s["cycle"] + (" (SURROGATE trace)" if s["cycle_is_surrogate"] else ""),
            ),
            ("distance", f"{m_to_km(s['distance_m']):.3f} km in {s['duration_s']:.0f} s"),
            (
                "SOC",
                f"{s['initial_soc'] * 100:.2f} % -> {s['final_soc'] * 100:.2f} % "
                f"(drop {s['soc_drop'] * 100:.2f} %-points)",
            ),
            (
                "battery energy",
                f"{s['battery_energy_wh']:.1f} Wh, "
                + (
                    f"{s['energy_wh_per_km']:.1f} Wh/km"
                    if np.isfinite(s["energy_wh_per_km"])
                    else "no Wh/km (no distance driven)"
                ),
            ),
            (
                "battery power",
                f"max {w_to_kw(s['max_battery_power_w']):.1f} kW, "
                f"min {w_to_kw(s['min_battery_power_w']):.1f} kW"
                + (" (regen)" if s["min_battery_power_w"] < 0 else " (no regeneration)"),
            ),
            (
                "battery current",
                f"max {s['max_battery_current_a']:.1f} A, min {s['min_battery_current_a']:.1f} A",
            ),
            ("regenerated", f"{self.audit['regenerated_wh']:.1f} Wh"),
            ("trace misses", f"{s['trace_miss_steps']} steps"),
        ]
        if "ambient_temp_c" in s:
            share = s["hvac_energy_wh"] / s["battery_energy_wh"] if s["battery_energy_wh"] else 0
            rows += [
                (
                    "temperatures",
                    f"ambient {s['ambient_temp_c']:.1f} °C; cabin {s['cabin_start_c']:.1f} -> "
                    f"{s['final_cabin_temp_c']:.1f} °C, pack {s['pack_start_c']:.1f} -> "
                    f"{s['final_pack_temp_c']:.1f} °C",
                ),
                (
                    "HVAC",
                    f"{s['hvac_energy_wh']:.1f} Wh ({100 * share:.1f} % of the battery energy), "
                    f"mean {w_to_kw(s['mean_hvac_power_w']):.2f} kW",
                ),
            ]
            if "precondition_grid_energy_wh" in s:
                rows.append(
                    (
                        "preconditioned",
                        f"{s['precondition_min']:g} min at up to {s['precondition_kw']:g} kW: "
                        f"{s['precondition_grid_energy_wh']:.1f} Wh from the grid "
                        "(not the battery)",
                    )
                )
        if s["depleted"]:
            rows.append(
                (
                    "DEPLETED",
                    f"SOC reached {s['min_soc_limit'] * 100:.1f} % at "
                    f"t = {s['depleted_at_s']:.1f} s after {m_to_km(s['range_m']):.3f} km",
                )
            )
        if s["time_at_max_soc_s"] > 0:
            rows.append(
                (
                    "battery full",
                    f"{s['time_at_max_soc_s']:.0f} s at max_soc, "
                    f"{s['soc_limit_friction_wh']:.1f} Wh to the friction brakes",
                )
            )
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)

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
                "notes": list(self.cycle.notes),
                "stats": self.cycle.stats().to_dict(),
            },
        }

    def files(self, extra: dict | None = None) -> dict[str, str]:
        """The result as ``{file name: text}``: ``timeseries.csv`` and ``summary.json``.

        ``extra`` is merged into the JSON document (e.g. forward-simulation digests).
        """
        return {
            "timeseries.csv": self.timeseries.to_csv(index=False),
            "summary.json": to_json({**self.to_json_dict(), **(extra or {})}),
        }

    def write(self, out_dir: str | Path) -> Path:
        """Write ``timeseries.csv`` and ``summary.json`` into ``out_dir`` (created if needed).

        Both files are written together or not at all (see :class:`evplan.io.OutputSet`);
        a file of those names that evplan did not write is never overwritten.
        """
        return write_files(out_dir, SIMULATION_FILES, self.files())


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
class CycleEvaluator:
    """The catalogue's ``step`` over whole cycles: a chunk kernel chained per chunk count.

    Parameters
    ----------
    fns : ModelFunctions
        The vehicle structure's catalogue.
    outputs : tuple of str, optional
        Which :data:`~evplan.model.equations.STEP_OUTPUTS` to return (all by default).
    compile : bool
        Use the compiled kernel when this machine can build one (see
        :mod:`evplan.kernels`); ``False`` for symbolic use (calibration
        differentiates through it).

    Attributes
    ----------
    chunk : int
        Intervals per kernel call (inputs are padded to a multiple, see
        :func:`interval_inputs`).
    path : str
        ``"compiled"`` or ``"interpreted"``.
    """

    def __init__(
        self, fns: ModelFunctions, outputs: tuple[str, ...] | None = None, compile: bool = True
    ):
        self.outputs = outputs or STEP_OUTPUTS
        kernel, path = None, "interpreted"
        if compile and kernel_path() == "compiled":
            looped = fns.looped(outputs, KERNEL_CHUNK)
            (kernel,), path = compiled("sim", [looped])
            if path != "compiled":
                kernel = None
        if kernel is None:
            kernel = fns.chunked(outputs)
        self.kernel, self.path = kernel, path
        self.chunk = kernel.size2_in(1)
        self.n_states = fns.n_states
        self.n_inputs = fns.n_inputs
        self.thermal = "cabin_temp_c" in fns.state_names
        self._cache: dict[tuple[int, int], ca.Function] = {}

    def function(self, n_chunks: int, n_sims: int = 1) -> ca.Function:
        """``(x0, U, p) -> (x_ends, SOC, Y)`` over ``n_chunks`` kernel calls.

        ``x0`` is the state (SOC, then the polarisation voltages of an RC battery; see
        :meth:`initial_state`), ``U`` is ``5 × n_chunks·chunk`` (see
        :func:`interval_inputs`), ``SOC`` the SOC at
        the end of every interval and ``Y`` the outputs, one row each. With
        ``n_sims > 1`` every input holds ``n_sims`` runs side by side (``p`` one column
        per run) and the runs are mapped.
        """
        key = (n_chunks, n_sims)
        f = self._cache.get(key)
        if f is None:
            acc = self.kernel.mapaccum(n_chunks)
            L = n_chunks * self.chunk
            x0, U = ca.MX.sym("x0", self.n_states), ca.MX.sym("U", self.n_inputs, L)
            p = ca.MX.sym("p", self.kernel.size1_in(2))
            out = acc(x0, U, ca.repmat(p, 1, n_chunks))
            f = ca.Function("cycle", [x0, U, p], [out[0][:, -1], out[1], out[2]])
            if n_sims > 1:
                f = f.map(n_sims)
            self._cache[key] = f
        return f

    def initial_state(
        self, soc0: ArrayLike, P: np.ndarray | None = None, temps_c: ArrayLike | None = None
    ) -> np.ndarray:
        """The state at the start of runs from ``soc0`` (one per column): the battery at
        rest, its polarisation voltages zero; with a thermal model the cabin and pack
        temperatures ``temps_c`` (2 × runs, or 2) [°C], by default the ambient temperature
        of each run's parameters ``P`` (a soaked car)."""
        soc0 = np.atleast_1d(np.asarray(soc0, dtype=float))
        x = np.vstack([soc0, np.zeros((self.n_states - 1, soc0.size))])
        if self.thermal:
            if temps_c is None:
                if P is None:
                    raise ValueError("a thermal model needs P or temps_c for its start")
                amb = np.asarray(P, float).reshape(-1, soc0.size)[AMBIENT_INDEX]
                temps_c = np.vstack([amb, amb])
            x[-2:] = np.asarray(temps_c, float).reshape(2, -1)
        return x

    def inputs(self, cycle: DriveCycle) -> tuple[int, int, np.ndarray]:
        """:func:`interval_inputs` for this evaluator's chunk."""
        return interval_inputs(cycle, self.chunk)


_EVALUATORS: dict[tuple, CycleEvaluator] = {}
#: Intervals per call of a compiled simulation kernel (a C loop).
KERNEL_CHUNK = 256


def cycle_evaluator(
    vehicle: Vehicle,
    outputs: tuple[str, ...] | None = None,
    *,
    compile: bool = True,
    hvac_control: bool = False,
) -> CycleEvaluator:
    """The (cached) :class:`CycleEvaluator` for a vehicle's structure (``hvac_control``:
    the cabin's HVAC heat given per interval, see :func:`simulate`)."""
    key = (
        vehicle.structure_key(),
        outputs,
        compile and kernel_path() == "compiled",
        hvac_control,
    )
    ev = _EVALUATORS.get(key)
    if ev is None:
        fns = model_functions(vehicle, hvac_control=hvac_control)
        ev = _EVALUATORS[key] = CycleEvaluator(fns, outputs, compile)
    return ev


def evaluate(fn: ca.Function, *args: ArrayLike) -> list[np.ndarray]:
    """Evaluate a dense numeric ``casadi.Function`` on numpy arrays without copies.

    Passing numpy arrays through CasADi's Python call converts them element by element
    (about 0.1 µs per number, more than the model costs); the buffer interface hands the
    memory over directly. The buffer and the sizes are kept per Function.
    """
    entry = _BUFFERS.get(id(fn))
    if entry is None or entry[0] is not fn:
        buf, run = fn.buffer()
        n_in = [fn.nnz_in(i) for i in range(fn.n_in())]
        outs = [(fn.nnz_out(i), fn.size_out(i)) for i in range(fn.n_out())]
        entry = _BUFFERS[id(fn)] = (fn, buf, run, n_in, outs)
    _, buf, run, n_in, outs = entry
    if len(args) != len(n_in):
        raise TypeError(f"{fn.name()} takes {len(n_in)} inputs, got {len(args)}")
    keep = []
    for i, a in enumerate(args):
        arr = np.ascontiguousarray(np.asarray(a, dtype=float).ravel(order="F"))
        if arr.size != n_in[i]:
            raise ValueError(
                f"{fn.name()} input {fn.name_in(i)}: expected {fn.size_in(i)}, got {np.shape(a)}"
            )
        keep.append(arr)
        buf.set_arg(i, memoryview(arr))
    res = []
    for i, (nnz, _) in enumerate(outs):
        r = np.empty(nnz)
        buf.set_res(i, memoryview(r))
        res.append(r)
    run()
    return [r.reshape(size, order="F") for r, (_, size) in zip(res, outs, strict=True)]


_BUFFERS: dict[int, tuple] = {}


def interval_inputs(cycle: DriveCycle, chunk: int = CHUNK) -> tuple[int, int, np.ndarray]:
    """Per-interval model inputs of a cycle, stacked and padded to whole chunks.

    Returns
    -------
    n, n_chunks, U
        Interval count, chunk count and the ``5 × n_chunks·chunk`` inputs: interval-mean
        speed [m/s], backward-difference acceleration [m/s²], the interval's grade
        (:attr:`DriveCycle.interval_grade`), mean head wind [m/s] and duration [s]
        (padding: at rest for 0 s, which changes nothing).
    """
    n = cycle.n_samples - 1
    n_chunks = max(1, math.ceil(n / chunk))
    U = np.zeros((5, n_chunks * chunk))
    U[0, :n] = cycle.interval_speed_mps
    U[1, :n] = cycle.acceleration_mps2[1:]
    U[2, :n] = cycle.interval_grade
    U[3, :n] = cycle.interval_wind_speed_mps
    U[4, :n] = cycle.dt_s
    return n, n_chunks, U


def check_inputs(vehicle: object, cycle: object) -> tuple[Vehicle, DriveCycle]:
    """The vehicle and the cycle, loaded where given by name or path (a packaged name, a
    TOML or CSV file); an :class:`InputError` for anything else."""
    from evplan.cycles import load_cycle
    from evplan.model.params import load_vehicle

    if isinstance(vehicle, str | Path):
        vehicle = load_vehicle(vehicle)
    if isinstance(cycle, str | Path):
        cycle = load_cycle(cycle)
    if not isinstance(vehicle, Vehicle):
        raise InputError(
            f"vehicle must be an evplan Vehicle (see evplan.load_vehicle), got "
            f"{type(vehicle).__name__}",
            source="vehicle",
        )
    if not isinstance(cycle, DriveCycle):
        raise InputError(
            f"cycle must be an evplan DriveCycle (see evplan.load_cycle), got "
            f"{type(cycle).__name__}",
            source="cycle",
        )
    return vehicle, cycle


def start_soc(vehicle: Vehicle, initial_soc: float | None) -> float:
    """The start SOC: ``initial_soc``, or the vehicle's; within ``[min_soc, max_soc]``."""
    b = vehicle.battery
    if initial_soc is None:
        return b.initial_soc
    from evplan.validate import is_number

    if not is_number(initial_soc):  # not a string, a bool or an array
        raise InputError(f"must be a number, got {initial_soc!r}", source="initial_soc")
    soc0 = float(initial_soc)
    if not b.min_soc <= soc0 <= b.max_soc:
        raise InputError(
            f"{soc0:g} is outside the battery's [min_soc, max_soc] = [{b.min_soc:g}, "
            f"{b.max_soc:g}]",
            source="initial_soc",
        )
    return soc0


def depletion_point(
    cycle: DriveCycle, soc0: float, soc: np.ndarray, min_soc: float
) -> tuple[int, float, float] | None:
    """Where the SOC first falls below ``min_soc``, interpolated within its interval.

    Parameters
    ----------
    cycle : DriveCycle
    soc0 : float
        SOC at the start.
    soc : numpy.ndarray
        SOC at the end of each interval.
    min_soc : float

    Returns
    -------
    (k, time_s, distance_m) or None
        ``k`` the number of complete intervals before the limit is reached (the run keeps
        intervals ``0 … k-1``); the time [s] and distance [m] at which the SOC reaches
        ``min_soc``, assuming the SOC falls linearly within the interval and the
        acceleration is constant.
    """
    below = np.flatnonzero(soc < min_soc)
    if below.size == 0:
        return None
    k = int(below[0])
    prev = soc0 if k == 0 else float(soc[k - 1])
    frac = float(np.clip((prev - min_soc) / max(prev - float(soc[k]), 1e-300), 0.0, 1.0))
    tau = frac * float(cycle.dt_s[k])
    v0 = float(cycle.speed_mps[k])
    acc = float(cycle.acceleration_mps2[k + 1])
    return (
        k,
        float(cycle.time_s[k]) + tau,
        float(cycle.distance_m[k]) + v0 * tau + 0.5 * acc * tau**2,
    )


#: Where the ambient temperature sits in the parameter vector ``p``.
AMBIENT_INDEX = SI_PARAMETER_NAMES.index("environment.ambient_temp_c")


def weather(
    vehicle: Vehicle,
    ambient_temp_c: float | None = None,
    cabin_start_c: float | None = None,
    pack_start_c: float | None = None,
    precondition_min: float | None = None,
    precondition_kw: float | None = None,
) -> tuple[Vehicle, np.ndarray | None]:
    """The vehicle at an ambient temperature and start temperatures (set on it, as its
    start SOC is), and the cabin and pack temperatures at the start [°C] (``None``
    without a thermal model).

    Parameters
    ----------
    ambient_temp_c : float, optional
        Ambient temperature [°C] (default: the vehicle's ``environment.ambient_temp_c``).
    cabin_start_c, pack_start_c : float, optional
        Temperatures at the start [°C] (default: the ambient, a soaked car).
    precondition_min, precondition_kw : float, optional
        Plugged in before departure: the HVAC heats (or cools) cabin and pack from the
        grid for this long [min] at up to this power [kW] (see :func:`precondition`); the
        start temperatures are where that leaves them.

    Raises
    ------
    InputError
        A temperature given for a vehicle without a thermal model, or out of range.
    """
    given = {
        "ambient_temp_c": ambient_temp_c,
        "cabin_start_c": cabin_start_c,
        "pack_start_c": pack_start_c,
    }
    for key, x in given.items():
        if x is None:
            continue
        if not vehicle.thermal:
            raise InputError(
                f"{vehicle.name} has no thermal model, so a temperature changes nothing: add "
                "[cabin], [hvac] and [battery_thermal] tables to its file (empty tables take "
                "FASTSim's Bolt values), or use a packaged thermal vehicle "
                "(e.g. fastsim_chevrolet_bolt_ev_2020_thermal)",
                source=key,
            )
        from evplan.validate import is_number

        if not is_number(x):  # not a string, a bool or an array
            raise InputError(f"must be a number [°C], got {x!r}", source=key)
        val = float(x)
        if not -50.0 <= val <= 60.0:
            raise InputError(f"{val:g} °C is outside [-50, 60] °C", source=key)
    changes = {
        name: float(x)
        for name, x in (
            ("environment.ambient_temp_c", ambient_temp_c),
            ("cabin.initial_temp_c", cabin_start_c),
            ("battery_thermal.initial_temp_c", pack_start_c),
        )
        if x is not None
    }
    if changes:
        vehicle = vehicle.replace(**changes)
    if (precondition_min is None) != (precondition_kw is None):
        raise InputError(
            "preconditioning needs both its time [min] and its grid power [kW]",
            source="precondition_min" if precondition_min is None else "precondition_kw",
        )
    if precondition_min is not None:
        if not vehicle.thermal:
            raise InputError(
                f"{vehicle.name} has no thermal model: preconditioning needs [cabin], [hvac] "
                "and [battery_thermal]",
                source="precondition_min",
            )
        vehicle = precondition(vehicle, precondition_min, precondition_kw)
    if not vehicle.thermal:
        return vehicle, None
    return vehicle, np.array(thermal_start(vehicle))


#: Longest preconditioning [min] and its largest grid power [kW].
MAX_PRECONDITION_MIN, MAX_PRECONDITION_KW = 240.0, 50.0


def precondition(vehicle: Vehicle, minutes: float, power_kw: float) -> Vehicle:
    """The vehicle after ``minutes`` plugged in and parked, its HVAC driven by its
    thermostat from the grid at up to ``power_kw`` in all (the cabin first, the pack's
    conditioning with what is left): the start temperatures it leaves, and in
    ``meta["precondition"]`` what it took from the grid.

    The run is the catalogue's own parked simulation with the grid as the supply: no
    auxiliary load (the car is asleep) and no battery loss heating the pack; the SOC it
    would draw is not the battery's (the grid's energy is reported apart).
    """
    for key, x, hi in (
        ("precondition_min", minutes, MAX_PRECONDITION_MIN),
        ("precondition_kw", power_kw, MAX_PRECONDITION_KW),
    ):
        if isinstance(x, bool) or not isinstance(x, int | float) or not 0 < x <= hi:
            raise InputError(f"must be a number in (0, {hi:g}], got {x!r}", source=key)
    grid_w = float(power_kw) * 1000.0
    h = vehicle.hvac
    cab_w = min(h.max_electrical_power_w, grid_w)
    pack_w = min(h.pack_max_electrical_power_w, grid_w - cab_w)
    plugged = vehicle.replace(
        **{
            "hvac.max_electrical_power_w": cab_w,
            "hvac.pack_max_electrical_power_w": pack_w,
            "auxiliaries.power_w": 0.0,
            # the grid as the supply: no loss heating the pack, and a store that never
            # runs out (the vehicle's own SOC is not drawn on)
            "battery.cell_resistance_ohm": 1e-12,
            "battery.cells_in_parallel": 100.0,
            "battery.cell_capacity_ah": 500.0,
            "battery.min_soc": 0.0,
            "battery.initial_soc": vehicle.battery.max_soc,
        }
    )
    t = np.arange(0.0, float(minutes) * 60.0 + 0.5, 1.0)
    parked = DriveCycle(name="preconditioning", time_s=t, speed_mps=np.zeros_like(t))
    s = simulate(plugged, parked).summary
    info = {
        "minutes": float(minutes),
        "power_kw": float(power_kw),
        "grid_energy_wh": s["hvac_energy_wh"],
        "cabin_c": s["final_cabin_temp_c"],
        "pack_c": s["final_pack_temp_c"],
    }
    out = vehicle.replace(
        **{
            "cabin.initial_temp_c": info["cabin_c"],
            "battery_thermal.initial_temp_c": info["pack_c"],
        }
    )
    return dataclasses.replace(out, meta={**vehicle.meta, "precondition": info})


def simulate(
    vehicle: Vehicle,
    cycle: DriveCycle,
    *,
    initial_soc: float | None = None,
    ambient_temp_c: float | None = None,
    cabin_start_c: float | None = None,
    pack_start_c: float | None = None,
    hvac_cabin_heat_w: ArrayLike | None = None,
    precondition_min: float | None = None,
    precondition_kw: float | None = None,
) -> SimulationResult:
    """Simulate ``vehicle`` following ``cycle`` exactly (backward-facing).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (see :func:`evplan.load_vehicle`).
    cycle : DriveCycle
        The speed trace (see :func:`evplan.load_cycle`).
    initial_soc : float, optional
        SOC at the start [-], within ``[min_soc, max_soc]``; default
        ``vehicle.battery.initial_soc``.
    ambient_temp_c, cabin_start_c, pack_start_c : float, optional
        With a thermal model: the ambient temperature [°C] (default the vehicle's
        ``environment.ambient_temp_c``) and the cabin and pack temperatures at the start
        (default: the ambient, a soaked car); see :func:`weather`.
    hvac_cabin_heat_w : array_like, optional
        The HVAC's heat into the cabin per interval [W] (+ heating, − cooling; e.g. a
        plan's), in place of the thermostat; the pack's conditioning stays automatic.
    precondition_min, precondition_kw : float, optional
        Preconditioning from the grid before departure (see :func:`weather`); its grid
        energy is in the summary (``precondition_grid_energy_wh``), not the battery's.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InputError
        Arguments of the wrong type, an initial SOC outside the battery's limits, or a
        temperature for a vehicle without a thermal model.
    BatteryPowerError
        If at some step the demanded battery power exceeds ``Voc²/(4R)``, the most the
        battery can deliver; the message names the time step.

    Notes
    -----
    Where the motor cannot deliver the torque or speed the trace demands, or the
    battery power exceeds its discharge limit, the demanded values are kept (the power
    shown is what following the trace *would* take) and the steps are listed in
    ``trace_misses`` and counted in ``summary["trace_miss_steps"]``. The SOC never
    leaves ``[min_soc, max_soc]``: see the module docstring.
    """
    vehicle, cycle = check_inputs(vehicle, cycle)
    soc0 = start_soc(vehicle, initial_soc)
    vehicle, temps = weather(
        vehicle, ambient_temp_c, cabin_start_c, pack_start_c, precondition_min, precondition_kw
    )
    n = cycle.n_samples - 1
    if hvac_cabin_heat_w is not None:
        hvac_cabin_heat_w = _hvac_schedule(vehicle, hvac_cabin_heat_w, n)
    ev = cycle_evaluator(vehicle, hvac_control=hvac_cabin_heat_w is not None)
    p = vehicle.parameter_vector()
    block = np.zeros((n + 1, len(TIMESERIES_COLUMNS)))  # the time series, filled in place
    off = len(_HEAD)
    soc_view, y_view = block[1:, -1][None, :], block[1:, off:-1].T[None, :, :]
    t0 = None if temps is None else temps[:, None]
    run_kernel(ev, cycle, np.array([soc0]), p[:, None], soc_view, y_view, t0, hvac_cabin_heat_w)
    return _assemble(vehicle, cycle, soc0, block, p, ev.path, temps)


def _hvac_schedule(vehicle: Vehicle, q, n: int) -> np.ndarray:
    """A cabin HVAC heat schedule checked: a thermal vehicle, one finite value per
    interval [W]."""
    if not vehicle.thermal:
        raise InputError(
            f"{vehicle.name} has no thermal model: an HVAC schedule needs [cabin], [hvac] and "
            "[battery_thermal]",
            source="hvac_cabin_heat_w",
        )
    try:
        q = np.asarray(q, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(
            f"expected {n} numbers (one per interval of the cycle) [W]", source="hvac_cabin_heat_w"
        ) from None
    if q.size != n:
        raise InputError(
            f"expected {n} values (one per interval of the cycle) [W], got {q.size}",
            source="hvac_cabin_heat_w",
        )
    bad = np.flatnonzero(~np.isfinite(q))
    if bad.size:
        raise InputError(
            f"interval {bad[0]}: {q[bad[0]]:g} is not a finite heat [W] ({bad.size} such)",
            source="hvac_cabin_heat_w",
        )
    q_max = vehicle.hvac.max_thermal_power_w
    over = np.flatnonzero(np.abs(q) > q_max * (1 + 1e-6) + 1.0)
    if over.size:
        raise InputError(
            f"interval {over[0]}: {q[over[0]]:g} W is beyond the HVAC's "
            f"{q_max:g} W (hvac.max_thermal_power_w; + heating, − cooling; {over.size} such)",
            source="hvac_cabin_heat_w",
        )
    return q


#: Intervals per kernel call sequence: long traces run in pieces of this many chunks, so
#: memory stays bounded (the outputs are written into the result as each piece ends).
MAX_CHUNKS_PER_CALL = 64


def run_kernel(
    ev: CycleEvaluator,
    cycle: DriveCycle,
    soc0: np.ndarray,
    P: np.ndarray,
    soc_out: np.ndarray,
    y_out: np.ndarray,
    temps_c: np.ndarray | None = None,
    extra: np.ndarray | None = None,
) -> None:
    """Run ``ev`` over ``cycle`` for ``S`` parameter columns, writing into the outputs.

    Parameters
    ----------
    soc0 : (S,) array
        Start SOC per run.
    P : (n_p, S) array
        Parameter vector per run.
    soc_out : (S, n) array (may be a view)
        Receives the SOC at the end of every interval.
    y_out : (S, m, n) array (may be a view)
        Receives the outputs (``m`` rows of ``ev.outputs``), per run.
    temps_c : (2, S) array, optional
        Cabin and pack temperatures at the start [°C] (a thermal model; default: each
        run's ambient temperature).
    extra : (n,) array, optional
        The per-interval input after the trace's five (an evaluator with
        ``hvac_control``: the cabin's HVAC heat [W]).
    """
    n = cycle.n_samples - 1
    S = soc0.size
    _, _, U = ev.inputs(cycle)
    if ev.n_inputs > U.shape[0]:
        row = np.zeros((1, U.shape[1]))
        row[0, :n] = np.asarray(extra, float)
        U = np.vstack([U, row])
    piece = MAX_CHUNKS_PER_CALL * ev.chunk
    x = ev.initial_state(soc0, P, temps_c)
    if soc_out.shape != (S, n) or y_out.shape != (S, len(ev.outputs), n):
        raise ValueError(f"output shapes {soc_out.shape}, {y_out.shape} do not fit {S} x {n}")
    for a in range(0, max(n, 1), piece):
        b = min(a + piece, n)
        nc = max(1, -(-(b - a) // ev.chunk))
        L = nc * ev.chunk
        Ua = U[:, a : a + L]
        if Ua.shape[1] < L:
            Ua = np.pad(Ua, ((0, 0), (0, L - Ua.shape[1])))
        fn = ev.function(nc, S)
        # (padding is at rest for 0 s: the end state is the last real interval's)
        x, socs, Y = evaluate(fn, x, np.tile(Ua, (1, S)), P)
        x = x.reshape(ev.n_states, S)
        socs = socs.reshape(S, L)
        Y = Y.reshape(len(ev.outputs), S, L)
        soc_out[:, a:b] = socs[:, : b - a]
        y_out[:, :, a:b] = Y[:, :, : b - a].transpose(1, 0, 2)


#: The first columns of ``SimulationResult.timeseries``: the trace (row k: interval k).
_HEAD = (
    "time_s",
    "speed_mps",
    "interval_speed_mps",
    "acceleration_mps2",
    "distance_m",
    "grade",
    "wind_speed_mps",
)
#: Columns of ``SimulationResult.timeseries`` before the two flags.
TIMESERIES_COLUMNS: tuple[str, ...] = (*_HEAD, *STEP_OUTPUTS, "soc")


#: Kernel outputs every run's figures are computed from (:func:`run_figures`).
FIGURE_SIGNALS = (
    "battery_power_w",
    "battery_current_a",
    "battery_max_power_w",
    "torque_shortfall_nm",
    "speed_excess_radps",
    "power_shortfall_w",
    "soc_limit_brake_power_w",
    "hvac_power_w",
)


def run_figures(
    cycle: DriveCycle, soc0: np.ndarray, min_soc: np.ndarray, soc: np.ndarray, sig: dict
) -> dict[str, np.ndarray]:
    """The figures of ``S`` runs of one cycle, from their kernel outputs: what
    :func:`simulate` and :func:`simulate_batch` both report, computed once.

    Parameters
    ----------
    cycle : DriveCycle
    soc0, min_soc : (S,) arrays
        Start SOC and depletion limit per run.
    soc : (S, n) array
        SOC at the end of every interval.
    sig : dict of str to (S, n) arrays
        At least :data:`FIGURE_SIGNALS`.

    Returns
    -------
    dict of str to (S,) arrays
        ``intervals`` (complete intervals before depletion), ``depleted``,
        ``depleted_at_s``, ``range_m`` (NaN when not depleted), ``final_soc``,
        ``soc_drop``, ``distance_m``, ``battery_energy_wh``, ``energy_wh_per_km``,
        ``max_/min_battery_power_w``, ``max_/min_battery_current_a``,
        ``trace_miss_steps``, ``time_at_max_soc_s``, ``soc_limit_friction_wh``,
        ``first_overload`` (the first interval whose demanded power exceeds ``Voc²/4R``,
        −1 if none).
    """
    S, n = soc.shape
    below = soc < min_soc[:, None]
    depleted = below.any(axis=1)
    n_ok = np.where(depleted, below.argmax(axis=1), n)
    valid = np.arange(n)[None, :] < n_ok[:, None]
    dts = cycle.dt_s[None, :]

    def masked(x, fill):
        return np.where(valid, x, fill)

    def energy(x):
        return (masked(x, 0.0) * dts).sum(axis=1) / J_PER_WH

    points = [
        depletion_point(cycle, soc0[i], soc[i], min_soc[i]) if depleted[i] else None
        for i in range(S)
    ]
    dist = np.append(cycle.distance_m, 0.0)[n_ok]
    e_wh = energy(sig["battery_power_w"])
    final = np.where(n_ok > 0, soc[np.arange(S), np.maximum(n_ok - 1, 0)], soc0)
    pb, cur = sig["battery_power_w"], sig["battery_current_a"]
    miss = (
        (sig["torque_shortfall_nm"] > 1e-9)
        | (sig["speed_excess_radps"] > 1e-9)
        | (sig["power_shortfall_w"] > 1e-9)
    )
    over = ((pb - sig["battery_max_power_w"]) > 0) & valid
    with np.errstate(all="ignore"):
        per_km = np.where(dist > MIN_DISTANCE_M, e_wh / m_to_km(dist), np.nan)
    return {
        "intervals": n_ok,
        "depleted": depleted,
        "depleted_at_s": np.array([np.nan if q is None else q[1] for q in points]),
        "range_m": np.array([np.nan if q is None else q[2] for q in points]),
        "final_soc": final,
        "soc_drop": soc0 - final,
        "distance_m": dist,
        "battery_energy_wh": e_wh,
        "energy_wh_per_km": per_km,
        "max_battery_power_w": masked(pb, -np.inf).max(axis=1, initial=-np.inf),
        "min_battery_power_w": masked(pb, np.inf).min(axis=1, initial=np.inf),
        "max_battery_current_a": masked(cur, -np.inf).max(axis=1, initial=-np.inf),
        "min_battery_current_a": masked(cur, np.inf).min(axis=1, initial=np.inf),
        "trace_miss_steps": (miss & valid).sum(axis=1),
        "time_at_max_soc_s": ((sig["soc_limit_brake_power_w"] > 1e-9) & valid) @ cycle.dt_s,
        "hvac_energy_wh": energy(sig["hvac_power_w"]) if "hvac_power_w" in sig else 0.0 * e_wh,
        "soc_limit_friction_wh": energy(sig["soc_limit_brake_power_w"]),
        "first_overload": np.where(over.any(axis=1), over.argmax(axis=1), -1),
    }


def _assemble(vehicle, cycle, soc0, block, p, kernels: str, temps=None) -> SimulationResult:
    """The result of a run from its time-series ``block`` (kernel outputs filled in)."""
    b = vehicle.battery
    off = len(_HEAD)
    Y_all = block[1:, off:-1]
    sig = {k: Y_all[:, STEP_OUTPUTS.index(k)][None, :] for k in FIGURE_SIGNALS}
    fig = {
        k: v[0]
        for k, v in run_figures(
            cycle, np.array([soc0]), np.array([b.min_soc]), block[1:, -1][None, :], sig
        ).items()
    }
    n = int(fig["intervals"])
    block = block[: n + 1]
    Y = block[1:, off:-1].T
    vals = {k: Y[i] for i, k in enumerate(STEP_OUTPUTS)}
    soc = block[1:, -1]
    t = cycle.time_s[: n + 1]
    if fig["first_overload"] >= 0:
        k = int(fig["first_overload"])
        raise BatteryPowerError(
            f"cycle {cycle.name!r}, step {k + 1} (t = {t[k + 1]:g} s): the demanded battery "
            f"power {w_to_kw(vals['battery_power_w'][k]):.1f} kW exceeds the most this battery "
            f"can deliver at SOC {soc[k - 1] if k else soc0:.3f}, "
            f"Voc²/4R = {w_to_kw(vals['battery_max_power_w'][k]):.1f} kW. Use a battery with "
            "more cells or lower resistance, or a gentler cycle"
        )
    _fill_trace(block, cycle, n, soc0, vehicle, p)
    miss = np.zeros(n + 1, dtype=bool)
    miss[1:] = (
        (vals["torque_shortfall_nm"] > 1e-9)
        | (vals["speed_excess_radps"] > 1e-9)
        | (vals["power_shortfall_w"] > 1e-9)
    )
    at_max = np.zeros(n + 1, dtype=bool)
    at_max[1:] = vals["soc_limit_brake_power_w"] > 1e-9
    audit = _audit(vals, cycle.dt_s[:n])
    v_term = block[:, TIMESERIES_COLUMNS.index("terminal_voltage_v")]

    def peak(x, f):
        return float(f(x)) if x.size else 0.0

    summary = {
        "vehicle": vehicle.name,
        "cycle": cycle.name,
        "cycle_is_surrogate": cycle.surrogate,
        "duration_s": float(t[-1] - t[0]),
        "distance_m": float(fig["distance_m"]),
        "cycle_duration_s": cycle.duration_s,
        "cycle_distance_m": cycle.total_distance_m,
        "completed": not fig["depleted"],
        "initial_soc": soc0,
        "final_soc": float(fig["final_soc"]),
        "soc_drop": float(fig["soc_drop"]),
        "min_soc_limit": b.min_soc,
        "max_soc_limit": b.max_soc,
        "depleted": bool(fig["depleted"]),
        "depleted_at_s": float(fig["depleted_at_s"]) if fig["depleted"] else None,
        "range_m": float(fig["range_m"]) if fig["depleted"] else None,
        "battery_energy_wh": float(fig["battery_energy_wh"]),
        "energy_wh_per_km": float(fig["energy_wh_per_km"]),
        **{
            k: float(fig[k]) if n else 0.0
            for k in (
                "max_battery_power_w",
                "min_battery_power_w",
                "max_battery_current_a",
                "min_battery_current_a",
            )
        },
        "min_terminal_voltage_v": float(v_term.min()),
        "max_terminal_voltage_v": float(v_term.max()),
        "max_motor_torque_nm": peak(vals["motor_torque_nm"], np.max),
        "max_motor_speed_rpm": radps_to_rpm(peak(vals["motor_speed_radps"], np.max)),
        "max_soc": float(max(soc.max(initial=soc0), soc0)),
        "min_soc": float(min(soc.min(initial=soc0), soc0)),
        "time_at_max_soc_s": float(fig["time_at_max_soc_s"]),
        "soc_limit_friction_wh": float(fig["soc_limit_friction_wh"]),
        "trace_miss_steps": int(fig["trace_miss_steps"]),
        "kernels": kernels,
    }
    columns = TIMESERIES_COLUMNS
    if temps is not None:  # the thermal figures; row 0: the start temperatures
        block[0, columns.index("ambient_temp_c")] = vehicle.environment.ambient_temp_c
        block[0, columns.index("cabin_temp_c")] = temps[0]
        block[0, columns.index("pack_temp_c")] = temps[1]
        block[0, columns.index("hvac_heating_cop")] = np.nan  # no interval yet
        summary.update(thermal_summary(vehicle, temps, vals, cycle.dt_s[:n]))
    else:  # no thermal model: no thermal columns
        keep = [i for i, c in enumerate(columns) if c not in THERMAL_OUTPUTS]
        block, columns = block[:, keep], tuple(columns[i] for i in keep)
    first_miss = float(t[np.argmax(miss)]) if miss.any() else None
    summary["warnings"] = _warnings(summary, first_miss)
    flags = {"trace_miss": miss, "at_max_soc": at_max}
    return SimulationResult(vehicle, cycle, summary, audit, columns, block, flags)


def thermal_summary(vehicle: Vehicle, temps: np.ndarray, vals: dict, dt: np.ndarray) -> dict:
    """The thermal figures of a run: temperatures at the start and end [°C], the HVAC's
    electrical energy [Wh] and mean power [W], and the heat balances' closure (heat in
    minus heat out against ``C ΔT``, relative to the heat that flowed)."""
    cab, pack = vals["cabin_temp_c"], vals["pack_temp_c"]
    e = {k: float(vals[k] @ dt) for k in THERMAL_OUTPUTS if k.endswith("_w")}
    t_total = float(dt.sum())
    c_cab = vehicle.cabin.heat_capacity_j_per_k
    c_pack = vehicle.battery_thermal.heat_capacity_j_per_k
    end_c = float(cab[-1]) if cab.size else float(temps[0])
    end_p = float(pack[-1]) if pack.size else float(temps[1])
    cab_in = (
        e["cabin_hvac_heat_w"]
        + e["cabin_ambient_heat_w"]
        + e["cabin_solar_heat_w"]
        - e["cabin_to_pack_heat_w"]
    )
    pack_in = (
        e["pack_hvac_heat_w"]
        + e["pack_loss_heat_w"]
        + e["cabin_to_pack_heat_w"]
        + e["pack_ambient_heat_w"]
    )

    def closure(q_in, c, d_t, flows):
        # relative to the heat that flowed (a cabin held at one temperature has C·ΔT ≈ 0)
        through = sum(float(np.abs(vals[k]) @ dt) for k in flows)
        return abs(q_in - c * d_t) / max(through, abs(c * d_t), 1e-9)

    pre = vehicle.meta.get("precondition")
    return {
        **(
            {
                "precondition_min": pre["minutes"],
                "precondition_kw": pre["power_kw"],
                "precondition_grid_energy_wh": pre["grid_energy_wh"],
            }
            if pre
            else {}
        ),
        "ambient_temp_c": vehicle.environment.ambient_temp_c,
        "cabin_start_c": float(temps[0]),
        "pack_start_c": float(temps[1]),
        "final_cabin_temp_c": end_c,
        "final_pack_temp_c": end_p,
        "min_pack_temp_c": float(min(pack.min(initial=temps[1]), temps[1])),
        "max_pack_temp_c": float(max(pack.max(initial=temps[1]), temps[1])),
        "hvac_energy_wh": e["hvac_power_w"] / J_PER_WH,
        "mean_hvac_power_w": e["hvac_power_w"] / t_total if t_total > 0 else 0.0,
        "cabin_heat_closure": closure(
            cab_in,
            c_cab,
            end_c - float(temps[0]),
            (
                "cabin_hvac_heat_w",
                "cabin_ambient_heat_w",
                "cabin_solar_heat_w",
                "cabin_to_pack_heat_w",
            ),
        ),
        "pack_heat_closure": closure(
            pack_in,
            c_pack,
            end_p - float(temps[1]),
            ("pack_hvac_heat_w", "pack_loss_heat_w", "cabin_to_pack_heat_w", "pack_ambient_heat_w"),
        ),
    }


def _fill_trace(block: np.ndarray, cycle: DriveCycle, n: int, soc0: float, vehicle, p) -> None:
    """The trace columns of the time series; row 0 is the initial state (at rest, the
    battery at open circuit)."""
    columns = TIMESERIES_COLUMNS
    head = (
        cycle.time_s[: n + 1],
        cycle.speed_mps[: n + 1],
        cycle.interval_speed_mps[:n],
        cycle.acceleration_mps2[: n + 1],
        cycle.distance_m[: n + 1],
        cycle.interval_grade[:n],
        cycle.interval_wind_speed_mps[:n],
    )
    for j, x in enumerate(head):
        block[n + 1 - x.size :, j] = x
    if n:
        block[0, columns.index("grade")] = cycle.interval_grade[0]
    block[0, -1] = soc0
    first = model_functions(vehicle).battery(soc0, 0.0, p)
    for name in ("ocv_v", "terminal_voltage_v", "battery_max_power_w"):
        block[0, columns.index(name)] = float(first[BATTERY_OUTPUTS.index(name)])


def _audit(vals: dict[str, np.ndarray], dt: np.ndarray) -> dict[str, float]:
    """The energy audit [Wh] of a run: :data:`AUDIT_PARTS` add up to the battery's
    internal energy ``Σ Voc·I·Δt`` (``closure_relative_error`` says how closely)."""

    def energy(x):
        return float(x @ dt / J_PER_WH)

    audit = {
        "traction_wh": energy(np.maximum(vals["wheel_power_w"], 0)),
        "aero_wh": energy(vals["aero_power_w"]),
        "rolling_wh": energy(vals["rolling_power_w"]),
        "grade_wh": energy(vals["grade_power_w"]),
        "inertia_wh": energy(vals["inertia_power_w"]),
        "friction_brake_wh": energy(vals["friction_brake_power_w"]),
        "driveline_loss_wh": energy(vals["driveline_loss_w"]),
        "motor_loss_wh": energy(vals["motor_loss_w"]),
        "auxiliaries_wh": energy(vals["aux_power_w"]),
        "hvac_wh": energy(vals["hvac_power_w"]),
        "battery_loss_wh": energy(vals["battery_loss_w"]),
        "regenerated_wh": energy(np.maximum(-vals["battery_power_w"], 0)),
        "soc_limit_friction_wh": energy(vals["soc_limit_brake_power_w"]),
        "battery_terminal_wh": energy(vals["battery_power_w"]),
        "battery_internal_wh": energy(vals["ocv_v"] * vals["battery_current_a"]),
    }
    parts = sum(audit[k] for k in AUDIT_PARTS)
    total = audit["battery_internal_wh"]
    audit["closure_relative_error"] = abs(parts - total) / max(abs(total), 1e-12)
    return audit


def _warnings(s: dict, first_miss_s: float | None) -> list[str]:
    out = []
    if s["depleted"]:
        out.append(
            f"battery depleted: SOC reached min_soc {s['min_soc_limit']:g} at "
            f"t = {s['depleted_at_s']:.1f} s after {m_to_km(s['range_m']):.3f} km of the "
            f"{m_to_km(s['cycle_distance_m']):.3f} km cycle; the run stops there"
        )
    if s["trace_miss_steps"]:
        out.append(
            f"the vehicle cannot follow the trace at {s['trace_miss_steps']} steps (first at "
            f"t = {first_miss_s:g} s); see trace_miss in its time series (timeseries.csv "
            "of evplan simulate)"
        )
    if s["time_at_max_soc_s"] > 0:
        out.append(
            f"battery full (max_soc {s['max_soc_limit']:g}) for {s['time_at_max_soc_s']:.0f} s:"
            f" regeneration cut back, {s['soc_limit_friction_wh']:.1f} Wh went to the "
            "friction brakes instead"
        )
    return out


# ------------------------------------------------------------------- batches


def _variant_vehicles(vehicle: Vehicle, variants: dict) -> tuple[dict, list[Vehicle]]:
    if not isinstance(variants, dict) or not variants:
        raise InputError(
            "variants must be a non-empty dict of parameter name -> values", source="variants"
        )
    allowed = vehicle.variable_parameters()
    arrays = {}
    for name, values in variants.items():
        if name not in allowed:
            if thermal_name(str(name)) and not vehicle.thermal:
                raise InputError(
                    f"{vehicle.name} has no thermal model, so {name} changes nothing: add "
                    "[cabin], [hvac] and [battery_thermal] to its file",
                    source="variants",
                )
            hint = did_you_mean(str(name), allowed)
            why = (
                " (baked into this vehicle's tabulated motor map)"
                if name in TABLE_PARAMETERS
                else ""
            )
            raise InputError(
                f"cannot vary {name!r}{why}.{hint} Parameters that can be varied: "
                + ", ".join(allowed),
                source="variants",
            )
        try:
            arr = np.atleast_1d(np.asarray(values, dtype=float))
        except (TypeError, ValueError):
            raise InputError(f"{name}: values must be numbers", source="variants") from None
        if arr.ndim != 1:
            raise InputError(f"{name}: give a 1-D array of values", source="variants")
        arrays[name] = arr
    sizes = {a.size for a in arrays.values()}
    if len(sizes) != 1:
        raise InputError(
            f"variant arrays differ in length: { {k: a.size for k, a in arrays.items()} }",
            source="variants",
        )
    n_sims = sizes.pop()
    if n_sims == 0:
        raise InputError("variant arrays are empty", source="variants")
    cars = []
    for i in range(n_sims):
        change = {k: float(a[i]) for k, a in arrays.items()}
        try:
            cars.append(vehicle.replace(**change))
        except InputError as exc:
            raise InputError(f"variant {i} ({change}): {exc}", source="variants") from None
    return arrays, cars


def simulate_batch(
    vehicle: Vehicle,
    cycle: DriveCycle,
    variants: dict[str, np.ndarray],
    *,
    initial_soc: float | None = None,
) -> pd.DataFrame:
    """Simulate many parameter variants of one vehicle on one cycle in one mapped call.

    Every variant is validated like a vehicle file (ranges, SOC limits) and gives the
    same numbers as ``simulate(vehicle.replace(**variant), cycle)``.

    Parameters
    ----------
    vehicle : Vehicle
        Base vehicle; its structure (OCV table, a tabulated motor map) is shared.
    cycle : DriveCycle
        The speed trace.
    variants : dict of str to array_like
        Dotted parameter names (see :meth:`Vehicle.variable_parameters`) mapped to
        equally long arrays; variant ``i`` sets every named parameter to its ``i``-th value.
    initial_soc : float, optional
        SOC at the start [-] for every variant; default from each variant's vehicle.

    Returns
    -------
    pandas.DataFrame
        One row per variant: the varied parameters, ``final_soc``, ``soc_drop``,
        ``distance_m`` (driven), ``battery_energy_wh``, ``energy_wh_per_km``,
        ``max_battery_power_w``, ``min_battery_power_w``, ``max_battery_current_a``,
        ``min_battery_current_a``, ``trace_miss_steps``, ``depleted``, ``depleted_at_s``
        and ``range_m`` (NaN when not depleted), ``time_at_max_soc_s``,
        ``soc_limit_friction_wh``, and ``feasible``/``failure``: a variant whose battery
        cannot deliver the demanded power (``Voc²/4R``) has ``feasible = False``, the
        reason, and NaN figures.
    """
    vehicle, cycle = check_inputs(vehicle, cycle)
    arrays, cars = _variant_vehicles(vehicle, variants)
    n_sims = len(cars)
    soc0 = np.array([start_soc(c, initial_soc) for c in cars])
    min_soc = np.array([c.battery.min_soc for c in cars])
    P = np.column_stack([c.parameter_vector() for c in cars])
    ev = cycle_evaluator(vehicle, FIGURE_SIGNALS)
    n = cycle.n_samples - 1
    soc = np.empty((n_sims, n))
    Y = np.empty((n_sims, len(FIGURE_SIGNALS), n))
    temps = np.array([thermal_start(c) for c in cars]).T if vehicle.thermal else None
    run_kernel(ev, cycle, soc0, P, soc, Y, temps)
    sig = {k: Y[:, i, :] for i, k in enumerate(FIGURE_SIGNALS)}
    fig = run_figures(cycle, soc0, min_soc, soc, sig)
    res = pd.DataFrame(arrays)
    for k in (
        "final_soc",
        "soc_drop",
        "distance_m",
        "battery_energy_wh",
        "energy_wh_per_km",
        "max_battery_power_w",
        "min_battery_power_w",
        "max_battery_current_a",
        "min_battery_current_a",
        "trace_miss_steps",
        "depleted",
        "depleted_at_s",
        "range_m",
        "time_at_max_soc_s",
        "soc_limit_friction_wh",
        *(("hvac_energy_wh",) if vehicle.thermal else ()),
    ):
        res[k] = fig[k]
    res["feasible"] = fig["first_overload"] < 0
    res["failure"] = ""
    for i in np.flatnonzero(fig["first_overload"] >= 0):
        k = int(fig["first_overload"][i])
        res.loc[i, "failure"] = (
            f"battery cannot deliver the demanded power at t = {cycle.time_s[k + 1]:g} s"
        )
    metric_cols = [c for c in res.columns if c not in arrays and c not in ("feasible", "failure")]
    num = [c for c in metric_cols if c not in ("depleted", "trace_miss_steps")]
    res.loc[~res["feasible"], num] = np.nan
    return res
