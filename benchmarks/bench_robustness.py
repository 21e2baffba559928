"""The robustness grid of the solve: iterations, success and time per case.

Run: ``python benchmarks/bench_robustness.py`` (about 3 minutes here). Every packaged
cycle same-schedule, and same-stops at {0.9, 0.95, 1.0, 1.2, 1.5} × its duration; every
packaged route at 1.05 × and 1.5 × its minimum time (Nissan Leaf). Prints one line per
case (iterations, the start that converged, wall time including the build) and the
count within 60 iterations. See docs/ocp_formulation.md, "Robustness grid".
"""

from __future__ import annotations

import time
import warnings

import evplan
from evplan.errors import EvplanError
from evplan.ocp import minimum_time
from evplan.ocp.road import trip_from_route

LEAF = "nissan_leaf_30kwh"
FACTORS = (0.9, 0.95, 1.0, 1.2, 1.5)


def cases():
    for name in evplan.cycles.available_cycles():
        cycle = evplan.load_cycle(name)
        yield f"{name} same-schedule", {"cycle": name}
        for f in FACTORS:
            yield (
                f"{name} same-stops {f:g}x",
                {"cycle": name, "mode": "same-stops", "trip_time_s": f * cycle.duration_s},
            )
    vehicle = evplan.load_vehicle(LEAF)
    for name in evplan.routes.available_routes():
        trip, _ = trip_from_route(evplan.load_route(name), 1e5)
        t_min = minimum_time(vehicle, trip)
        for f in (1.05, 1.5):
            yield f"{name} {f:g}x t_min", {"route": name, "trip_time_s": f * t_min}


def main() -> None:
    warnings.simplefilter("ignore")
    within = total = 0
    for label, kw in cases():
        t0 = time.perf_counter()
        try:
            r = evplan.optimize(LEAF, **kw)
            clear = r.failure == "infeasible" and r.message.startswith("infeasible:")
            state = "ok" if r.success else ("infeasible (said clearly)" if clear else "FAILED")
            line = f"{r.iterations:>5} it  {state}  {r.initial_guess or r.message[:60]}"
            within += (r.success or clear) and r.iterations <= 60
        except EvplanError as exc:
            line = f"error: {' '.join(str(exc).split())[:90]}"
        total += 1
        print(f"{label:<42} {time.perf_counter() - t0:6.2f} s  {line}", flush=True)
    print(f"{within} of {total} cases converge within 60 iterations")


if __name__ == "__main__":
    main()
