"""Regenerate the FASTSim thermal reference runs that ``tests/test_thermal_fastsim.py``
compares with.

Run (needs ``pip install fastsim==3.1.0``; evplan itself never imports fastsim)::

    python tools/fastsim_thermal_reference.py

For each of FASTSim 3.1.0's thermal BEVs ("2016 Nissan Leaf 30 kWh thrml.yaml", "2020
Chevrolet Bolt EV thrml.yaml", "2022 Tesla Model 3 RWD thrml.yaml"), cold- or hot-soaked
(cabin and battery at the ambient temperature), on UDDS and HWFET three times back to
back at -20, -6.7, 22 and 35 °C, it writes FASTSim's history every 10 s into
``tests/data/fastsim_thermal/<vehicle>_<cycle>x3_<T>C.csv``: time, SOC, cabin and battery
temperature, HVAC heat to the cabin and the battery and their electrical power.
FASTSim is BSD-3-Clause licensed (NREL); the files are its outputs, thinned, not changed.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import fastsim as fsim
import numpy as np
import pandas as pd

OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "fastsim_thermal"
VEHICLES = {
    "leaf": "2016 Nissan Leaf 30 kWh thrml.yaml",
    "bolt": "2020 Chevrolet Bolt EV thrml.yaml",
    "model3": "2022 Tesla Model 3 RWD thrml.yaml",
}
TEMPS_C = (-20.0, -6.7, 22.0, 35.0)
K0 = 273.15
EVERY_S = 10


def soaked(resource: str, t_k: float) -> tuple[fsim.Vehicle, str]:
    d = fsim.Vehicle.from_resource(resource).to_dict()
    for node in (d["cabin"]["LumpedCabin"]["state"],):
        node["temperature_kelvin"] = node["temp_prev_kelvin"] = t_k
    pt = next(iter(d["pt_type"]))
    rs = d["pt_type"][pt]["res"]["thrml"]["RESLumpedThermal"]["state"]
    rs["temperature_kelvin"] = rs["temp_prev_kelvin"] = t_k
    return fsim.Vehicle.from_dict(d), pt


def cycle(name: str, reps: int, t_k: float) -> fsim.Cycle:
    cd = fsim.Cycle.from_resource(f"{name}.csv").to_dict()
    keys = [k for k, v in cd.items() if isinstance(v, list) and len(v) == len(cd["time_seconds"])]
    out = {k: list(cd[k]) for k in keys}
    t0 = np.asarray(cd["time_seconds"])
    for _ in range(1, reps):
        shift = out["time_seconds"][-1]
        for k in keys:
            out[k].extend(list(t0[1:] + shift) if k == "time_seconds" else list(cd[k][1:]))
    out["temp_amb_air_kelvin"] = [t_k] * len(out["time_seconds"])
    t, v = np.asarray(out["time_seconds"]), np.asarray(out["speed_meters_per_second"])
    out["dist_meters"] = np.concatenate(
        [[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))]
    ).tolist()
    return fsim.Cycle.from_dict({**cd, **out})


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for slug, res in VEHICLES.items():
        for cname in ("udds", "hwfet"):
            for t_c in TEMPS_C:
                veh, pt = soaked(res, t_c + K0)
                sd = fsim.SimDrive(veh, cycle(cname, 3, t_c + K0))
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", DeprecationWarning)
                    sd.walk()
                df = sd.to_dataframe()
                hv = next(c for c in df.columns if c.startswith("veh.hvac.")).split(".history.")[0]
                rth = f"veh.pt_type.{pt}.res.thrml.RESLumpedThermal.history."

                def col(name, default=0.0, df=df):
                    return df[name] if name in df.columns else default

                both = hv.endswith("LumpedCabinAndRES")
                out = pd.DataFrame(
                    {
                        "time_s": df["cyc.time_seconds"],
                        "soc": df[f"veh.pt_type.{pt}.res.history.soc"],
                        "cabin_temp_c": df["veh.cabin.LumpedCabin.history.temperature_kelvin"] - K0,
                        "pack_temp_c": df[rth + "temperature_kelvin"] - K0,
                        "cabin_hvac_heat_w": col(f"{hv}.history.pwr_thrml_hvac_to_cabin_watts"),
                        "pack_hvac_heat_w": col(f"{hv}.history.pwr_thrml_hvac_to_res_watts"),
                        "hvac_power_w": col(
                            f"{hv}.history.pwr_aux_for_{'cab_' if both else ''}hvac_watts"
                        )
                        + col(f"{hv}.history.pwr_aux_for_res_hvac_watts"),
                    }
                )
                # energies as running integrals (so the thinned file keeps them exactly)
                dt = np.diff(out["time_s"].to_numpy(), prepend=0.0)
                out["hvac_energy_j"] = np.cumsum(out["hvac_power_w"].to_numpy() * dt)
                thin = (
                    out.iloc[::EVERY_S]
                    if len(out) % EVERY_S == 1
                    else pd.concat([out.iloc[::EVERY_S], out.iloc[[-1]]])
                )
                name = f"{slug}_{cname}x3_{t_c:+.1f}C.csv"
                thin.to_csv(OUT / name, index=False, float_format="%.8g")
                print(name, f"SOC drop {out.soc.iloc[0] - out.soc.iloc[-1]:.4f}")


if __name__ == "__main__":
    main()
