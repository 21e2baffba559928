"""The thermal part of a FASTSim 3 "thrml" BEV file: cabin, HVAC and battery temperature.

What maps **exactly** (the same equations, the same numbers):

* ``cabin.LumpedCabin``: heat capacitance, length, width, shell and stopped heat transfer
  coefficients (evplan's :func:`evplan.model.equations.cabin_conductance` is FASTSim's
  flat-plate-in-series-with-shell form; the air properties are straight-line fits);
* ``RESLumpedThermal``: heat capacitance, conductances to ambient and cabin;
* HVAC: cabin set point, thermal power cap, electrical caps (cabin and pack), COP as a
  fraction of Carnot's with a 5 K least lift, heat source (resistance heater or heat
  pump), the pack's lower and upper conditioning temperatures (set point ∓ deadband).

What is translated, with the form stated:

* **The controller.** FASTSim: a PID with a deadband per zone. evplan: a proportional
  controller (FASTSim's P gain for the cabin) on top of the heat the cabin loses at its
  set point, so it settles on the set point without an integral state; the pack is
  conditioned proportionally (``pack_gain_w_per_k``) outside its band. The effect on
  cabin temperature and HVAC energy is measured against FASTSim's runs
  (``tests/test_thermal_fastsim.py``, docs/thermal.md).
* **Battery efficiency over temperature.** FASTSim: ``η(C-rate, T)``, the loss ``|P|(1 −
  η)``. evplan: ``I² R(T)``; the pack resistance is fitted at every temperature of the
  table as at the initial temperature (:func:`evplan.importers.fastsim.fit.fit_battery`),
  and ``resistance_factor`` is their ratio to the resistance at the initial temperature.
"""

from __future__ import annotations

import numpy as np

from evplan.errors import InputError
from evplan.importers.fastsim.reader import battery_curve, get_value
from evplan.model.params import BatteryThermal, Cabin, Hvac, Vehicle
from evplan.units import k_to_c

#: The pack controller gain evplan uses for FASTSim's PI pack conditioning [W/K]: it
#: reaches the electrical cap within 5 K of the band, as FASTSim's integral term does
#: within minutes.
PACK_GAIN_W_PER_K = 1000.0


def has_thermal(d: dict) -> bool:
    """Whether the file has a lumped cabin, an HVAC and a lumped battery thermal model."""
    res = ((d.get("pt_type") or {}).get("BEV") or {}).get("res") or {}
    thrml = res.get("thrml")
    return (
        isinstance(d.get("cabin"), dict)
        and "LumpedCabin" in d["cabin"]
        and isinstance(d.get("hvac"), dict)
        and bool({"LumpedCabin", "LumpedCabinAndRES"} & set(d["hvac"]))
        and isinstance(thrml, dict)
        and "RESLumpedThermal" in thrml
    )


