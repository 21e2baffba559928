"""Eco-driving through the library API: optimise UDDS, a route, and a small Pareto front.

Run: ``python examples/eco_driving.py [OUT_DIR]`` (default ``results/eco``).
"""

import sys
from pathlib import Path

import evplan
from evplan.ocp import optimize, pareto_front
from evplan.reports.eco import write_eco_report
from evplan.routes import load_route

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/eco")
vehicle = evplan.load_vehicle("nissan_leaf_30kwh")

# 1. same trip, same timing: every UDDS micro-trip keeps its distance and duration
nedc = evplan.load_cycle("nedc")
res = optimize(vehicle, cycle=nedc, mode="same-schedule")
print(res.comparison().round(4))
print(
    f"NEDC saving {res.saving_percent:.1f} %, re-simulation mismatch {res.mismatch_percent:+.3f} %"
)
res.write(out / "nedc")
write_eco_report(res, out / "nedc" / "eco_driving.pdf")

# 2. a hilly route with stop signs and a trip-time limit
route = load_route("hilly_commute")
r = optimize(vehicle, route=route, trip_time_s=600)
print(f"{route.name}: SOC drop {r.predicted_soc_drop * 100:.3f} %-pt in {r.duration_s:.0f} s")

# 3. SOC drop against trip time on the first ECE segment of NEDC
ece = nedc.microtrips()[2]
front = pareto_front(vehicle, ece, [55, 65, 80, 100])
for p in front:
    print(f"  limit {p.trip_time_limit_s:.0f} s -> {p.predicted_soc_drop * 100:.4f} %-pt")
