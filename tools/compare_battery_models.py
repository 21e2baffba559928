"""R-int against the dual-polarisation (2-RC) battery: US06 and an eco-driving optimum.

Run: ``python tools/compare_battery_models.py``; prints the tables quoted in
``docs/battery_models.md``. The two vehicles differ only in the cell model
(``nissan_leaf_30kwh`` and ``nissan_leaf_30kwh_2rc``).
"""

from __future__ import annotations

import numpy as np

import evplan
from evplan.ocp import optimize
from evplan.routes import load_route

VEHICLES = ("nissan_leaf_30kwh", "nissan_leaf_30kwh_2rc")


def steady_climb() -> evplan.DriveCycle:
    """100 km/h up a 4 % grade for 10 minutes (ramps of 20 s): a sustained load."""
    t = np.arange(0.0, 641.0)
    v = np.clip(np.minimum(t, 640 - t) / 20, 0, 1) * 100 / 3.6
    return evplan.DriveCycle(
        name="climb_100kmh_4pct", time_s=t, speed_mps=v, grade=np.full(t.size, 0.04)
    )


def us06_rows(cyc=None):
    cyc = cyc or evplan.load_cycle("us06")
    rows = {}
    for name in VEHICLES:
        r = evplan.simulate(evplan.load_vehicle(name), cyc)
        ts, s = r.timeseries, r.summary
        sag = (ts.ocv_v - ts.terminal_voltage_v).to_numpy()
        rows[name] = {
            "SOC drop [%-pt]": 100 * s["soc_drop"],
            "peak current [A]": s["max_battery_current_a"],
            "peak regen current [A]": s["min_battery_current_a"],
            "min terminal voltage [V]": s["min_terminal_voltage_v"],
            "max sag OCV - terminal [V]": float(sag.max()),
            "max polarisation [V]": float(ts.polarization_voltage_v.abs().max()),
            "battery loss [Wh]": r.audit["battery_loss_wh"],
            "energy at terminals [Wh]": s["battery_energy_wh"],
        }
    return rows


def ocp_rows(route_name="hilly_commute", trip_time_s=600.0):
    route = load_route(route_name)
    rows, profiles = {}, {}
    for name in VEHICLES:
        res = optimize(evplan.load_vehicle(name), route=route, trip_time_s=trip_time_s)
        assert res.success, res.message
        rows[name] = {
            "optimal SOC drop [%-pt]": 100 * res.resimulated_soc_drop,
            "reference drive [%-pt]": 100 * res.baseline.summary["soc_drop"],
            "saving [%]": res.saving_percent,
            "mismatch OCP vs simulate [%]": res.mismatch_percent,
            "peak current [A]": res.simulation.summary["max_battery_current_a"],
            "iterations": res.iterations,
        }
        profiles[name] = res.simulation.timeseries
    a, b = (profiles[n] for n in VEHICLES)
    grid = np.linspace(0, min(a.distance_m.iloc[-1], b.distance_m.iloc[-1]), 2000)
    va = np.interp(grid, a.distance_m, a.speed_mps)
    vb = np.interp(grid, b.distance_m, b.speed_mps)
    return rows, float(np.max(np.abs(va - vb)) * 3.6), float(np.sqrt(np.mean((va - vb) ** 2)) * 3.6)


def table(rows):
    names = list(rows)
    keys = list(rows[names[0]])
    out = ["| | " + " | ".join(names) + " | change |", "|---|" + "---|" * (len(names) + 1)]
    for k in keys:
        x, y = (rows[n][k] for n in names)
        ch = f"{100 * (y - x) / abs(x):+.1f} %" if x else ""
        out.append(f"| {k} | {x:.4g} | {y:.4g} | {ch} |")
    return "\n".join(out)


if __name__ == "__main__":
    print("US06\n" + table(us06_rows()))
    print("\n100 km/h up 4 % for 10 min\n" + table(us06_rows(steady_climb())))
    rows, dmax, drms = ocp_rows()
    print("\nhilly_commute, 600 s\n" + table(rows))
    print(f"\noptimal speed profiles differ by at most {dmax:.2f} km/h (RMS {drms:.2f} km/h)")
