"""Import a FASTSim 3 battery-electric vehicle file (YAML) as an evplan vehicle.

FASTSim (NREL, BSD-3-Clause) describes a BEV by its chassis, a motor whose efficiency
depends only on the output-power fraction, a constant-efficiency transmission without a
gear ratio and a battery with an energy-based SOC and a one-way efficiency. evplan does
not need FASTSim installed: the file is YAML and PyYAML reads it.

What maps **exactly** (wheel and motor-shaft power then agree with FASTSim's at every
step of a cycle, to round-off; see ``tests/test_importers_fastsim.py``):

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
from dataclasses import dataclass, field
from pathlib import Path

from evplan.errors import InputError
from evplan.importers.fastsim.fit import fastsim_motor_loss_w, fit_battery, fit_motor
from evplan.importers.fastsim.provenance import sources as provenance
from evplan.importers.fastsim.reader import (
    Curve1D,
    battery_curve,
    constant_efficiency,
    get_value,
    motor_curve,
    read_fastsim_yaml,
)
from evplan.importers.fastsim.thermal import fit_resistance_factor, has_thermal, thermal_tables
from evplan.io import read_text_file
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
from evplan.units import j_to_wh, k_to_c, rpm_to_radps
from evplan.validate import number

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
#: The importer's options: (exclusive lower, upper) bounds, those of the evplan parameters.
OPTION_RANGES = {
    "gear_ratio": (0.0, 30.0),
    "peak_torque_nm": (0.0, 5000.0),
    "max_speed_rpm": (0.0, 30000.0),
    "pack_voltage_v": (0.0, 2000.0),
    "cells_in_series": (0.0, 400.0),
}
#: FASTSim's battery temperature when the file gives none [K].
DEFAULT_BATTERY_TEMPERATURE_K = 295.15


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
        if b.get("resistance_factor"):
            lines.append(
                "thermal model: cabin, HVAC and pack from the file; resistance over "
                "temperature "
                + ", ".join(f"{t:g} °C x{f:.3f}" for t, f in b["resistance_factor"].items())
            )
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


@dataclass(frozen=True)
class _Bev:
    """The numbers of a FASTSim BEV file that the translation needs (SI)."""

    name: str
    motor_curve: Curve1D
    transmission_efficiency: float
    motor_power_w: float
    battery_power_w: float
    energy_j: float
    min_soc: float
    max_soc: float
    battery_temperature_k: float
    battery_efficiency: Curve1D | float
    value: object  # path -> number of the file (get_value bound to it)


def _read_bev(d: dict, source: str, stem: str) -> _Bev:
    """The BEV's numbers, with a located error for what is missing or not a BEV."""
    pt = get_value(d, "pt_type", source, kind=dict)
    if "BEV" not in pt:
        kinds = ", ".join(map(str, pt)) or "none"
        raise InputError(
            f"pt_type is {kinds}, not BEV: evplan models battery-electric vehicles only",
            source=source,
        )
    get_value(d, "pt_type.BEV", source, kind=dict)
    if d.get("mass_kilograms") is None:
        raise InputError(
            "mass_kilograms is not given: FASTSim would derive it from component masses, "
            "which evplan does not model; add the test mass (kg) to the file",
            source=source,
        )
    em = get_value(d, "pt_type.BEV.em", source, kind=dict)
    res = get_value(d, "pt_type.BEV.res", source, kind=dict)
    temp_k = DEFAULT_BATTERY_TEMPERATURE_K
    thrml = res.get("thrml")
    if isinstance(thrml, dict) and thrml:
        inner = next(iter(thrml.values()))
        if isinstance(inner, dict):
            temp_k = float(inner.get("state", {}).get("temperature_kelvin", temp_k))
    trans = "pt_type.BEV.transmission.eff_interp"
    eff = "pt_type.BEV.res.eff_interp"
    return _Bev(
        name=str(d.get("name") or stem),
        motor_curve=motor_curve(em, source),
        transmission_efficiency=constant_efficiency(
            get_value(d, trans, source, kind=object), trans, source
        ),
        motor_power_w=get_value(d, "pt_type.BEV.em.pwr_out_max_watts", source),
        battery_power_w=get_value(d, "pt_type.BEV.res.pwr_out_max_watts", source),
        energy_j=get_value(d, "pt_type.BEV.res.energy_capacity_joules", source),
        min_soc=get_value(d, "pt_type.BEV.res.min_soc", source),
        max_soc=get_value(d, "pt_type.BEV.res.max_soc", source),
        battery_temperature_k=temp_k,
        battery_efficiency=battery_curve(
            get_value(d, eff, source, kind=object), k_to_c(temp_k), source
        ),
        value=lambda path: get_value(d, path, source),
    )


