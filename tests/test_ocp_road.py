"""Eco-driving on routes (evplan.ocp.road): every packaged route solves within its limits."""

from __future__ import annotations

import numpy as np
import pytest

import evplan
from evplan.ocp import optimize
from evplan.routes import available_routes, load_route

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")


MISMATCH_PERCENT = 0.5


#: The eco-driving routes (a route with chargers is a trip across charges: evplan trip).
ECO_ROUTES = [n for n in available_routes() if not load_route(n).chargers]


@pytest.mark.parametrize("name", ECO_ROUTES)
@pytest.mark.slow
def test_routes_solve_and_speed_limits_hold(name):
    route = load_route(name)
    res = optimize(LEAF, route=route, trip_time_s=route.length_m / 8.0)
    assert res.success, res.status
    assert abs(res.mismatch_percent) < MISMATCH_PERCENT
    prof = res.as_cycle()
    assert np.all(prof.speed_mps <= route.limit_at(prof.distance_m) + 1e-3)
    assert prof.total_distance_m == pytest.approx(route.length_m, rel=1e-6)
    for x, dwell in route.stops:  # stopped at each stop sign for the dwell time
        k = np.flatnonzero(np.abs(prof.distance_m - x) < 1e-3)
        assert k.size and prof.time_s[k[-1]] - prof.time_s[k[0]] >= dwell - 1e-6
    assert res.predicted_soc_drop > res.bounds["same_stops_soc_drop"]


@pytest.mark.slow
def test_a_downhill_trip_from_a_full_battery_reports_no_saving_and_signs_a_gain():
    """Down a 10 % hill from a full battery every drive's SOC drop is zero (the saving
    divided by it: an internal error); from 0.9 both drops are negative, and the optimum
    gaining more charge is a positive saving (it was printed as 'uses 3.7 % more')."""
    from evplan.routes import Route

    hill = Route(
        name="downhill",
        length_m=2000.0,
        limits=(),
        default_limit_mps=50 / 3.6,
        stops=(),
        elevation_distance_m=(0.0, 2000.0),
        elevation_m=(300.0, 100.0),
    )
    full = evplan.optimize(LEAF, route=hill, trip_time_s=300.0)
    s = full.summary()  # no ZeroDivisionError
    assert s["baseline_soc_drop"] == 0.0 and s["saving_percent"] is None
    assert "no saving to quote" in full.report()
    part = evplan.optimize(
        LEAF.replace(**{"battery.initial_soc": 0.9}), route=hill, trip_time_s=300.0
    )
    assert part.success
    b, x = part.baseline.summary["soc_drop"], part.resimulated_soc_drop
    assert b < 0 and x < b  # the optimum gains more charge
    assert part.saving_percent == pytest.approx(100 * (b - x) / abs(b)) and part.saving_percent > 0
