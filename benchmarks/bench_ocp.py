"""Eco-driving plan speed: the OCP figures of the interactive-speed issue.

Run: ``python benchmarks/bench_ocp.py`` (about 3 minutes). Wall times on this machine,
medians where repeated; both kernel paths in one process (``EVPLAN_KERNELS``):

* UDDS same-schedule, build + solve, end to end through ``optimize``;
* same-stops on every packaged cycle at 1.05 x its minimum trip time, at its duration
  and at 1.5 x its duration: converged?, iterations, seconds, re-simulation mismatch;
* 10-point Pareto fronts (UDDS, NEDC), fastest feasible time included;
* the first plan ever (kernels compiled into an empty cache; a subprocess).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time

import evplan
from evplan.cycles import available_cycles
from evplan.kernels import kernel_path
from evplan.ocp import default_pareto_times, minimum_time, optimize, pareto_front, trip_from_cycle

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


#: The kernel paths this machine has (decided once, before the benchmark switches them).
PATHS = ["compiled", "interpreted"] if kernel_path() == "compiled" else ["interpreted"]


def main() -> None:
    udds = evplan.load_cycle("udds")
    print(f"IPOPT + MUMPS (AMD ordering), exact Hessian, stage-block NLP; kernels: {PATHS}")
    for path in PATHS:
        os.environ["EVPLAN_KERNELS"] = path
        optimize(LEAF, cycle=udds)  # warm-up: kernels compiled/loaded
        runs = [timed(lambda: optimize(LEAF, cycle=udds)) for _ in range(3)]
        r = runs[0][0]
        wall = statistics.median(t for _, t in runs)
        print(
            f"UDDS same-schedule [{path}]: {wall:.2f} s end to end (build {r.build_time_s:.3f} s, "
            f"solve {r.solve_time_s:.2f} s, {r.iterations} iterations), SOC drop "
            f"{r.predicted_soc_drop * 100:.6f} %-pt"
        )
    os.environ["EVPLAN_KERNELS"] = PATHS[0]

    print("same-stops on every packaged cycle (1.05 x t_min, the cycle's duration, 1.5 x it):")
    worst_it, worst_s, fails = 0, 0.0, 0
    for name in available_cycles():
        cyc = evplan.load_cycle(name)
        trip, guesses = trip_from_cycle(cyc, "same-stops")
        t_min, t_tmin = timed(lambda t=trip, g=guesses: minimum_time(LEAF, t, guesses=g))
        cells = []
        for T in (1.05 * t_min, cyc.duration_s, 1.5 * cyc.duration_s):
            r, secs = timed(
                lambda c=cyc, T=T: optimize(LEAF, cycle=c, mode="same-stops", trip_time_s=T)
            )
            fails += not r.success
            worst_it, worst_s = max(worst_it, r.iterations), max(worst_s, secs)
            cells.append(
                f"{T:5.0f} s: {'ok' if r.success else 'FAIL'} {r.iterations:3d} it {secs:5.2f} s "
                f"{r.mismatch_percent:+.2f} %"
            )
        print(f"  {name:<22} t_min {t_min:5.0f} s ({t_tmin:.1f} s) | " + " | ".join(cells))
    print(f"  worst: {worst_it} iterations, {worst_s:.2f} s; failures: {fails}")

    for path in PATHS:
        os.environ["EVPLAN_KERNELS"] = path
        for name in ("udds", "nedc"):
            cyc = evplan.load_cycle(name)
            (times, t_min), t_def = timed(lambda c=cyc: default_pareto_times(LEAF, c, 10))
            front, t_front = timed(lambda c=cyc, ts=times: pareto_front(LEAF, c, ts))
            its = [r.iterations for r in front]
            print(
                f"10-point Pareto {name} [{path}]: {t_def + t_front:.2f} s ({t_def:.2f} s fastest "
                f"trip {t_min:.0f} s, {t_front:.2f} s sweep), iterations {its}, all converged: "
                f"{all(r.success for r in front)}"
            )
    os.environ.pop("EVPLAN_KERNELS", None)

    with tempfile.TemporaryDirectory() as cache:
        code = (
            "import time, evplan\nfrom evplan.ocp import optimize\nt0 = time.perf_counter()\n"
            "optimize(evplan.load_vehicle('nissan_leaf_30kwh'), cycle=evplan.load_cycle('udds'))\n"
            "print(time.perf_counter() - t0)"
        )
        env = {**os.environ, "EVPLAN_CACHE_DIR": cache}

        def run() -> float:
            out = subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
            )
            return float(out.stdout.split()[-1])

        first, again = run(), run()
    print(f"first UDDS plan ever (kernels compiled): {first:.2f} s; next process: {again:.2f} s")


if __name__ == "__main__":
    main()
