"""Results of plans: one base for every OCP result, and the eco-driving result.

Every plan result (:class:`OcpResult`, :class:`evplan.ocp.lights.LightsResult`,
:class:`evplan.ocp.pareto.ParetoResult`, :class:`evplan.ocp.replan.ReplanResult`) is a
:class:`PlanResult`: ``success``, ``summary()`` (JSON-ready: NaN written as null),
``files()`` (``{name: text}``), ``write(folder)`` (one :class:`~evplan.io.OutputSet` of
its ``FILES``) and ``report()`` (the console text). The CLI and the library hand out the
same objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal

import pandas as pd

from evplan.cycles import DriveCycle
from evplan.errors import InputError
from evplan.io import to_json, write_files
from evplan.model.params import Vehicle, thermal_start
from evplan.model.simulate import SimulationResult
from evplan.ocp.trip import Comfort
from evplan.units import m_to_km

DEFAULT_COMFORT = Comfort()


def clean(summary: dict) -> dict:
    """A summary with NaN figures as None (JSON null)."""
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in summary.items()}


class PlanResult:
    """What every plan result gives (see the module docstring); each also has ``success``
    (a field or a property: whether the plan meets every constraint asked for)."""

    #: The files :meth:`write` may write (a file of an earlier run among them that this
    #: run does not write is removed, so the folder holds one run's set).
    FILES: ClassVar[tuple[str, ...]] = ()

    def summary(self) -> dict:  # pragma: no cover
        raise NotImplementedError

    def files(self) -> dict[str, str]:  # pragma: no cover
        raise NotImplementedError

    def report(self) -> str:  # pragma: no cover
        raise NotImplementedError

    def write(self, out_dir: str | Path) -> Path:
        """Write :meth:`files` as one :class:`evplan.io.OutputSet` of :attr:`FILES`: a
        failed plan writes only ``summary.json`` and removes the files of an earlier run."""
        return write_files(out_dir, self.FILES, self.files())


#: Why a plan failed: the limit is below the fastest feasible trip, the solver stalled, or
#: the re-simulated drive breaks a constraint asked for.
Failure = Literal["infeasible", "stalled", "violated"]


#: The accuracy of a plan's prediction evplan states (and its tests check): the
#: re-simulated SOC drop within this of the predicted one [% of the drop]; a plan beyond
#: it is polished longer (:mod:`evplan.ocp.strategy`) and says so when it stays beyond.
STATED_MISMATCH_PERCENT = 0.5


@dataclass(frozen=True, eq=False)
class OcpResult(PlanResult):
    """An eco-driving solution, checked by re-simulation (frozen).

    Attributes
    ----------
    success : bool
        True when the solver converged and the profile is usable.
    status : str
        Solver return status.
    message : str
        Why it failed (empty on success), in words.
    failure : {"infeasible", "stalled"} or None
        Why it failed, as a kind: ``infeasible`` (the trip-time limit is below
        ``fastest_trip_time_s``) or ``stalled`` (the solver did not converge).
    mode : str
        ``same-schedule``, ``same-stops`` or ``route``.
    duration_s : float
        Trip time of the optimal profile, dwell included [s].
    trip_time_limit_s : float or None
        The limit the trip was solved for (None for same-schedule: fixed timing) [s].
    fastest_trip_time_s : float or None
        The minimum trip time, when it was computed (after an infeasible solve) [s].
    distance_m : float
        Trip distance [m].
    predicted_soc_drop : float
        SOC drop the optimiser predicts [-]; the re-simulated one is
        :attr:`resimulated_soc_drop` (``soc_drop`` in :meth:`summary`).
    simulation : SimulationResult or None
        :func:`evplan.simulate` of the optimal profile (the check).
    baseline : SimulationResult or None
        The reference cycle, for cycle-based modes.
    bounds : dict
        Lower bounds on the SOC drop (see :mod:`evplan.ocp.bounds`).
    iterations, solve_time_s, build_time_s, solver
        Solver statistics (all attempts together).
    initial_guess : str
        Where the accepted solve started from (and whether it was polished).
    smoothing_scale : float
        The smoothing widths of the accepted solve relative to the model's: 1, or
        :data:`POLISH_SCALE` when the optimum was polished because the exact model
        disagreed with the smoothed one by more than :data:`POLISH_MISMATCH_PERCENT`.
    comfort_weight, comfort_term : float
        The comfort weight and its value in the objective (0 when off).
    same_time_baseline : SimulationResult or None
        When the baseline takes another trip time than the optimum (a route's reference
        drive at the posted limits): the same driver slowed to the optimum's trip time,
        the saving at equal time (:attr:`same_time_saving_percent`).
    """

    success: bool
    status: str
    message: str
    mode: str
    vehicle: Vehicle
    profile: DriveCycle | None
    duration_s: float
    distance_m: float
    predicted_soc_drop: float
    simulation: SimulationResult | None
    baseline: SimulationResult | None
    bounds: dict
    iterations: int
    solve_time_s: float
    build_time_s: float
    solver: str
    failure: Failure | None = None
    trip_time_limit_s: float | None = None
    fastest_trip_time_s: float | None = None
    initial_guess: str = "reference cycle"
    smoothing_scale: float = 1.0
    comfort: Comfort = DEFAULT_COMFORT
    comfort_weight: float = 0.0
    comfort_term: float = 0.0
    name: str = ""
    #: what the baseline is ("logged drive" for a route from a log; "" = by the mode)
    baseline_label: str = ""
    #: the route file of a route derived from a log (written as ``route.toml``), or ""
    route_toml: str = ""
    #: the constraints the re-simulated drive breaks, one line each (a failure)
    violations: tuple[str, ...] = ()
    #: when the baseline takes another time than the optimum: the route's reference
    #: driver slowed to the optimum's trip time (None: same time, or none exists)
    same_time_baseline: SimulationResult | None = None
    #: when the plan chose the heating (a cabin band): the thermostat driving the same
    #: speed profile (None otherwise)
    thermostat_simulation: SimulationResult | None = None
    #: and a thermostat holding the band's edge (the plan's comfort floor) on it
    edge_thermostat_simulation: SimulationResult | None = None

    #: Files :meth:`write` may write.
    FILES: ClassVar[tuple[str, ...]] = (
        "profile.csv",
        "timeseries.csv",
        "comparison.csv",
        "route.toml",
        "summary.json",
    )

    @property
    def resimulated_soc_drop(self) -> float:
        """SOC drop of the optimal profile under :func:`evplan.simulate` [-]."""
        return self.simulation.summary["soc_drop"] if self.simulation else math.nan

    @property
    def mismatch_percent(self) -> float:
        """(re-simulated − predicted)/predicted SOC drop [%]."""
        if not self.simulation:
            return math.nan
        return mismatch_percent(self.predicted_soc_drop, self.resimulated_soc_drop)

    @property
    def saving_percent(self) -> float:
        """Saving in SOC drop against the baseline cycle [%] (NaN without a baseline, or
        when the baseline or the optimum runs the battery down before the end: two drives
        of different distances are not compared)."""
        if not (self.baseline and self.simulation) or _depleted(self.baseline, self.simulation):
            return math.nan
        b = self.baseline.summary["soc_drop"]
        return _saving(b, self.resimulated_soc_drop)

    @property
    def same_time_as_baseline(self) -> bool:
        """Whether the baseline takes the optimum's trip time (within 0.5 s or 0.5 %):
        only then is :attr:`saving_percent` a saving at equal trip time."""
        if not (self.baseline and self.simulation):
            return True
        a, b = self.baseline.summary["duration_s"], self.simulation.summary["duration_s"]
        return abs(a - b) <= max(0.5, 0.005 * b)

    @property
    def same_time_saving_percent(self) -> float:
        """Saving in SOC drop against :attr:`same_time_baseline` [%] (NaN without one, or
        when either drive runs the battery down before the end)."""
        if not (self.same_time_baseline and self.simulation) or _depleted(
            self.same_time_baseline, self.simulation
        ):
            return math.nan
        b = self.same_time_baseline.summary["soc_drop"]
        return _saving(b, self.resimulated_soc_drop)

    @property
    def heating_saving_percent(self) -> float:
        """What choosing the heating saves against the thermostat on the same speed
        profile, in SOC drop [%] (NaN when the thermostat drove the HVAC)."""
        if not (self.thermostat_simulation and self.simulation):
            return math.nan
        b = self.thermostat_simulation.summary["soc_drop"]
        return _saving(b, self.resimulated_soc_drop)

    @property
    def heating_saving_vs_edge_percent(self) -> float:
        """What choosing the heating saves against a thermostat that holds the cabin band's
        edge on the same speed profile [%]: the timing's share of the saving (NaN when
        the thermostat drove the HVAC)."""
        if not (self.edge_thermostat_simulation and self.simulation):
            return math.nan
        b = self.edge_thermostat_simulation.summary["soc_drop"]
        return _saving(b, self.resimulated_soc_drop)

    def thermal_summary(self) -> dict:
        """A thermal vehicle's figures: ambient, how the HVAC was driven, its energy, and
        with a planned heating the thermostat's on the same profile (empty otherwise)."""
        if not self.vehicle.thermal:
            return {}
        s = self.simulation.summary if self.simulation else {}
        t = self.thermostat_simulation.summary if self.thermostat_simulation else {}
        e = self.edge_thermostat_simulation.summary if self.edge_thermostat_simulation else {}
        c = self.comfort
        pre = self.vehicle.meta.get("precondition") or {}
        return {
            "precondition_min": pre.get("minutes"),
            "precondition_kw": pre.get("power_kw"),
            "precondition_grid_energy_wh": pre.get("grid_energy_wh"),
            "ambient_temp_c": self.vehicle.environment.ambient_temp_c,
            "hvac": "planned" if c.cabin_band_k is not None else "thermostat",
            "cabin_band_k": c.cabin_band_k,
            "cabin_warmup_s": c.cabin_warmup_s if c.cabin_band_k is not None else None,
            "hvac_energy_wh": s.get("hvac_energy_wh"),
            "thermostat_soc_drop": t.get("soc_drop"),
            "thermostat_hvac_energy_wh": t.get("hvac_energy_wh"),
            "heating_saving_percent": self.heating_saving_percent,
            "edge_thermostat_soc_drop": e.get("soc_drop"),
            "heating_saving_vs_edge_percent": self.heating_saving_vs_edge_percent,
        }

    @property
    def baseline_name(self) -> str:
        """What the optimum is compared with: the reference cycle, a route's reference
        drive, or the logged drive of a route derived from a log."""
        return self.baseline_label or (
            "reference drive" if self.mode == "route" else "reference cycle"
        )

    def as_cycle(self) -> DriveCycle:
        """The optimal speed profile as a :class:`DriveCycle`."""
        if self.profile is None:
            raise InputError(f"no profile: the solve failed ({self.message or self.status})")
        return self.profile

    def summary(self) -> dict:
        """The JSON summary (see the CLI contract)."""
        s = {
            "success": self.success,
            "status": self.status,
            "message": self.message,
            "mode": self.mode,
            "name": self.name,
            "vehicle": self.vehicle.name,
            "failure": self.failure,
            "duration_s": self.duration_s,
            "trip_time_limit_s": self.trip_time_limit_s,
            "fastest_trip_time_s": self.fastest_trip_time_s,
            "distance_m": self.distance_m,
            "predicted_soc_drop": self.predicted_soc_drop,
            "soc_drop": self.resimulated_soc_drop,
            "mismatch_percent": self.mismatch_percent,
            "baseline": self.baseline_name if self.baseline else None,
            "baseline_soc_drop": self.baseline.summary["soc_drop"] if self.baseline else None,
            "saving_percent": self.saving_percent,
            "baseline_duration_s": self.baseline.summary["duration_s"] if self.baseline else None,
            "baseline_same_time": self.same_time_as_baseline if self.baseline else None,
            "same_time_baseline": (
                self.same_time_baseline.cycle.provenance if self.same_time_baseline else None
            ),
            "same_time_baseline_soc_drop": (
                self.same_time_baseline.summary["soc_drop"] if self.same_time_baseline else None
            ),
            "same_time_saving_percent": self.same_time_saving_percent,
            "solve_time_s": self.solve_time_s,
            "build_time_s": self.build_time_s,
            "iterations": self.iterations,
            "solver": self.solver,
            "initial_guess": self.initial_guess,
            "smoothing_scale": self.smoothing_scale,
            "comfort_weight": self.comfort_weight,
            "comfort_term": self.comfort_term,
            "bounds": self.bounds,
            "violations": list(self.violations),
            **self.thermal_summary(),
        }
        if not self.success:  # the solver's last iterate is no result: no SOC figures
            for k in (
                "predicted_soc_drop",
                "soc_drop",
                "mismatch_percent",
                "saving_percent",
                "same_time_saving_percent",
                "heating_saving_percent",
                "heating_saving_vs_edge_percent",
                "edge_thermostat_soc_drop",
                "hvac_energy_wh",
                "thermostat_soc_drop",
                "thermostat_hvac_energy_wh",
            ):
                if k in s:
                    s[k] = None
        return clean(s)

    def comparison(self) -> pd.DataFrame:
        """Baseline vs optimal: trip time, distance, SOC drop, Wh/km, peak/min current and
        power, and ``change_percent`` = (optimal − baseline)/|baseline| (negative: less);
        with a :attr:`same_time_baseline`, its row and ``same_time_change_percent``."""
        rows = {}
        runs = (
            ("baseline", self.baseline),
            ("same_time_baseline", self.same_time_baseline),
            ("thermostat_same_profile", self.thermostat_simulation),
            ("thermostat_band_edge_same_profile", self.edge_thermostat_simulation),
            ("optimal", self.simulation),
        )
        for label, res in runs:
            if res is None:
                continue
            s = res.summary
            rows[label] = {
                "trip_time_s": s["duration_s"],
                "distance_m": s["distance_m"],
                "soc_drop": s["soc_drop"],
                "energy_wh_per_km": s["energy_wh_per_km"],
                "max_battery_current_a": s["max_battery_current_a"],
                "min_battery_current_a": s["min_battery_current_a"],
                "max_battery_power_w": s["max_battery_power_w"],
                **({"hvac_energy_wh": s["hvac_energy_wh"]} if "hvac_energy_wh" in s else {}),
            }
        df = pd.DataFrame(rows).T
        for base, name in (
            ("baseline", "change_percent"),
            ("same_time_baseline", "same_time_change_percent"),
            ("thermostat_same_profile", "thermostat_change_percent"),
            ("thermostat_band_edge_same_profile", "thermostat_band_edge_change_percent"),
        ):
            if base in rows and "optimal" in rows:
                df.loc[name] = 100 * (df.loc["optimal"] - df.loc[base]) / df.loc[base].abs()
        return df

    def files(self) -> dict[str, str]:
        """The result as ``{file name: text}`` (see :meth:`write`); only ``summary.json``
        when the solve failed."""
        out = {}
        if self.success and self.simulation is not None:
            ts = self.simulation.timeseries
            out["profile.csv"] = ts[["time_s", "speed_mps", "grade"]].to_csv(index=False)
            out["timeseries.csv"] = ts.to_csv(index=False)
            out["comparison.csv"] = self.comparison().to_csv()
            if self.route_toml:
                out["route.toml"] = self.route_toml
        out["summary.json"] = to_json(self.summary())
        return out

    def report(self) -> str:
        """A few lines for the console: trip, SOC drop, the baseline, bounds, the solver."""
        s = self.summary()
        if not self.success:
            return f"{self.name} ({self.mode}): {self.message or self.status}"
        lines = [
            f"{self.name} ({self.mode}): trip {s['duration_s']:.0f} s, "
            f"{m_to_km(s['distance_m']):.3f} km",
            f"SOC drop: optimal {s['predicted_soc_drop'] * 100:.4f} %-pt (re-simulated "
            f"{s['soc_drop'] * 100:.4f}, mismatch {s['mismatch_percent']:+.3f} %)",
        ]
        if abs(s["mismatch_percent"]) > STATED_MISMATCH_PERCENT:
            lines.append(
                f"  the prediction is off by more than the {STATED_MISMATCH_PERCENT:g} % evplan "
                "states (the smoothed model the optimiser uses disagrees with the exact one "
                "here, and a polish did not close the gap): trust the re-simulated drop"
            )
        lines += self.baseline_lines()
        if s.get("precondition_grid_energy_wh") is not None:
            lines.append(
                f"preconditioned {s['precondition_min']:g} min at up to {s['precondition_kw']:g} "
                f"kW: {s['precondition_grid_energy_wh']:.0f} Wh from the grid (not the battery)"
            )
        if s.get("hvac") is not None:
            lines += self.hvac_lines()
        lines.append(f"lower bounds: {bounds_text(s['bounds'])}")
        lines.append(
            f"solver {s['solver']}: {s['status']}, {s['iterations']} iterations, "
            f"{s['solve_time_s']:.2f} s (+ {s['build_time_s']:.2f} s to build the NLP)"
        )
        return "\n".join(lines)

    def hvac_lines(self) -> list[str]:
        """A thermal vehicle's lines: the ambient and how the HVAC ran; with a planned
        HVAC what it saves against the thermostat at its set point and against one that
        holds the band's edge, on the same speed profile."""
        s = self.summary()
        if s.get("hvac") is None or not self.success:
            return []
        v = self.vehicle
        cab, pack = thermal_start(v)
        start = f"cabin {cab:.1f} °C, pack {pack:.1f} °C"
        lines = [
            f"ambient {s['ambient_temp_c']:.1f} °C ({start} at the start), HVAC "
            f"{s['hvac']}: {s['hvac_energy_wh']:.0f} Wh"
        ]
        if s["hvac"] == "planned":
            lines.append(
                f"planned HVAC (cabin within ±{s['cabin_band_k']:g} K of "
                f"{v.hvac.set_point_c:g} °C from {s['cabin_warmup_s']:.0f} s) against the "
                f"thermostat on the same speeds: SOC drop {s['thermostat_soc_drop'] * 100:.4f} "
                f"%-pt, HVAC {s['thermostat_hvac_energy_wh']:.0f} Wh: "
                f"{_saves(s['heating_saving_percent'])}; against a thermostat holding the "
                f"band's edge ({s['edge_thermostat_soc_drop'] * 100:.4f} %-pt): "
                f"{_saves(s['heating_saving_vs_edge_percent'])}"
            )
            c, set_c = self.comfort, v.hvac.set_point_c
            for name, sim in (
                ("the thermostat", self.thermostat_simulation),
                ("the band-edge thermostat", self.edge_thermostat_simulation),
            ):
                ts = sim.timeseries
                after = ts[ts["time_s"] >= c.cabin_warmup_s]["cabin_temp_c"]
                worst = float((after - set_c).abs().max()) if len(after) else 0.0
                if worst > c.cabin_band_k + 0.01:
                    lines.append(
                        f"note: {name} does not keep the band either (the cabin "
                        f"{worst:.1f} K from the set point after {c.cabin_warmup_s:g} s): "
                        "that comparison is not at equal comfort"
                    )
        return lines

    def baseline_lines(self) -> list[str]:
        """What the optimum saves against its baseline, with the baseline's trip time
        when it is not the optimum's, and the saving at equal time where one exists."""
        s = self.summary()
        if s["baseline_soc_drop"] is None or not self.success:
            return []
        head = (
            f"{s['baseline']}: SOC drop {s['baseline_soc_drop'] * 100:.4f} %-pt in "
            f"{s['baseline_duration_s']:.0f} s"
        )
        short = _short(self.baseline, self.distance_m)
        if s["baseline_same_time"]:
            verdict = short or f"the optimum {_saves(s['saving_percent'])} (the same trip time)"
            return [f"{head}; {verdict}"]
        if short:
            head += f" (the optimum takes {s['duration_s']:.0f} s); {short}"
        else:
            head += f"; the optimum {_saves(s['saving_percent'])}"
            head += f", but NOT at the same trip time (the optimum takes {s['duration_s']:.0f} s)"
        lines = [head]
        if s["same_time_baseline_soc_drop"] is not None:
            lines.append(
                "at the same trip time (the reference driver slowed to it): SOC drop "
                f"{s['same_time_baseline_soc_drop'] * 100:.4f} %-pt; "
                + (
                    _short(self.same_time_baseline, self.distance_m)
                    or f"the optimum {_saves(s['same_time_saving_percent'])}"
                )
            )
        else:
            lines.append("no baseline at the optimum's trip time exists to quote a saving against")
        return lines


