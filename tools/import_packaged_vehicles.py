"""Regenerate the packaged FASTSim-imported vehicles from the FASTSim files in tests/data.

Run: ``python tools/import_packaged_vehicles.py``. The numbers FASTSim does not have (gear
ratio, motor torque and speed limits, pack layout) are given here with their sources.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from evplan.importers.fastsim import import_fastsim
from evplan.model.params import Charging

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "tests" / "data" / "fastsim"
OUT = ROOT / "evplan" / "model" / "data" / "vehicles"

VEHICLES = {
    "fastsim_chevrolet_bolt_ev_2020": (
        "2020_chevrolet_bolt_ev.yaml",
        {
            "gear_ratio": 7.05,
            "peak_torque_nm": 360.0,
            "max_speed_rpm": 8810.0,
            "pack_voltage_v": 350.0,
            "cells_in_series": 96,
        },
        {
            "driveline.gear_ratio": "GM press release (2016): final drive ratio 7.05:1",
            "motor.peak_torque_nm": "GM press release (2016): 360 N m (266 lb-ft)",
            "motor.max_speed_rpm": "assumption: 8810 rpm, above the 8390 rpm its 145 km/h "
            "top speed needs at 7.05:1",
            "battery.cells_in_series": "GM (2016): 288 cells in 96 groups of 3 (96s3p)",
            "battery.cell_ocv_v": "assumption: 350 V nominal pack (96 NMC cells of about "
            "3.65 V), flat so that the coulomb count is FASTSim's energy count",
        },
    ),
    "fastsim_tesla_model_3_rwd_2022": (
        "2022_tesla_model_3_rwd.yaml",
        {"gear_ratio": 9.03, "peak_torque_nm": 404.0, "max_speed_rpm": 18000.0},
        {
            "driveline.gear_ratio": "Tesla Model 3 owner's manual: single-speed, gearbox "
            "ratio 9.03:1",
            "motor.peak_torque_nm": "approximate public figure for the 2021-22 RWD rear "
            "motor: 404 N m (not a Tesla datasheet)",
            "motor.max_speed_rpm": "approximate public figure: about 18 000 rpm for the "
            "Model 3 rear drive unit (not a Tesla datasheet)",
        },
    ),
    "fastsim_renault_zoe_ze50_2022": (
        "2022_renault_zoe_ze50_r135.yaml",
        {"peak_torque_nm": 245.0, "max_speed_rpm": 11300.0},
        {
            "motor.peak_torque_nm": "Renault (2019, R135 motor): 245 N m",
            "motor.max_speed_rpm": "assumption: 11 300 rpm, above the 10 800 rpm its "
            "140 km/h top speed needs at the assumed 9:1 ratio",
        },
    ),
}


#: The packaged vehicles at one temperature.
PACKAGED = tuple(VEHICLES)

#: The thermal variants: the same import with FASTSim's cabin, HVAC and pack thermal
#: model ("thrml" files); the packaged vehicles above stay at one temperature.
THERMAL = {
    "fastsim_chevrolet_bolt_ev_2020_thermal": "fastsim_chevrolet_bolt_ev_2020",
    "fastsim_tesla_model_3_rwd_2022_thermal": "fastsim_tesla_model_3_rwd_2022",
    "fastsim_nissan_leaf_30kwh_2016_thermal": "fastsim_nissan_leaf_30kwh_2016",
}
VEHICLES["fastsim_nissan_leaf_30kwh_2016"] = (
    "2016_nissan_leaf_30_kwh.yaml",
    {
        "gear_ratio": 8.1938,
        "peak_torque_nm": 254.0,
        "max_speed_rpm": 10390.0,
        "pack_voltage_v": 360.0,
        "cells_in_series": 96,
    },
    {
        "driveline.gear_ratio": "Nissan specification: single-speed reduction gear 8.1938",
        "motor.peak_torque_nm": "Nissan specification, EM57 motor: 254 N m",
        "motor.max_speed_rpm": "Nissan specification, EM57 motor: 10390 rpm",
        "battery.cells_in_series": "Nissan specification: 192 cells, 96 in series x 2 in "
        "parallel, 360 V nominal",
    },
)

#: Where the DC curves come from (the README credits it, as its licence asks).
OPEN_EV_DATA = (
    "Open EV Data (https://github.com/KilowattApp/open-ev-data), data/ev-data.json at "
    "commit 32d7dc5, MIT licence with attribution"
)
#: The DC charging curves (SOC -> kW at the charger) of the packaged vehicles, with the
#: entry they come from; FASTSim files have none. Displayed SOC is taken as evplan's SOC.
CHARGING = {
    "fastsim_chevrolet_bolt_ev_2020": (
        [0.0, 0.56, 0.68, 0.85, 1.0],
        [55.0, 38.0, 24.0, 16.0, 7.0],
        "entry 'Chevrolet Bolt 2020 66 kWh' (curated curve)",
    ),
    "fastsim_tesla_model_3_rwd_2022": (
        [0.0, 1.0],
        [170.0, 25.0],
        "entry 'Tesla Model 3 2022 RWD' (curated, two points only: a linear taper)",
    ),
    "fastsim_renault_zoe_ze50_2022": (
        [0.0, 0.52, 0.8, 1.0],
        [41.0, 46.0, 27.0, 22.0],
        "entry 'Renault Zoe 2019 R135 ZE50' (curated curve)",
    ),
}
CHARGING["fastsim_nissan_leaf_30kwh_2016"] = (
    [0.0, 0.8, 0.9, 1.0],
    [41.0, 47.0, 30.0, 10.0],
    "entry 'Nissan Leaf 2015 30 kWh' (curated curve)",
)
CHARGING_ASSUMPTIONS = {
    "charging.charging_efficiency": "assumption: 95 % of a DC charger's output reaches the "
    "battery terminals (cable and contactor losses; evplan default)",
    "charging.ac_power_w": "assumption: 7.4 kW single-phase AC (evplan default)",
}


def build(name: str):
    """The packaged vehicle ``name``: the FASTSim import, with its charging curve."""
    base = THERMAL.get(name, name)
    file, numbers, sources = VEHICLES[base]
    r = import_fastsim(SRC / file, name=name, sources=sources, thermal=name in THERMAL, **numbers)
    soc, kw, entry = CHARGING[base]
    meta = dict(r.vehicle.meta)
    meta["sources"] = {
        **meta.get("sources", {}),
        "charging.dc_soc": f"{OPEN_EV_DATA}: {entry}",
        "charging.dc_power_w": f"{OPEN_EV_DATA}: {entry}",
        **CHARGING_ASSUMPTIONS,
    }
    charging = Charging(dc_soc=tuple(soc), dc_power_w=tuple(1000.0 * k for k in kw))
    return dataclasses.replace(
        r, vehicle=dataclasses.replace(r.vehicle, charging=charging, meta=meta)
    )


def main() -> None:
    for name in [*PACKAGED, *THERMAL]:
        r = build(name)
        (OUT / f"{name}.toml").write_text(r.toml())
        print(f"{name}:\n{r.report()}\n")


if __name__ == "__main__":
    main()
