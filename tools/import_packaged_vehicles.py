"""Regenerate the packaged FASTSim-imported vehicles from the FASTSim files in tests/data.

Run: ``python tools/import_packaged_vehicles.py``. The numbers FASTSim does not have (gear
ratio, motor torque and speed limits, pack layout) are given here with their sources.
"""

from __future__ import annotations

from pathlib import Path

from evplan.importers.fastsim import import_fastsim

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


def main() -> None:
    for name, (file, numbers, sources) in VEHICLES.items():
        r = import_fastsim(SRC / file, name=name, sources=sources, **numbers)
        (OUT / f"{name}.toml").write_text(r.toml())
        print(f"{name}:\n{r.report()}\n")


if __name__ == "__main__":
    main()
