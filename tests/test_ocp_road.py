"""Eco-driving on routes (evplan.ocp.road): every packaged route solves within its limits."""

from __future__ import annotations

import numpy as np
import pytest

import evplan
from evplan.ocp import optimize
from evplan.routes import available_routes, load_route, read_route_text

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


COARSE_HILLS = """
[route]
name = "coarse_hills"
length_m = 30000.0
default_speed_limit_kmh = 90.0
smoothing_m = 50.0
[elevation]
distance_m = [0.0, 3300.0, 7100.0, 11900.0, 16200.0, 21700.0, 26300.0, 30000.0]
elevation_m = [100.0, 190.0, 120.0, 260.0, 150.0, 240.0, 110.0, 100.0]
"""


def test_the_smooth_elevation_is_the_integral_of_the_smooth_grade():
    import casadi as ca

    from evplan.ocp.road import smooth_elevation, smooth_grade

    route = read_route_text(COARSE_HILLS)
    s = ca.SX.sym("s")
    z = smooth_elevation(route, s)
    slope = ca.Function("slope", [s], [ca.jacobian(z, s) - smooth_grade(route, s)])
    zf = ca.Function("z", [s], [z])
    x = np.linspace(0.0, route.length_m, 3001)
    assert np.abs(np.asarray(slope.map(x.size)(x.reshape(1, -1)))).max() < 1e-12
    zs = np.asarray(zf.map(x.size)(x.reshape(1, -1))).ravel()
    assert zs[0] == pytest.approx(100.0, abs=1e-9) and zs[-1] == pytest.approx(100.0, abs=1e-6)
    # the corners of the piecewise-linear profile rounded: by w |Δg| ln 2 / 2 at a corner
    lin = np.interp(x, route.elevation_distance_m, route.elevation_m)
    g = np.diff(route.elevation_m) / np.diff(route.elevation_distance_m)
    rounding = route.smoothing_m * np.abs(np.diff(g)).max() * np.log(2) / 2
    assert np.abs(zs - lin).max() <= rounding * (1 + 1e-6)
    assert np.abs(zs - lin).max() > 0.5 * rounding


def test_an_interval_climbs_what_the_road_climbs_on_a_coarse_grid():
    """On 1.5-km intervals over hills whose breaks fall between samples, the stage's
    grade is the interval's rise over its run: the prediction is the re-simulated drive's
    (within 0.5 %); the mean of the end grades was 43 % off (and the plan 33 % below the
    drive's true energy, sampled at 1 s, where the rise over the run is within 5 %)."""
    from evplan.driving.rules import on_road
    from evplan.ocp.road import trip_from_route
    from evplan.ocp.strategy import solve_trip

    route = read_route_text(COARSE_HILLS)
    trip, road = trip_from_route(route, 1800.0, spacing_m=1500.0, min_intervals=20)
    assert max(ph.distance_m / ph.n_intervals for ph in trip.phases) == pytest.approx(1500.0)
    res, _, _ = solve_trip(LEAF, trip, mode="route", grade_fn=road)
    assert res.success, res.message
    assert abs(res.mismatch_percent) < MISMATCH_PERCENT
    p = res.profile
    t = np.arange(0.0, p.time_s[-1] + 1e-9, 1.0)
    fine = evplan.DriveCycle(name="fine", time_s=t, speed_mps=np.interp(t, p.time_s, p.speed_mps))
    truth = evplan.simulate(LEAF, on_road(fine, road)).summary["soc_drop"]
    assert res.predicted_soc_drop == pytest.approx(truth, rel=0.05)


def test_a_detailed_profile_is_its_smooth_elevation_as_a_spline_to_the_ends():
    """Above SPLINE_ABOVE_POINTS points the NLP's elevation is a B-spline of the smooth
    one: the same within 1e-3 m everywhere on the route, both ends included (CasADi's
    B-spline is zero at its last knot: the reference drive's last sample fell 22 m)."""
    from evplan.driving.rules import GradedRoad, on_road
    from evplan.ocp.road import SPLINE_ABOVE_POINTS, road_elevation, smooth_elevation

    d = np.linspace(0.0, 10000.0, 2 * SPLINE_ABOVE_POINTS + 1)
    z = 200 + 30 * np.sin(d / 900) + 5 * np.sin(d / 130)
    text = COARSE_HILLS.split("[elevation]")[0].replace("30000.0", "10000.0")
    text += f"[elevation]\ndistance_m = {d.tolist()}\nelevation_m = {z.tolist()}\n"
    route = read_route_text(text)
    spline = road_elevation(route)
    assert hasattr(spline, "map")  # a CasADi Function, not the sum of 65 terms
    x = np.r_[np.linspace(0.0, route.length_m, 20001), route.length_m]
    zs = np.asarray(spline.map(x.size)(x.reshape(1, -1))).ravel()
    assert np.abs(zs - smooth_elevation(route, x)).max() < 1e-3
    # a drive on it: no jump at the end
    cyc = evplan.DriveCycle(name="c", time_s=np.arange(0.0, 1001.0), speed_mps=np.full(1001, 10.0))
    on = on_road(cyc, GradedRoad(lambda s: 0 * s, spline))
    assert np.abs(np.diff(on.elevation_m)).max() < 10.0 * 0.2


def test_a_long_route_smoothed_finely_keeps_its_spline_small(monkeypatch):
    """500 km smoothed over 0.5 m would be 2 million knots at half the width (minutes to
    fit): the grid is capped, and the spline still follows the smooth elevation."""
    from evplan.ocp.road import SPLINE_MAX_KNOTS, road_elevation, smooth_elevation

    d = np.linspace(0.0, 500000.0, 101)
    z = 200 + 100 * np.sin(d / 30000)
    text = COARSE_HILLS.split("[elevation]")[0].replace("30000.0", "500000.0")
    text = text.replace("smoothing_m = 50.0", "smoothing_m = 0.5")
    route = read_route_text(
        text + f"[elevation]\ndistance_m = {d.tolist()}\nelevation_m = {z.tolist()}\n"
    )
    import casadi as ca

    knots = []
    fit = ca.interpolant

    def counted(name, kind, grid, values):
        knots.append(grid[0].size)
        return fit(name, kind, grid, values)

    monkeypatch.setattr(ca, "interpolant", counted)
    spline = road_elevation(route)
    assert knots and knots[0] <= SPLINE_MAX_KNOTS
    x = np.linspace(0.0, route.length_m, 50001)
    zs = np.asarray(spline.map(x.size)(x.reshape(1, -1))).ravel()
    assert np.abs(zs - smooth_elevation(route, x)).max() < 0.05