def _vehicle(bev: _Bev, name: str, meta: dict, numbers: dict, source: str) -> Vehicle:
    """The evplan vehicle of the mapped numbers (motor losses still zero: fitted next)."""
    g, ch = bev.value, "chassis."
    const = isinstance(bev.battery_efficiency, float)
    n_s, v_pack = numbers["cells_in_series"], numbers["pack_voltage_v"]
    try:
        return Vehicle(
            name=name,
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
                gear_ratio=float(numbers["gear_ratio"]),
                transmission_efficiency=bev.transmission_efficiency,
                regen_gain=1.0,
            ),
            motor=Motor(
                peak_torque_nm=float(numbers["peak_torque_nm"]),
                peak_power_w=bev.motor_power_w,
                max_speed_rpm=float(numbers["max_speed_rpm"]),
                rotor_inertia_kgm2=0.0,
                copper_loss_coefficient_w_per_nm2=0.0,
                iron_loss_coefficient_w_per_radps=0.0,
                windage_loss_coefficient_w_per_radps3=0.0,
            ),
            battery=Battery(
                cells_in_series=float(n_s),
                cells_in_parallel=1.0,
                cell_capacity_ah=j_to_wh(bev.energy_j) / v_pack,
                cell_resistance_ohm=NEGLIGIBLE_CELL_RESISTANCE_OHM,
                cell_ocv_soc=(0.0, 1.0),
                cell_ocv_v=(v_pack / n_s, v_pack / n_s),
                charge_efficiency=bev.battery_efficiency if const else 1.0,
                discharge_efficiency=bev.battery_efficiency if const else 1.0,
                max_discharge_power_w=bev.battery_power_w,
                max_charge_power_w=bev.battery_power_w,
                initial_soc=bev.max_soc,
                min_soc=bev.min_soc,
                max_soc=bev.max_soc,
            ),
            auxiliaries=Auxiliaries(power_w=g("pwr_aux_base_watts")),
        )
    except InputError as exc:
        raise InputError(f"cannot be translated: {exc}", source=source) from None