def _saving(base: float, drop: float) -> float:
    """What ``drop`` saves against ``base`` (SOC drops) [% of |base|]: positive when it
    drops less, also where a downhill drive gains charge (negative drops); NaN where
    the base is zero (nothing to compare with)."""
    if not abs(base) > 1e-12:
        return math.nan
    return 100 * (base - drop) / abs(base)


def mismatch_percent(predicted: float, resimulated: float) -> float:
    """(re-simulated − predicted)/|predicted| SOC drop [%] (NaN for a zero prediction)."""
    return -_saving(predicted, resimulated)


def _depleted(*sims) -> bool:
    """Whether one of the simulations ran the battery down to its minimum SOC (and so
    stopped short of the trip's end)."""
    return any(bool(sim.summary.get("depleted")) for sim in sims)


def _short(sim, distance_m: float) -> str:
    """Why no saving is quoted against ``sim`` when it ran the battery down ("" when it
    did not)."""
    if not _depleted(sim):
        return ""
    s = sim.summary
    return (
        f"it runs the battery down to {s['min_soc_limit'] * 100:.1f} % after "
        f"{m_to_km(s['range_m']):.1f} of {m_to_km(distance_m):.1f} km, so no saving is "
        "quoted against it"
    )


def _saves(saving_percent: float) -> str:
    """``saves x %`` or, for a negative saving, ``uses x % more`` (no saving to quote
    where the baseline's SOC drop is zero)."""
    if saving_percent is None or not math.isfinite(saving_percent):
        return "has no saving to quote (the baseline's SOC drop is zero)"
    if saving_percent >= 0:
        return f"saves {saving_percent:.2f} %"
    return f"uses {-saving_percent:.2f} % more"


def bounds_text(b: dict) -> str:
    """The lower bounds of a result's ``bounds`` on one line [%-pt], each by its name."""
    parts = [f"no-stop {b['no_stop_soc_drop'] * 100:.4f}"]
    parts.append(f"same-stops {b['same_stops_soc_drop'] * 100:.4f}")
    if b.get("fixed_schedule_soc_drop") is not None:
        parts.append(f"fixed-schedule {b['fixed_schedule_soc_drop'] * 100:.4f}")
    tail = " %-pt (ideal drivetrain, constant speed, auxiliaries included"
    tail += "; the HVAC not: loose in cold or hot weather)" if b.get("hvac_excluded") else ")"
    return ", ".join(parts) + tail


#: Files :meth:`OcpResult.write` may write.
OCP_FILES: tuple[str, ...] = OcpResult.FILES