def thermal_tables(d: dict, source: str, fs: str) -> tuple[dict, dict[str, str]]:
    """The ``[cabin]``, ``[hvac]`` and ``[battery_thermal]`` tables of a thrml file
    (resistance factor still 1: see :func:`fit_resistance_factor`), and their sources."""
    cab = "cabin.LumpedCabin."
    rth = "pt_type.BEV.res.thrml.RESLumpedThermal."
    kind = "LumpedCabinAndRES" if "LumpedCabinAndRES" in d["hvac"] else "LumpedCabin"
    hv = f"hvac.{kind}."
    both = kind == "LumpedCabinAndRES"

    def g(path):
        return get_value(d, path, source)

    def heat_source(path):
        name = get_value(d, path, source, kind=str)
        if name not in ("ResistanceHeater", "HeatPump"):
            raise InputError(
                f"{path}: evplan models ResistanceHeater and HeatPump, got {name!r}",
                source=source,
            )
        return "heat_pump" if name == "HeatPump" else "resistance"

    src: dict[str, str] = {}

    def take(key, path, value=None, note=""):
        src[key] = f"{fs}: {path}{note}"
        return g(path) if value is None else value

    cabin = Cabin(
        heat_capacity_j_per_k=take(
            "cabin.heat_capacity_j_per_k", cab + "heat_capacitance_joules_per_kelvin"
        ),
        length_m=take("cabin.length_m", cab + "length_meters"),
        width_m=take("cabin.width_m", cab + "width_meters"),
        shell_htc_w_per_m2k=take(
            "cabin.shell_htc_w_per_m2k", cab + "cab_shell_htc_to_amb_watts_per_square_meter_kelvin"
        ),
        stopped_htc_w_per_m2k=take(
            "cabin.stopped_htc_w_per_m2k", cab + "cab_htc_to_amb_stop_watts_per_square_meter_kelvin"
        ),
    )
    set_k = g(hv + ("te_set_cab_kelvin" if both else "te_set_kelvin"))
    src["hvac.set_point_c"] = f"{fs}: {hv}{'te_set_cab_kelvin' if both else 'te_set_kelvin'}"
    kw = {
        "set_point_c": float(k_to_c(set_k)),
        "gain_w_per_k": take(
            "hvac.gain_w_per_k",
            hv + ("p_cabin_watts_per_kelvin" if both else "p_watts_per_kelvin"),
            note=" (the P gain; its I and D terms are not modelled)",
        ),
        "heat_source": heat_source(hv + ("cabin_heat_source" if both else "heat_source")),
        "max_thermal_power_w": take("hvac.max_thermal_power_w", hv + "pwr_thrml_max_watts"),
        "deadband_k": take(
            "hvac.deadband_k", hv + ("te_deadband_cab_kelvin" if both else "te_deadband_kelvin")
        ),
        "max_electrical_power_w": take(
            "hvac.max_electrical_power_w",
            hv + ("pwr_aux_for_hvac_cab_max_watts" if both else "pwr_aux_for_hvac_max_watts"),
        ),
        "cop_fraction_of_ideal": take("hvac.cop_fraction_of_ideal", hv + "frac_of_ideal_cop"),
        "cop_lift": "cabin",
        "min_lift_k": 5.0,
        "max_cop": 20.0,
        "pack_gain_w_per_k": PACK_GAIN_W_PER_K,
    }
    src["hvac.heat_source"] = f"{fs}: {hv}{'cabin_heat_source' if both else 'heat_source'}"
    src["hvac.cop_lift"] = (
        "FASTSim 3.1 (hvac_sys_for_lumped_cabin*.rs): the COP's lift is the cabin's"
    )
    src["hvac.min_lift_k"] = (
        "FASTSim 3.1 (hvac_sys_for_lumped_cabin*.rs): COP from a lift of 5 K at least"
    )
    src["hvac.max_cop"] = (
        "FASTSim 3.1 caps the COP through the 5 K least lift only (cap 20: not binding)"
    )
    src["hvac.pack_gain_w_per_k"] = (
        "evplan's proportional pack controller in place of FASTSim's PI (see the importer)"
    )
    if both:
        set_res = g(hv + "te_set_res_kelvin")
        band = g(hv + "te_deadband_res_kelvin")
        kw["pack_heat_below_c"] = float(k_to_c(set_res - band))
        kw["pack_cool_above_c"] = float(k_to_c(set_res + band))
        kw["pack_max_electrical_power_w"] = take(
            "hvac.pack_max_electrical_power_w", hv + "pwr_aux_for_hvac_res_max_watts"
        )
        for key in ("hvac.pack_heat_below_c", "hvac.pack_cool_above_c"):
            src[key] = f"{fs}: {hv}te_set_res_kelvin ∓ te_deadband_res_kelvin"
    else:
        kw["pack_max_electrical_power_w"] = 0.0
        src["hvac.pack_max_electrical_power_w"] = f"{fs}: a cabin-only HVAC ({kind}): none"
        src["hvac.pack_heat_below_c"] = "not used (no pack conditioning)"
        src["hvac.pack_cool_above_c"] = "not used (no pack conditioning)"
    if not both and kw["heat_source"] == "resistance":
        # FASTSim 3.1.0's cabin-only HVAC does not apply its auxiliary cap to a resistance
        # heater (its Leaf heats at 15 kW from the battery): the thermal cap binds
        kw["max_electrical_power_w"] = kw["max_thermal_power_w"]
        src["hvac.max_electrical_power_w"] = (
            f"{fs}: {hv}pwr_thrml_max_watts (FASTSim 3.1.0's cabin-only HVAC does not cap a "
            "resistance heater's electrical power by pwr_aux_for_hvac_max_watts)"
        )
    hvac = Hvac(**kw)
    battery_thermal = BatteryThermal(
        heat_capacity_j_per_k=take(
            "battery_thermal.heat_capacity_j_per_k", rth + "heat_capacitance_joules_per_kelvin"
        ),
        conductance_to_ambient_w_per_k=take(
            "battery_thermal.conductance_to_ambient_w_per_k",
            rth + "conductance_to_amb_watts_per_kelvin",
        ),
        conductance_to_cabin_w_per_k=take(
            "battery_thermal.conductance_to_cabin_w_per_k",
            rth + "conductance_to_cab_watts_per_kelvin",
        ),
    )
    src["battery_thermal.min_temp_c"] = "evplan default: -30 °C (a plan's lower pack limit)"
    src["battery_thermal.max_temp_c"] = "evplan default: 55 °C (a plan's upper pack limit)"
    src["environment.ambient_temp_c"] = "evplan default: 22 °C (FASTSim's thrml files' state)"
    src["environment.solar_load_w"] = "evplan default: 0 W, no sun (FASTSim's cycles carry none)"
    return {"cabin": cabin, "hvac": hvac, "battery_thermal": battery_thermal}, src


def resistance_temperatures(d: dict, source: str) -> np.ndarray:
    """The temperatures [°C] of the file's C-rate × temperature efficiency table."""
    node = get_value(d, "pt_type.BEV.res.eff_interp", source, kind=object)
    if not (isinstance(node, dict) and "CRateTemperature" in node):
        return np.array([])
    return np.asarray(node["CRateTemperature"]["data"]["grid"][1], dtype=float)


def fit_resistance_factor(
    vehicle: Vehicle, d: dict, source: str, fit, r_ref_ohm: float
) -> tuple[tuple[float, ...], tuple[float, ...], dict]:
    """The pack resistance fitted at every temperature of the efficiency table, as a
    factor on the resistance at the initial temperature ``r_ref_ohm``.

    ``fit(curve) -> (vehicle, info)`` is the battery fit at one temperature's curve.
    Returns the temperatures [°C], the factors [-] and per temperature the fit's RMS [W].
    """
    temps = resistance_temperatures(d, source)
    if temps.size == 0:
        return (22.0,), (1.0,), {}
    eff = get_value(d, "pt_type.BEV.res.eff_interp", source, kind=object)
    factors, rms = [], {}
    for t in temps:
        _, info = fit(battery_curve(eff, float(t), source))
        factors.append(info["pack_resistance_ohm"] / r_ref_ohm)
        rms[f"{t:g}"] = info["rms_w"]
    return tuple(float(t) for t in temps), tuple(float(f) for f in factors), rms
