"""Where every number of an imported FASTSim vehicle comes from: one table.

:data:`SOURCES` maps each evplan parameter to its origin. A ``str`` entry is fixed; a
``(given, default)`` pair depends on whether the user gave the number to the importer (a
FASTSim file has no gear ratio, torque or speed limit, cell layout or pack voltage); a
``{"constant": ..., "table": ...}`` entry depends on FASTSim's battery efficiency kind. The
texts are formatted with the file name (``{fs}``), the defaults and the pack voltage.
"""

from __future__ import annotations

#: Text for a number the user gave the importer.
GIVEN = "given to the importer (FASTSim has no such number)"

SOURCES: dict[str, str | tuple[str, str] | dict[str, str]] = {
    "body.mass_kg": "{fs}: mass_kilograms",
    "body.drag_coefficient": "{fs}: chassis.drag_coef",
    "body.frontal_area_m2": "{fs}: chassis.frontal_area_square_meters",
    "body.rolling_resistance_coefficient": "{fs}: chassis.wheel_rr_coef",
    "body.wheel_radius_m": "{fs}: chassis.wheel_radius_meters",
    "body.wheel_inertia_kgm2": "{fs}: chassis.wheel_inertia_kilogram_square_meters x num_wheels",
    "environment.air_density_kgpm3": "FASTSim 3.1 SimParams f2_const_air_density: the density "
    "at its 180 m default elevation (read off its drag-power history)",
    "environment.gravity_mps2": "FASTSim 3.1's g (read off its rolling-resistance power)",
    "driveline.gear_ratio": (
        GIVEN,
        "assumption: {gear_ratio:g}, a typical single-speed BEV reduction (FASTSim has no "
        "gear ratio; it sets the torque/speed split of the loss fit only)",
    ),
    "driveline.final_drive_ratio": "included in gear_ratio",
    "driveline.transmission_efficiency": "{fs}: pt_type.BEV.transmission.eff_interp",
    "driveline.regen_gain": "FASTSim brakes regeneratively first, within the motor and "
    "battery limits",
    "motor.peak_torque_nm": (
        GIVEN,
        "assumption: peak power reached at a third of the maximum speed (FASTSim limits "
        "power only)",
    ),
    "motor.peak_power_w": "{fs}: pt_type.BEV.em.pwr_out_max_watts",
    "motor.max_speed_rpm": (
        GIVEN,
        "assumption: {max_speed_rpm:g} rpm (FASTSim has no speed limit)",
    ),
    "motor.rotor_inertia_kgm2": "FASTSim models no rotor inertia",
    "motor.copper_loss_coefficient_w_per_nm2": "fitted to FASTSim's efficiency vs power "
    "fraction over level driving (see [meta.import])",
    "motor.iron_loss_coefficient_w_per_radps": "fitted, as the copper loss coefficient",
    "motor.windage_loss_coefficient_w_per_radps3": "fitted, as the copper loss coefficient",
    "motor.loss_scale": "1: losses as fitted",
    "battery.cells_in_series": (
        GIVEN,
        "assumption: FASTSim has no cell layout; with its energy-based battery the layout "
        "sets current and voltage, not energy",
    ),
    "battery.cells_in_parallel": "1: the capacity is given per string",
    "battery.cell_capacity_ah": "{fs}: pt_type.BEV.res.energy_capacity_joules / 3600 / the "
    "{pack_voltage_v:g} V pack voltage",
    "battery.cell_resistance_ohm": {
        "constant": "negligible: FASTSim's constant efficiency carries the loss "
        "(charge/discharge efficiency)",
        "table": "fitted: pack I² R against FASTSim's efficiency vs C-rate at "
        "{temperature_c:.1f} degC (see [meta.import])",
    },
    "battery.cell_ocv_soc": "flat curve: FASTSim's SOC is energy-based",
    "battery.cell_ocv_v": (
        GIVEN + ": {pack_voltage_v:g} V pack / {cells_in_series} cells, flat so that the "
        "coulomb count is FASTSim's energy count",
        "assumption: {pack_voltage_v:g} V pack / {cells_in_series} cells, flat so that the "
        "coulomb count is FASTSim's energy count",
    ),
    "battery.charge_efficiency": {
        "constant": "{fs}: pt_type.BEV.res.eff_interp (one-way)",
        "table": "1: the fitted resistance carries the loss",
    },
    "battery.discharge_efficiency": {
        "constant": "{fs}: pt_type.BEV.res.eff_interp (one-way)",
        "table": "1: the fitted resistance carries the loss",
    },
    "battery.max_discharge_power_w": "{fs}: pt_type.BEV.res.pwr_out_max_watts",
    "battery.max_charge_power_w": "{fs}: pt_type.BEV.res.pwr_out_max_watts (FASTSim uses it "
    "both ways)",
    "battery.initial_soc": "{fs}: pt_type.BEV.res.max_soc (FASTSim starts a BEV full)",
    "battery.min_soc": "{fs}: pt_type.BEV.res.min_soc",
    "battery.max_soc": "{fs}: pt_type.BEV.res.max_soc",
    "auxiliaries.power_w": "{fs}: pwr_aux_base_watts",
}

#: Which importer option decides a ``(given, default)`` entry.
OPTION_OF = {
    "driveline.gear_ratio": "gear_ratio",
    "motor.peak_torque_nm": "peak_torque_nm",
    "motor.max_speed_rpm": "max_speed_rpm",
    "battery.cells_in_series": "cells_in_series",
    "battery.cell_ocv_v": "pack_voltage_v",
}


def sources(given: dict[str, object], efficiency: str, **fields: object) -> dict[str, str]:
    """The ``[meta.sources]`` table of one import.

    Parameters
    ----------
    given : dict
        The importer's options (None where the user gave nothing).
    efficiency : {"constant", "table"}
        FASTSim's battery efficiency kind.
    **fields
        Values for the texts' placeholders (``fs``, ``gear_ratio``, ...).
    """
    out = {}
    for key, entry in SOURCES.items():
        if isinstance(entry, tuple):
            entry = entry[0] if given.get(OPTION_OF[key]) is not None else entry[1]
        elif isinstance(entry, dict):
            entry = entry[efficiency]
        out[key] = entry.format(**fields)
    return out
