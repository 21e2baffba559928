"""Driving range: a cycle repeated until the battery reaches its lower SOC limit.

As in the multi-cycle test of SAE J1634, the cycle is driven back to back from the start
SOC until the vehicle cannot go on (``min_soc``); the range is the distance driven until
then, interpolated within the last interval (see :func:`evplan.model.simulate.simulate`).
The number of repetitions is estimated from one cycle's SOC drop and the whole repeated
trace is simulated in one call (no Python loop over cycles or time steps).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.errors import InfeasibleError, InputError
from evplan.io import to_json
from evplan.model.params import Vehicle
from evplan.model.simulate import (
    MIN_DISTANCE_M,
    SimulationResult,
    check_inputs,
    simulate,
    start_soc,
    weather,
)
from evplan.units import J_PER_WH, m_to_km, s_to_h

#: Longest repeated trace :func:`estimate_range` simulates [intervals].
MAX_INTERVALS = 20_000_000

#: Files :meth:`RangeResult.files` returns.
RANGE_FILES: tuple[str, ...] = ("summary.json", "per_cycle.csv", "soc_trace.csv")


@dataclass(frozen=True, eq=False)
class RangeResult:
    """Result of :func:`estimate_range`.

    Attributes
    ----------
    cycle : DriveCycle
        The cycle that was repeated.
    range_m : float
        Distance driven until the SOC reaches ``min_soc`` [m].
    cycles_completed : int
        Whole cycles driven before that.
    run : SimulationResult
        The repeated run (time series up to depletion, summary, audit).
    per_cycle : pandas.DataFrame
        One row per cycle driven (the last one partly): ``cycle``, ``end_time_s``,
        ``distance_m``, ``end_soc``, ``energy_wh``, ``energy_wh_per_km``.
    """

    range_m: float
    cycles_completed: int
    run: SimulationResult
    per_cycle: pd.DataFrame
    cycle: DriveCycle

    @property
    def range_km(self) -> float:
        """Range [km]."""
        return m_to_km(self.range_m)

    def summary(self) -> dict:
        """JSON-ready digest."""
        s = self.run.summary
        return {
            "vehicle": s["vehicle"],
            "cycle": self.cycle.name,
            "cycle_is_surrogate": self.cycle.surrogate,
            "range_m": self.range_m,
            "range_km": self.range_km,
            "cycles_completed": self.cycles_completed,
            "depleted_at_s": s["depleted_at_s"],
            "initial_soc": s["initial_soc"],
            "min_soc_limit": s["min_soc_limit"],
            "battery_energy_wh": s["battery_energy_wh"],
            "energy_wh_per_km": s["energy_wh_per_km"],
            "trace_miss_steps": s["trace_miss_steps"],
            "warnings": s["warnings"],
            **{
                k: s[k]
                for k in (
                    "ambient_temp_c",
                    "cabin_start_c",
                    "pack_start_c",
                    "hvac_energy_wh",
                    "precondition_grid_energy_wh",
                )
                if k in s
            },
        }

    def report(self) -> str:
        """The range and how it ends, for the console."""
        s = self.summary()
        tag = " (SURROGATE trace)" if s["cycle_is_surrogate"] else ""
        text = (
            f"  range on repeated {s['cycle']}{tag}: {s['range_km']:.1f} km\n"
            f"  {s['cycles_completed']} complete cycles, SOC {s['initial_soc'] * 100:.1f} % -> "
            f"{s['min_soc_limit'] * 100:.1f} % at t = {s['depleted_at_s']:.0f} s, "
            f"{s['energy_wh_per_km']:.1f} Wh/km"
        )
        r = self.run.summary
        if "ambient_temp_c" in r:
            share = r["hvac_energy_wh"] / r["battery_energy_wh"] if r["battery_energy_wh"] else 0
            text += (
                f"\n  ambient {r['ambient_temp_c']:.1f} °C (cabin {r['cabin_start_c']:.1f} °C, "
                f"pack {r['pack_start_c']:.1f} °C at the start): HVAC "
                f"{r['hvac_energy_wh'] / 1000:.2f} kWh, {100 * share:.1f} % of the energy"
            )
            if "precondition_grid_energy_wh" in r:
                text += (
                    f"\n  preconditioned {r['precondition_min']:g} min at up to "
                    f"{r['precondition_kw']:g} kW: {r['precondition_grid_energy_wh']:.0f} Wh "
                    "from the grid (not the battery)"
                )
        return text

    def files(self) -> dict[str, str]:
        """The result as ``{file name: text}`` (see :data:`RANGE_FILES`)."""
        ts = self.run.timeseries
        trace = ts[["time_s", "distance_m", "speed_mps", "soc", "battery_power_w"]]
        return {
            "summary.json": to_json({**self.summary(), "run": self.run.to_json_dict()}),
            "per_cycle.csv": self.per_cycle.to_csv(index=False),
            "soc_trace.csv": trace.to_csv(index=False),
        }


def estimate_range(
    vehicle: Vehicle,
    cycle: DriveCycle,
    *,
    initial_soc: float | None = None,
    ambient_temp_c: float | None = None,
    cabin_start_c: float | None = None,
    pack_start_c: float | None = None,
    precondition_min: float | None = None,
    precondition_kw: float | None = None,
) -> RangeResult:
    """Repeat ``cycle`` until the battery is depleted and return the range.

    Parameters
    ----------
    vehicle : Vehicle
    cycle : DriveCycle
        Must start and end at the same speed (usually at rest) so that it can be repeated.
    initial_soc : float, optional
        SOC at the start [-]; default from the vehicle.
    ambient_temp_c, cabin_start_c, pack_start_c : float, optional
        A thermal vehicle's ambient temperature and start temperatures [°C] (see
        :func:`evplan.model.simulate.weather`); the car starts soaked by default and the
        cabin is held by the HVAC throughout.
    precondition_min, precondition_kw : float, optional
        Preconditioning from the grid before departure (see
        :func:`evplan.model.simulate.weather`).

    Raises
    ------
    InfeasibleError
        The battery does not discharge over the cycle (e.g. downhill), or the range is so
        long that the repeated trace would exceed :data:`MAX_INTERVALS` intervals.
    """
    vehicle, cycle = check_inputs(vehicle, cycle)
    if cycle.total_distance_m < MIN_DISTANCE_M:
        raise InputError(f"cycle {cycle.name!r} never moves: a range needs a drive", source="cycle")
    soc0 = start_soc(vehicle, initial_soc)
    vehicle, temps = weather(
        vehicle, ambient_temp_c, cabin_start_c, pack_start_c, precondition_min, precondition_kw
    )
    start = {} if temps is None else {"cabin_start_c": temps[0], "pack_start_c": temps[1]}
    min_soc = vehicle.battery.min_soc
    first = simulate(vehicle, cycle, initial_soc=soc0, **start)
    if first.summary["depleted"]:
        return _result(first, cycle, 1)
    drop = first.summary["soc_drop"]
    if not drop > 1e-12:
        raise InfeasibleError(
            f"the SOC does not fall over one {cycle.name!r} cycle (change {-drop:+.3g}); "
            "repeating it never depletes the battery, so the range is unbounded"
        )
    n = math.ceil((soc0 - min_soc) / drop * 1.05) + 1
    while True:
        if n * (cycle.n_samples - 1) > MAX_INTERVALS:
            raise InfeasibleError(
                f"the range on {cycle.name!r} exceeds {n} cycles "
                f"({s_to_h(n * cycle.duration_s):.0f} h of driving); not simulated"
            )
        run = simulate(vehicle, cycle.repeat(n), initial_soc=soc0, **start)
        if run.summary["depleted"]:
            return _result(run, cycle, n)
        n = math.ceil(n * 1.5) + 1  # the SOC drop per cycle grew less than estimated


def _result(run: SimulationResult, cycle: DriveCycle, n: int) -> RangeResult:
    ts = run.timeseries
    per = cycle.n_samples - 1  # intervals per cycle
    idx = np.arange(len(ts))
    which = np.maximum(idx - 1, 0) // per  # row k >= 1 belongs to cycle (k-1)//per
    ts = ts.assign(_cycle=which)
    e = ts["battery_power_w"] * np.concatenate([[0.0], np.diff(ts["time_s"])]) / J_PER_WH
    ts = ts.assign(_e=e)
    rows = []
    d_prev = 0.0
    for c, g in ts.iloc[1:].groupby("_cycle"):
        d_end = float(g["distance_m"].iloc[-1])
        dist = d_end - d_prev
        rows.append(
            {
                "cycle": int(c) + 1,
                "end_time_s": float(g["time_s"].iloc[-1]),
                "distance_m": dist,
                "end_soc": float(g["soc"].iloc[-1]),
                "energy_wh": float(g["_e"].sum()),
                "energy_wh_per_km": float(g["_e"].sum()) / (m_to_km(dist)) if dist > 0 else np.nan,
                "complete": len(g) == per,
            }
        )
        d_prev = d_end
    table = pd.DataFrame(rows)
    completed = int(table["complete"].sum()) if len(table) else 0
    return RangeResult(
        range_m=float(run.summary["range_m"]),
        cycles_completed=completed,
        run=run,
        per_cycle=table,
        cycle=cycle,
    )


#: Ambient temperatures of :func:`range_vs_ambient` by default [°C].
RANGE_AMBIENTS_C: tuple[float, ...] = tuple(sorted({*map(float, range(-30, 50, 5)), 22.0}))

#: Files of ``evplan range --vs-ambient``.
RANGE_AMBIENT_FILES: tuple[str, ...] = ("range_vs_ambient.csv", "summary.json")


def range_vs_ambient(
    vehicle: Vehicle,
    cycle: DriveCycle,
    temps_c=RANGE_AMBIENTS_C,
    *,
    initial_soc: float | None = None,
    heat_sources: tuple[str, ...] = ("resistance", "heat_pump"),
    progress=None,
) -> pd.DataFrame:
    """The range of a thermal vehicle on ``cycle`` repeated, at each ambient temperature,
    soaked at the start and heated or cooled by its thermostat throughout, with each
    heat source (a resistance heater, a heat pump: the vehicle's own first).

    Returns
    -------
    pandas.DataFrame
        One row per heat source and temperature: ``heat_source``, ``own`` (the vehicle's
        own heat source), ``ambient_temp_c``, ``range_km``, ``energy_wh_per_km``,
        ``hvac_energy_wh``, ``hvac_share`` (of the battery energy), ``mean_hvac_power_w``
        and ``range_vs_own_22c_percent`` (against the vehicle's own heat source at
        22 °C, or the temperature nearest it).
    """
    vehicle, cycle = check_inputs(vehicle, cycle)
    if not vehicle.thermal:
        raise InputError(
            f"{vehicle.name} has no thermal model: a range against the ambient temperature "
            "needs [cabin], [hvac] and [battery_thermal] (e.g. "
            "fastsim_chevrolet_bolt_ev_2020_thermal)",
            source="vehicle",
        )
    temps = [float(t) for t in temps_c]
    for t in temps:
        if not -50.0 <= t <= 60.0:
            raise InputError(f"{t:g} °C is outside [-50, 60] °C", source="temps_c")
    own = vehicle.hvac.heat_source
    order = [own, *(h for h in heat_sources if h != own)]
    rows = []
    for k, source in enumerate(order):
        v = dataclasses.replace(vehicle, hvac=dataclasses.replace(vehicle.hvac, heat_source=source))
        for i, t in enumerate(temps):
            if progress is not None:
                progress(
                    f"[{k * len(temps) + i + 1}/{len(order) * len(temps)}] {source} at {t:g} °C"
                )
            r = estimate_range(v, cycle, initial_soc=initial_soc, ambient_temp_c=t)
            s = r.run.summary
            rows.append(
                {
                    "heat_source": source,
                    "own": source == own,
                    "ambient_temp_c": t,
                    "range_km": r.range_km,
                    "energy_wh_per_km": s["energy_wh_per_km"],
                    "hvac_energy_wh": s["hvac_energy_wh"],
                    "hvac_share": s["hvac_energy_wh"] / s["battery_energy_wh"],
                    "mean_hvac_power_w": s["mean_hvac_power_w"],
                }
            )
    df = pd.DataFrame(rows)
    mine = df[df["own"]]
    ref = mine.iloc[int(np.argmin(np.abs(mine["ambient_temp_c"].to_numpy() - 22.0)))]
    df["range_vs_own_22c_percent"] = 100 * (df["range_km"] / ref["range_km"] - 1)
    return df
