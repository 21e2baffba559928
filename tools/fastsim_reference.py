"""Regenerate the FASTSim reference data that ``tests/test_importers_fastsim.py`` compares with.

Run (needs ``pip install fastsim==3.1.0``; evplan itself never imports fastsim)::

    python tools/fastsim_reference.py

For every battery-electric vehicle that FASTSim 3.1.0 ships it writes, into
``tests/data/fastsim/``, the vehicle file exactly as ``Vehicle.to_yaml()`` gives it and, for
UDDS and HWFET (FASTSim's own cycle resources), one CSV per cycle with FASTSim's per-step
history: speed, tractive (wheel) power, transmission input (motor shaft) power, motor
electrical power, battery electrical and chemical power, auxiliary power and SOC.
FASTSim is BSD-3-Clause licensed (NREL); the files are its outputs, unmodified.
"""

from __future__ import annotations

from pathlib import Path

import fastsim as fsim
import pandas as pd

OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "fastsim"
CYCLES = {"udds": "udds.csv", "hwfet": "hwfet.csv"}


def slug(name: str) -> str:
    return name.removesuffix(".yaml").removesuffix(" thrml").replace(" ", "_").lower()


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for res in fsim.Vehicle.list_resources():
        veh = fsim.Vehicle.from_resource(str(res))
        text = veh.to_yaml()
        if "BEV:" not in text.split("pt_type:", 1)[1][:20]:
            continue
        s = slug(Path(res).name)
        (OUT / f"{s}.yaml").write_text(text)
        for cname, cres in CYCLES.items():
            v = fsim.Vehicle.from_resource(str(res))
            v.set_save_interval(1)
            sd = fsim.SimDrive(v, fsim.Cycle.from_resource(cres))
            sd.run()
            d = sd.to_dict()
            h = d["veh"]["history"]
            bev = d["veh"]["pt_type"]["BEV"]
            em, tr, rs = bev["em"]["history"], bev["transmission"]["history"], bev["res"]["history"]
            df = pd.DataFrame(
                {
                    "time_s": h["time_seconds"],
                    "speed_mps": h["speed_ach_meters_per_second"],
                    "cycle_speed_mps": d["cyc"]["speed_meters_per_second"],
                    "wheel_power_w": h["pwr_tractive_watts"],
                    "motor_shaft_power_w": tr["pwr_in_watts"],
                    "motor_electric_power_w": em["pwr_elec_prop_in_watts"],
                    "battery_electric_power_w": rs["pwr_out_electrical_watts"],
                    "battery_chemical_power_w": rs["pwr_out_chemical_watts"],
                    "aux_power_w": h["pwr_aux_watts"],
                    "soc": rs["soc"],
                }
            )
            df.to_csv(OUT / f"{s}_{cname}.csv", index=False, float_format="%.15g")
            soc = df.soc.to_numpy()
            print(f"{s} {cname}: {len(df)} steps, SOC {soc[0]:.4f} -> {soc[-1]:.4f}")


if __name__ == "__main__":
    main()
