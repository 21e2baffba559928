"""The timing goals of the solves issue, measured in one run, one row per goal, IPOPT and
FATROP side by side.

Run: ``python benchmarks/bench_goals.py`` (about four minutes). Wall times on this
machine, medians of 3 (the first call of each, which compiles or loads the kernels, is
not counted). IPOPT (MUMPS) solves the transcription as it is; FATROP solves it in stage
order (:mod:`evplan.ocp.stageorder`) and hands a solve to IPOPT where it stops or where a
warm start brings multipliers (the last column counts who gave the answer).

* a UDDS same-schedule plan, end to end through ``optimize`` (build included);
* a 10-point Pareto front with the default limits (UDDS), the fastest trip included;
* one replan of three_lights' 30-s horizon (median over the undisturbed closed loop);
* a re-solve of the rest of three_lights from states along its plan (build included);
* the traffic-light plan of a 6-light red wave at 650 s (462 feasible window sequences),
  the whole ``optimize`` call with both baselines.

Each row also gives the relative difference of the two SOC drops. For the trip NLPs
(the plans, the Pareto front, the lights plan) IPOPT carries the motor torque as a
control bounded by its lines and FATROP the smoothed traction switch (it stalls on the
lines), so there the difference is the switch's bias (2e-3 on UDDS; the same NLP agrees
to 1e-6: tests/test_ocp_stageorder.py); the replans solve the same NLP.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
from bench_lights import red_wave  # the test suite's red wave (this folder)

import evplan
from evplan.ocp import optimize, pareto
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


def _goals(solver: str) -> dict[str, tuple[str, float, str]]:
    """Each goal: (the time, the SOC drop it reached, who solved)."""
    route = load_route("three_lights")
    loop = replan(LEAF, route, 300.0, solver=solver, hindsight=False)
    replan_ms = float(np.median(loop.trace["solve_time_s"])) * 1e3
    who_replan = ", ".join(f"{k} {v}" for k, v in loop.summary()["replan_solvers"].items())
    resolve = [
        resolve_from_plan(LEAF, route, loop.plan, float(t), 300.0, solver=solver)[1]["time_s"] * 1e3
        for t in np.linspace(20.0, 250.0, 12)
    ]
    wave = red_wave(6)
    out = {}
    plan = optimize(LEAF, cycle="udds", solver=solver)
    t = median_s(lambda: optimize(LEAF, cycle="udds", solver=solver))
    out["UDDS same-schedule plan"] = (f"{t:.2f} s", plan.predicted_soc_drop, plan.solver)
    front = pareto(LEAF, "udds", same_schedule=False, solver=solver)
    t = median_s(lambda: pareto(LEAF, "udds", same_schedule=False, solver=solver), 1)
    who = sorted({p.solver.split(" (")[0] for p in front.points})
    out["10-point Pareto, UDDS"] = (
        f"{t:.2f} s",
        float(np.mean([p.predicted_soc_drop for p in front.points])),
        "/".join(who),
    )
    out["replan (30-s horizon), median"] = (
        f"{replan_ms:.1f} ms",
        loop.plant_soc_drop,
        who_replan,
    )
    out["re-solve the rest of three_lights"] = (
        f"{statistics.median(resolve):.0f} ms (max {max(resolve):.0f})",
        math.nan,
        "",
    )
    lights = optimize(LEAF, route=wave, trip_time_s=650.0, solver=solver)
    t = median_s(lambda: optimize(LEAF, route=wave, trip_time_s=650.0, solver=solver), 1)
    out["6-light route, lights plan"] = (
        f"{t:.1f} s",
        lights.optimum.predicted_soc_drop,
        lights.optimum.solver.split(" (")[0],
    )
    return out


TARGETS = {
    "UDDS same-schedule plan": "0.2 s",
    "10-point Pareto, UDDS": "3 s",
    "replan (30-s horizon), median": "2 ms",
    "re-solve the rest of three_lights": "100 ms",
    "6-light route, lights plan": "10 s",
}


def main() -> None:
    ipopt, fatrop = _goals("ipopt"), _goals("fatrop")
    print("goal | target | IPOPT (MUMPS) | FATROP (stage order) | who solved | SOC drop rel. diff")
    for name, target in TARGETS.items():
        (ti, si, _), (tf, sf, who) = ipopt[name], fatrop[name]
        diff = abs(sf - si) / abs(si) if math.isfinite(si) else math.nan
        d = f"{diff:.1e}" if math.isfinite(diff) else "-"
        print(f"{name} | {target} | {ti} | {tf} | {who} | {d}")


if __name__ == "__main__":
    main()