def _import_summary(fname: str, fastsim_name: str, motor_fit: dict, battery_fit: dict) -> dict:
    """``[meta.import]``: the file and the fit errors."""
    summary = {
        "source_file": fname,
        "fastsim_name": fastsim_name,
        "motor_fit_rms_w": round(motor_fit["rms_w"], 3),
        **{
            f"motor_loss_energy_error_pct_{c}": round(e, 4)
            for c, e in motor_fit["loss_energy_error_pct"].items()
        },
        "battery_method": battery_fit["method"],
    }
    for c, e in battery_fit.get("loss_energy_error_pct", {}).items():
        summary[f"battery_loss_energy_error_pct_{c}"] = round(e, 4)
    for t, f in battery_fit.get("resistance_factor", {}).items():
        summary[f"resistance_factor_at_{t:g}_c"] = round(f, 4)
    return summary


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
    thermal: bool = True,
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
    thermal : bool
        Bring the cabin, HVAC and battery thermal model of a "thrml" file (default; see
        :mod:`evplan.importers.fastsim.thermal`); ``False``: the vehicle at one
        temperature.
    """
    given = {
        "gear_ratio": gear_ratio,
        "peak_torque_nm": peak_torque_nm,
        "max_speed_rpm": max_speed_rpm,
        "pack_voltage_v": pack_voltage_v,
        "cells_in_series": cells_in_series,
    }
    for key, x in given.items():  # the ranges of the evplan parameters they become
        if x is not None:
            lo, hi = OPTION_RANGES[key]
            number(x, key, lo=lo, lo_open=True, hi=hi, integer=key == "cells_in_series")
    path = Path(path)
    source = str(path)
    d = read_fastsim_yaml(read_text_file(path), source)
    bev = _read_bev(d, source, path.stem)
    numbers = {
        "gear_ratio": DEFAULT_GEAR_RATIO if gear_ratio is None else gear_ratio,
        "max_speed_rpm": DEFAULT_MAX_SPEED_RPM if max_speed_rpm is None else max_speed_rpm,
        "pack_voltage_v": DEFAULT_PACK_VOLTAGE_V if pack_voltage_v is None else pack_voltage_v,
        "cells_in_series": DEFAULT_CELLS_IN_SERIES if cells_in_series is None else cells_in_series,
    }
    numbers["peak_torque_nm"] = (
        peak_torque_nm
        if peak_torque_nm is not None
        else bev.motor_power_w / (rpm_to_radps(numbers["max_speed_rpm"]) / 3)
    )
    vname = name or "fastsim_" + "".join(
        c if c.isalnum() else "_" for c in str(d.get("name") or path.stem).lower()
    ).strip("_")
    const_eff = isinstance(bev.battery_efficiency, float)
    origin = provenance(
        given,
        "constant" if const_eff else "table",
        fs=f"FASTSim file '{path.name}'",
        temperature_c=k_to_c(bev.battery_temperature_k),
        **numbers,
    )
    for key, text in (sources or {}).items():
        if key not in origin:
            raise InputError(
                f"no parameter {key!r} to give a source for (e.g. 'driveline.gear_ratio')",
                source="sources",
            )
        origin[key] = str(text)
    meta = {
        "name": vname,
        "description": f"{bev.name} (FASTSim 3 vehicle, imported)",
        "status": "imported from FASTSim (NREL, BSD-3-Clause); translated parts fitted",
        "sources": origin,
    }
    vehicle = _vehicle(bev, vname, meta, numbers, source)
    vehicle, motor_fit = fit_motor(vehicle, bev.motor_curve, envelope_cycles)
    if const_eff:
        battery_fit = {
            "method": f"constant one-way efficiency {bev.battery_efficiency:.6g} (exact)"
        }
    else:
        vehicle, battery_fit = fit_battery(
            vehicle, bev.battery_efficiency, j_to_wh(bev.energy_j), envelope_cycles
        )
    if thermal and has_thermal(d):
        fs = f"FASTSim file '{path.name}'"
        tables, thermal_src = thermal_tables(d, source, fs)
        if const_eff:
            temps, factors, rms = (22.0,), (1.0,), {}
            for key in ("resistance_temp_c", "resistance_factor"):
                thermal_src[f"battery_thermal.{key}"] = (
                    f"{fs}: a constant battery efficiency: no temperature dependence"
                )
        else:
            base = vehicle

            def fit_at(curve):
                return fit_battery(base, curve, j_to_wh(bev.energy_j), envelope_cycles)

            temps, factors, rms = fit_resistance_factor(
                vehicle, d, source, fit_at, battery_fit["pack_resistance_ohm"]
            )
            thermal_src["battery_thermal.resistance_temp_c"] = (
                f"{fs}: pt_type.BEV.res.eff_interp (its temperatures)"
            )
            thermal_src["battery_thermal.resistance_factor"] = (
                "fitted: the pack resistance at each temperature of FASTSim's efficiency vs "
                "C-rate x temperature, over the resistance at the initial temperature"
            )
        tables["battery_thermal"] = dataclasses.replace(
            tables["battery_thermal"], resistance_temp_c=temps, resistance_factor=factors
        )
        battery_fit = {**battery_fit, "resistance_factor": dict(zip(temps, factors, strict=True))}
        battery_fit["resistance_rms_w"] = rms
        vehicle = dataclasses.replace(
            vehicle,
            **tables,
            meta={**vehicle.meta, "sources": {**vehicle.meta["sources"], **thermal_src}},
        )
    notes = []
    if gear_ratio is None or peak_torque_nm is None or max_speed_rpm is None:
        notes.append(
            "FASTSim has no gear ratio or torque/speed limits: the defaults used are "
            "assumptions; give the motor's published gear ratio, peak torque and maximum "
            "speed (options gear_ratio, peak_torque_nm, max_speed_rpm)"
        )
    summary = _import_summary(path.name, str(d.get("name")), motor_fit, battery_fit)
    vehicle = dataclasses.replace(vehicle, meta={**vehicle.meta, "import": summary})
    return FastsimImport(vehicle, motor_fit, battery_fit, notes)


__all__ = [
    "FastsimImport",
    "fastsim_motor_loss_w",
    "import_fastsim",
    "motor_curve",
    "read_fastsim_yaml",
]
