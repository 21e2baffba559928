"""Traffic lights and receding-horizon replanning: the figures of the lights issue.

Run: ``python benchmarks/bench_lights.py`` (about four minutes). Wall times on this machine.

* three_lights and red-wave routes (4 and 6 lights) at several trip times: the branch and
  bound's NLP solves and time against solving every feasible sequence (up to 200), the
  same plan or not, savings against both baselines;
* re-solving the rest of three_lights from states along its plan (build included), and
  the closed loop with and without re-solves against the hindsight optimum;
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
from evplan.routes import load_route, read_route_text

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")
ROUTE = load_route("three_lights")


def red_wave(n_lights: int, spacing_m: float = 500.0):
    """Lights every 500 m whose green ends 2 s before a driver at the 50 km/h limit
    arrives (the test suite's red wave)."""
    v = 50 / 3.6
    text = ["[route]", 'name = "red_wave"', f"length_m = {spacing_m * (n_lights + 1)}"]
    text.append("default_speed_limit_kmh = 50.0")
    for i in range(1, n_lights + 1):
        off = spacing_m * i / v + v / 4 - 32.0
        text += ["[[light]]", f"position_m = {spacing_m * i}", "green_s = 30.0"]
        text += ["amber_s = 3.0", "red_s = 37.0", f"offset_s = {off:.1f}"]
    return read_route_text("\n".join(text), "red_wave")


def _pct(x) -> str:
    return "n/a (breaks a rule)" if x is None else f"{round(x, 1) + 0.0:5.1f}"


def lights() -> None:
    print("window choice: the branch and bound (default) against solving every sequence")
    print(
        " route | T [s] | feasible | bound: NLP solves, s | every sequence: solved, s | "
        "same plan | SOC drop bound / every [%-pt] | saving vs rule / lights-blind [%]"
    )
    cases = [(ROUTE, T) for T in (300.0, 400.0, 520.0, 600.0)]
    cases += [(red_wave(4), 460.0), (red_wave(6), 560.0), (red_wave(6), 650.0)]
    for route, T in cases:
        t0 = time.perf_counter()
        res = optimize_lights(LEAF, route, T)
        t_def = time.perf_counter() - t0
        t0 = time.perf_counter()
        bound_only = optimize_lights(LEAF, route, T, baselines=False)
        t_bound = time.perf_counter() - t0
        t0 = time.perf_counter()
        every = optimize_lights(
            LEAF, route, T, max_sequences=200, baselines=False, window_search="nearest"
        )
        t_all = time.perf_counter() - t0
        s = res.summary()
        same = bound_only.windows == every.windows
        best_all = every.candidates["soc_drop"].min()
        print(
            f" {route.name}({len(route.lights)}) | {T:5.0f} | {res.n_sequences:8d} | "
            f"{len(bound_only.candidates):3d}, {t_bound:6.2f} | {len(every.candidates):3d}, "
            f"{t_all:6.2f} | {same!s:>5} | {bound_only.optimum.resimulated_soc_drop * 100:.5f}"
            f" / {best_all * 100:.5f} | {_pct(s['saving_vs_stop_at_red_percent'])} / "
            f"{_pct(s['saving_vs_lights_blind_percent'])} (whole call with baselines "
            f"{t_def:.2f} s)"
        )


def resolving() -> None:
    """Re-solving the rest of three_lights from states along its plan, and the closed
    loop with and without re-solves against the hindsight optimum."""
    from evplan.ocp.replan import resolve_from_plan

    plan = replan(LEAF, ROUTE, 300.0).plan
    times = []
    for t in np.linspace(20.0, 250.0, 12):
        _, fig = resolve_from_plan(LEAF, ROUTE, plan, float(t), 300.0)
        times.append(fig["time_s"] * 1e3)
    print(
        "\nre-solving the rest of three_lights (300 s) from 12 states along its plan, "
        f"build included: median {statistics.median(times):.0f} ms, max {max(times):.0f} ms"
    )
    print(" disturbance | closed loop, never re-solved | re-solved (20 m) | hindsight | plan")
    for dist in (
        [Disturbance("lead", 60, 100, 20 / 3.6)],
        [Disturbance("light", 100, 100, 10.0, light=3)],
        [Disturbance("gust", 30, 90, 10.0)],
    ):
        never = replan(LEAF, ROUTE, 300.0, disturbances=dist, plan=plan, resolve_lag_m=None)
        again = replan(LEAF, ROUTE, 300.0, disturbances=dist, plan=plan)
        a, b = never.simulation.summary["soc_drop"], again.simulation.summary["soc_drop"]
        hs = again.hindsight.soc_drop if again.hindsight.success else float("nan")
        print(
            f" {dist[0].describe()} | {a * 100:.4f} | {b * 100:.4f} ({(b - a) / a * 100:+.1f} %, "
            f"{again.summary()['resolves']} re-solves) | {hs * 100:.4f} | "
            f"{plan.resimulated_soc_drop * 100:.4f}"
        )


def replanning() -> None:
    # the plan replan makes itself (half a step inside the loop's window margins)
    plan = replan(LEAF, ROUTE, 300.0).plan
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
    resolving()
    replanning()
