"""Trips across charges: planning time, the margin over the baselines, and what the
coarse legs cost in accuracy.

Run: ``python benchmarks/bench_trip.py``. Prints, for each packaged production vehicle on
the packaged ``long_highway`` (500 km, 8 chargers), the planning time (median of 3, the
whole ``plan_trip`` call), the plan's total time against its DP bound, the rule planner
and the fixed 100 km/h cruise. Then, on one leg (62-118 km at 110 km/h, Leaf): the SOC
drop on the 10-m leg grid against a 2-m grid, and against the fine eco-driving OCP
(``evplan.optimize`` on the leg at the same trip time), which is what the cruise-speed
legs give away.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
import warnings

import evplan
from evplan.ocp import charging
from evplan.ocp.charging import drive, plan_trip
from evplan.units import kmh_to_mps

VEHICLES = (
    "nissan_leaf_30kwh",
    "fastsim_chevrolet_bolt_ev_2020",
    "fastsim_tesla_model_3_rwd_2022",
    "fastsim_renault_zoe_ze50_2022",
)


def hm(s: float) -> str:
    h, m = divmod(round(s / 60), 60)
    return f"{h} h {m:02d}"


def leg_route(route, a: float, b: float):
    """The stretch ``a``..``b`` of ``route`` as a route of its own (limits, elevation)."""
    import numpy as np

    limits = tuple(
        (max(lo, a) - a, min(hi, b) - a, v) for lo, hi, v in route.limits if hi > a and lo < b
    )
    d = np.linspace(a, b, 60)
    z = np.interp(d, route.elevation_distance_m, route.elevation_m)
    return dataclasses.replace(
        route,
        name="leg",
        length_m=b - a,
        limits=limits,
        stops=(),
        chargers=(),
        elevation_distance_m=tuple(d - a),
        elevation_m=tuple(z),
    )


def main() -> None:
    warnings.simplefilter("ignore")
    print("long_highway (500 km, 8 chargers): plan | DP bound | rule planner | fixed 100 km/h")
    for name in VEHICLES:
        times, res = [], None
        for _ in range(3):
            t0 = time.perf_counter()
            res = plan_trip(name, "long_highway")
            times.append(time.perf_counter() - t0)
        p = res.plan
        rule = res.rule.total_time_s if res.rule else float("nan")
        fixed = res.fixed.total_time_s if res.fixed else float("nan")
        print(
            f"  {name:<32} planned in {statistics.median(times):.2f} s: {hm(p.total_time_s)} "
            f"({p.stops_made} stop{'s' if p.stops_made != 1 else ''}) | {hm(res.dp_total_s)} | "
            f"{hm(rule)} "
            f"(plan {(rule - p.total_time_s) / 60:+.1f} min) | {hm(fixed)} "
            f"(plan {(fixed - p.total_time_s) / 60:+.1f} min)"
        )
    bolt = "fastsim_chevrolet_bolt_ev_2020"
    fast = plan_trip(bolt, "long_highway")
    allowed = fast.plan.total_time_s + 28 * 60.0
    eco = plan_trip(bolt, "long_highway", objective="energy", latest_arrival_s=allowed)
    nan = float("nan")
    kwh = {k: r.energy_wh / 1000.0 for k, r in (("rule", eco.rule), ("fixed", eco.fixed)) if r}
    print(
        f"Bolt, least energy within {hm(allowed)}: {hm(eco.plan.total_time_s)} and "
        f"{eco.plan.energy_wh / 1000:.1f} kWh, against the fastest plan's "
        f"{hm(fast.plan.total_time_s)} and {fast.plan.energy_wh / 1000:.1f} kWh "
        f"({100 * (eco.plan.energy_wh / fast.plan.energy_wh - 1):+.1f} %); rule planner "
        f"{kwh.get('rule', nan):.1f} kWh, fixed 100 km/h {kwh.get('fixed', nan):.1f} kWh"
    )
    leaf = evplan.load_vehicle("nissan_leaf_30kwh")
    route = evplan.load_route("long_highway")
    a, b, v = 62_000.0, 118_000.0, kmh_to_mps(110.0)
    coarse = evplan.simulate(leaf, drive(route, a, b, [(a, b, v)])).summary
    old = charging.LEG_GRID_M
    charging.LEG_GRID_M = 2.0
    fine = evplan.simulate(leaf, drive(route, a, b, [(a, b, v)])).summary
    charging.LEG_GRID_M = old
    print(
        f"leg 62-118 km at 110 km/h: SOC drop {coarse['soc_drop'] * 100:.3f} %-pt on the 10-m "
        f"grid, {fine['soc_drop'] * 100:.3f} on a 2-m grid "
        f"({100 * (coarse['soc_drop'] / fine['soc_drop'] - 1):+.2f} %); time "
        f"{coarse['duration_s']:.1f} s vs {fine['duration_s']:.1f} s"
    )
    t0 = time.perf_counter()
    opt = evplan.optimize(leaf, route=leg_route(route, a, b), trip_time_s=coarse["duration_s"])
    ocp = opt.resimulated_soc_drop
    print(
        f"the fine eco-driving OCP on that leg at the same time ({coarse['duration_s']:.0f} s, "
        f"{time.perf_counter() - t0:.1f} s to solve, {opt.status}): SOC drop {ocp * 100:.3f} "
        f"%-pt: {100 * (1 - ocp / coarse['soc_drop']):.2f} % less than the cruise leg"
    )


if __name__ == "__main__":
    main()
