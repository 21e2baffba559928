"""The timing goals of the solves issue, measured in one run, one row per goal and solver.

Run: ``python benchmarks/bench_goals.py`` (about two minutes). Wall times on this machine,
medians of 3 (the first call of each, which compiles or loads the kernels, is not
counted). The solver column: IPOPT (MUMPS), the solver evplan offers, and FATROP, which
evplan refuses with its reason (printed) until a stage-ordered transcription exists.

* a UDDS same-schedule plan, end to end through ``optimize`` (build included);
* a 10-point Pareto front with the default limits (UDDS), the fastest trip included;
* one replan of three_lights' 30-s horizon (median over the undisturbed closed loop);
* a re-solve of the rest of three_lights from states along its plan (build included);
* the traffic-light plan of a 6-light red wave at 650 s (462 feasible window sequences),
  the whole ``optimize`` call with both baselines.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from bench_lights import red_wave  # the test suite's red wave (this folder)

import evplan
from evplan.errors import InputError
from evplan.ocp import optimize, pareto
from evplan.ocp.problem import check_solver
from evplan.ocp.replan import replan, resolve_from_plan
from evplan.routes import load_route

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")


def median_s(fn, runs: int = 3) -> float:
    fn()  # warm-up: kernels compiled or loaded
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    route = load_route("three_lights")
    loop = replan(LEAF, route, 300.0)
    replan_ms = float(np.median(loop.trace["solve_time_s"])) * 1e3
    resolve = [
        resolve_from_plan(LEAF, route, loop.plan, float(t), 300.0)[1]["time_s"] * 1e3
        for t in np.linspace(20.0, 250.0, 12)
    ]
    wave = red_wave(6)
    rows = [
        (
            "UDDS same-schedule plan",
            "0.2 s",
            f"{median_s(lambda: optimize(LEAF, cycle='udds')):.2f} s",
        ),
        (
            "10-point Pareto, UDDS",
            "3 s",
            f"{median_s(lambda: pareto(LEAF, 'udds', same_schedule=False), 1):.2f} s",
        ),
        ("replan (30-s horizon), median", "2 ms", f"{replan_ms:.1f} ms"),
        (
            "re-solve the rest of three_lights",
            "100 ms",
            f"{statistics.median(resolve):.0f} ms (max {max(resolve):.0f})",
        ),
        (
            "6-light route, lights plan",
            "10 s",
            f"{median_s(lambda: optimize(LEAF, route=wave, trip_time_s=650.0), 1):.1f} s",
        ),
    ]
    try:
        check_solver("fatrop")
        fatrop = "offered"
    except InputError as exc:
        fatrop = f"refused: {exc}"
    print("goal | target | IPOPT (MUMPS) | FATROP")
    for name, target, ipopt in rows:
        print(f"{name} | {target} | {ipopt} | not run (see below)")
    print(f"FATROP: {fatrop}")


if __name__ == "__main__":
    main()
