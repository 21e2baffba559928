"""The robustness grid of the solve: every packaged cycle and route converges fast.

Every packaged cycle same-schedule and same-stops at {0.9, 0.95, 1.0, 1.2, 1.5} x its
duration, every packaged route at 1.05 x and 1.5 x its minimum time (Nissan Leaf): the
plan succeeds, or, where the limit cannot be kept, says so clearly; and it takes at most
60 IPOPT iterations in all (every attempt and the polish counted).
``benchmarks/bench_robustness.py`` prints the same grid with times;
``docs/ocp_formulation.md`` ("Robustness grid") has the account.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import evplan
from evplan.ocp import minimum_time
from evplan.ocp.road import trip_from_route

pytestmark = pytest.mark.slow

LEAF = "nissan_leaf_30kwh"
FACTORS = (0.9, 0.95, 1.0, 1.2, 1.5)
MAX_ITERATIONS = 60


def _cases():
    for name in evplan.cycles.available_cycles():
        yield f"{name} same-schedule", {"cycle": name}
        for f in FACTORS:
            yield f"{name} same-stops {f:g}x", {"cycle": name, "mode": "same-stops", "factor": f}
    for name in evplan.routes.available_routes():
        for f in (1.05, 1.5):
            yield f"{name} {f:g}x t_min", {"route": name, "factor": f}


CASES = [pytest.param(kw, id=label) for label, kw in _cases()]


@pytest.mark.parametrize("case", CASES)
def test_grid_case_converges_within_60_iterations(case):
    warnings.simplefilter("ignore")
    kw = dict(case)
    f = kw.pop("factor", None)
    if "cycle" in kw and f is not None:
        kw["trip_time_s"] = f * evplan.load_cycle(kw["cycle"]).duration_s
    if "route" in kw:
        trip, _ = trip_from_route(evplan.load_route(kw["route"]), 1e5)
        kw["trip_time_s"] = f * minimum_time(evplan.load_vehicle(LEAF), trip)
    res = evplan.optimize(LEAF, **kw)
    if not res.success:
        # only a limit that cannot be kept may fail, and it must say so
        assert res.failure == "infeasible", res.message
        assert res.message.startswith("infeasible:"), res.message
    else:
        limit = kw.get("trip_time_s")
        if limit is not None and res.trip_time_limit_s is not None:
            assert res.duration_s <= limit * (1 + 1e-6)
        assert abs(res.mismatch_percent) < 0.5
    assert res.iterations <= MAX_ITERATIONS, f"{res.iterations} iterations ({res.initial_guess})"


def test_a_plan_is_the_same_run_to_run():
    """The same question twice gives the same iterates: same iterations, same optimum to
    round-off (the start, the attempts and the kernels are deterministic)."""
    warnings.simplefilter("ignore")
    runs = [
        evplan.optimize(LEAF, cycle="nedc", mode="same-stops", trip_time_s=1180.0) for _ in range(2)
    ]
    assert runs[0].iterations == runs[1].iterations
    a, b = (r.profile.speed_mps for r in runs)
    assert np.array_equal(a, b)
    assert runs[0].predicted_soc_drop == runs[1].predicted_soc_drop


def test_a_limit_below_the_fastest_trip_is_known_before_the_eco_solve():
    """UDDS same-stops at 500 s (the fastest is about 900 s): a clear infeasible answer
    from the minimum-time problem, not hundreds of eco-driving iterations."""
    warnings.simplefilter("ignore")
    res = evplan.optimize(LEAF, cycle="udds", mode="same-stops", trip_time_s=500.0)
    assert not res.success and res.failure == "infeasible"
    assert res.iterations == 0  # no eco-driving solve ran
    assert res.fastest_trip_time_s is not None and res.fastest_trip_time_s > 800
    assert f"{res.fastest_trip_time_s:.0f} s" in res.message
