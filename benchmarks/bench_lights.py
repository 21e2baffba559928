"""Traffic lights and receding-horizon replanning: the figures of the lights issue.

Run: ``python benchmarks/bench_lights.py`` (about a minute). Wall times on this machine.

* three_lights at several trip times: window sequences (feasible / solved), the chosen
  windows against exhaustive enumeration, total time, savings against both baselines;
* the replanning loop (30-s horizon at 1-s steps): per-replan solve time (median of the
  run, 95th percentile, max; median over 3 runs), energy gap against the full-horizon
  optimum, undisturbed and disturbed.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

import evplan
from evplan.ocp import optimize_lights
from evplan.ocp.replan import Disturbance, replan
from evplan.routes import load_route

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")
ROUTE = load_route("three_lights")


def lights() -> None:
    print("three_lights, nissan_leaf_30kwh: window choice (default: exhaustive up to 12)")
    print(
        " T [s] | feasible | default picks = exhaustive | default s | exhaustive s | "
        "saving vs rule / lights-blind [%] | stops rule / blind / optimum"
    )
    for T in (300.0, 400.0, 520.0, 600.0):
        t0 = time.perf_counter()
        res = optimize_lights(LEAF, ROUTE, T)
        t_def = time.perf_counter() - t0
        t0 = time.perf_counter()
        every = optimize_lights(LEAF, ROUTE, T, max_sequences=10_000, baselines=False)
        t_all = time.perf_counter() - t0
        s = res.summary()
        same = res.windows == every.windows
        print(
            f" {T:5.0f} | {res.n_sequences:8d} | {same!s:>26} | {t_def:9.2f} | "
            f"{t_all:12.2f} | {s['saving_vs_stop_at_red_percent']:6.1f} / "
            f"{s['saving_vs_lights_blind_percent']:5.1f}{'':>21} | {res.rule_stops} / "
            f"{res.blind_stops} / {s['optimal_red_light_stops']:.0f}"
        )


def replanning() -> None:
    plan = optimize_lights(LEAF, ROUTE, 300.0, baselines=False).optimum
    cases = {
        "undisturbed": [],
        "gust + lead + light shift": [
            Disturbance("gust", 30, 60, 10.0),
            Disturbance("lead", 100, 130, 6.0),
            Disturbance("light", 150, 150, 10.0, light=3),
        ],
    }
    print("\nreplanning three_lights at 300 s, 30-s horizon at 1-s steps (3 runs each)")
    print(" case | replans | median ms (3 runs) | p95 ms | max ms | failed | energy gap [%]")
    for name, dist in cases.items():
        med, p95, mx = [], [], []
        for _ in range(3):
            res = replan(LEAF, ROUTE, 300.0, disturbances=dist, plan=plan)
            t = res.trace["solve_time_s"].to_numpy() * 1e3
            med.append(float(np.median(t)))
            p95.append(float(np.percentile(t, 95)))
            mx.append(float(t.max()))
        s = res.summary()
        print(
            f" {name} | {s['replans']} | {statistics.median(med):.1f} "
            f"({', '.join(f'{m:.1f}' for m in med)}) | {statistics.median(p95):.1f} | "
            f"{max(mx):.1f} | {s['replans_failed']} | {s['energy_gap_percent']:+.3f}"
        )


if __name__ == "__main__":
    lights()
    replanning()
