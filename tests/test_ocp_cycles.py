"""Eco-driving on cycles (evplan.ocp.cycles, problem, strategy, dp): optima that re-simulate,
beat DP, respect their limits; infeasible limits named; the smoothing converges."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import evplan
from evplan.cli import main
from evplan.cycles import DriveCycle, available
from evplan.errors import InputError
from evplan.model import model_functions
from evplan.model.equations import POWER_FLOW_OUTPUTS
from evplan.ocp import Comfort, optimize
from evplan.ocp.dp import dp_microtrip
from evplan.routes import load_route

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")


MISMATCH_PERCENT = 0.5


PB = POWER_FLOW_OUTPUTS.index("battery_power_w")


def _rezero(c: DriveCycle) -> DriveCycle:
    return DriveCycle(name=c.name, time_s=c.time_s - c.time_s[0], speed_mps=c.speed_mps)


@pytest.mark.parametrize("name", available())
@pytest.mark.slow
def test_same_schedule_on_every_packaged_cycle(name):
    cycle = evplan.load_cycle(name)
    res = optimize(LEAF, cycle=cycle, mode="same-schedule")
    assert res.success, res.status
    assert abs(res.mismatch_percent) < MISMATCH_PERCENT
    # same trip, same timing
    prof = res.as_cycle()
    assert prof.duration_s == pytest.approx(cycle.duration_s, abs=1e-6)
    assert prof.total_distance_m == pytest.approx(cycle.total_distance_m, rel=1e-6)
    for a, b in zip(prof.microtrips(), cycle.microtrips(), strict=True):
        assert a.time_s[0] == pytest.approx(b.time_s[0], abs=1e-6)
        assert a.total_distance_m == pytest.approx(b.total_distance_m, rel=1e-5)
    # physics: the optimum beats the cycle and stays above both lower bounds
    assert res.resimulated_soc_drop < res.baseline.summary["soc_drop"]
    assert res.predicted_soc_drop > res.bounds["same_stops_soc_drop"]
    assert res.bounds["same_stops_soc_drop"] >= res.bounds["no_stop_soc_drop"]
    assert res.simulation.summary["trace_miss_steps"] == 0


@pytest.mark.slow
def test_same_stops_uses_the_freedom_and_respects_the_time_limit():
    cycle = evplan.load_cycle("udds")
    fixed = optimize(LEAF, cycle=cycle, mode="same-schedule")
    free = optimize(LEAF, cycle=cycle, mode="same-stops")
    assert free.success and abs(free.mismatch_percent) < MISMATCH_PERCENT
    assert free.duration_s <= cycle.duration_s + 1e-6
    # the freedom is used: micro-trips re-timed, and clearly less energy than fixed timing
    assert free.predicted_soc_drop < 0.97 * fixed.predicted_soc_drop
    opt, ref = free.as_cycle(), cycle
    b_opt, b_ref = opt.microtrip_bounds(), ref.microtrip_bounds()
    assert len(b_opt) == len(b_ref)
    dur_opt = [opt.time_s[e] - opt.time_s[s] for s, e in b_opt]
    dur_ref = [ref.time_s[e] - ref.time_s[s] for s, e in b_ref]
    assert max(abs(a - b) for a, b in zip(dur_opt, dur_ref, strict=True)) > 1.0
    # the stops are kept: every micro-trip starts at the cycle's position along the trip
    np.testing.assert_allclose(
        [opt.distance_m[s] for s, _ in b_opt], [ref.distance_m[s] for s, _ in b_ref], atol=0.05
    )
    # and the dwell times between them stay
    np.testing.assert_allclose(
        [opt.time_s[b[0]] - opt.time_s[a[1]] for a, b in itertools.pairwise(b_opt)],
        [ref.time_s[b[0]] - ref.time_s[a[1]] for a, b in itertools.pairwise(b_ref)],
        atol=1e-6,
    )


@pytest.mark.parametrize(
    ("cycle", "index"), [("udds", 1), ("udds", 3), ("udds", 6), ("nedc", 2), ("nedc", 12)]
)
@pytest.mark.slow
def test_nlp_is_no_worse_than_dynamic_programming(cycle, index):
    trip = _rezero(evplan.load_cycle(cycle).microtrips()[index])
    comfort = Comfort(max_jerk_mps3=None)  # DP has no acceleration state
    nlp = optimize(LEAF, cycle=trip, comfort=comfort)
    dp = dp_microtrip(
        LEAF,
        trip.total_distance_m,
        trip.duration_s,
        comfort=comfort,
        speed_limit_mps=float(trip.speed_mps.max()),
    )
    assert nlp.success
    assert dp.duration_s <= trip.duration_s
    assert nlp.resimulated_soc_drop <= 1.01 * dp.soc_drop


@pytest.mark.slow
def test_flat_road_long_trip_is_near_constant_cruise():
    t = np.arange(0.0, 601.0)
    v = np.interp(t, [0, 20, 580, 600], [0, 14.0, 14.0, 0])
    cyc = DriveCycle(name="cruise", time_s=t, speed_mps=v)
    res = optimize(LEAF, cycle=cyc)
    s = res.as_cycle().speed_mps[120:480]
    assert s.std() / s.mean() < 0.01


@pytest.mark.slow
def test_two_grid_resolutions_agree():
    # stated tolerance: halving the time step changes the optimal SOC drop by < 1 %
    nedc = evplan.load_cycle("nedc")
    coarse = optimize(LEAF, cycle=nedc)
    fine = optimize(LEAF, cycle=nedc.resample(0.5))
    assert fine.predicted_soc_drop == pytest.approx(coarse.predicted_soc_drop, rel=0.01)


@pytest.mark.slow
def test_infeasible_time_limit_names_the_fastest_time(capsys):
    route = load_route("flat_town")
    res = optimize(LEAF, route=route, trip_time_s=120.0)
    assert not res.success
    assert res.failure == "infeasible" and res.trip_time_limit_s == 120.0
    assert 120 < res.fastest_trip_time_s < 600
    assert f"{res.fastest_trip_time_s:.0f} s" in res.message
    with pytest.raises(InputError, match="no profile"):
        res.as_cycle()
    assert (
        main(
            [
                "optimize",
                "--vehicle",
                "nissan_leaf_30kwh",
                "--route",
                "flat_town",
                "--trip-time-s",
                "120",
            ]
        )
        == 1
    )
    assert "infeasible: the fastest" in capsys.readouterr().err


@pytest.mark.slow
def test_smoothed_model_converges_to_the_exact_one():
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(0.5, 30, 200), rng.uniform(-2.5, 2.0, 200)]
    exact = model_functions(LEAF).power_flow
    p = LEAF.parameter_vector()
    errs = []
    for scale in (1.0, 0.1, 0.01):
        smooth = model_functions(LEAF, smooth=True, smoothing_scale=scale).power_flow
        e = [
            abs(float(smooth(v, a, 0, 0, p)[PB]) - float(exact(v, a, 0, 0, p)[PB])) for v, a in pts
        ]
        errs.append(max(e))
    assert errs[2] < errs[1] < errs[0]
    assert errs[2] < 1.0  # W


def test_fatrop_gives_ipopts_optimum_and_an_unknown_solver_is_refused():
    ece = _rezero(evplan.load_cycle("nedc").microtrips()[2])
    ref = optimize(LEAF, cycle=ece, mode="same-stops")
    res = optimize(LEAF, cycle=ece, mode="same-stops", solver="fatrop")
    assert res.success and res.solver.startswith(("fatrop", "ipopt ("))
    # FATROP solves the NLP with the smoothed traction switch, IPOPT with the torque as a
    # control (the same NLP agrees to 1e-6: tests/test_ocp_stageorder.py); both re-simulate
    # within the stated 0.5 % of their predictions
    for r in (ref, res):
        assert abs(r.mismatch_percent) < 0.5
    assert res.resimulated_soc_drop == pytest.approx(ref.resimulated_soc_drop, rel=5e-3)
    with pytest.raises(InputError, match="must be one of auto, ipopt, fatrop"):
        optimize(LEAF, cycle=ece, solver="snopt")


def test_no_saving_is_quoted_against_a_baseline_that_runs_the_battery_down():
    """A baseline that stops short of the trip's end (its SOC reached the minimum) is a
    shorter drive: no saving against it, and the result says why (long_highway's
    reference drive at the limit runs a Leaf empty after 131 of 500 km)."""
    import dataclasses
    import math

    from evplan.model.simulate import simulate

    res = optimize(LEAF, cycle="hwfet")
    assert res.success and math.isfinite(res.saving_percent)
    low = LEAF.battery.min_soc + 0.002  # empty a few km into the cycle
    short = simulate(LEAF, evplan.load_cycle("hwfet"), initial_soc=low)
    assert short.summary["depleted"]
    cut = dataclasses.replace(res, baseline=short)
    assert math.isnan(cut.saving_percent)
    line = cut.baseline_lines()[0]
    assert "runs the battery down" in line and "no saving is quoted" in line
    assert f"of {res.distance_m / 1000:.1f} km" in line


def test_a_prediction_beyond_the_stated_accuracy_is_flagged_on_the_console():
    """A plan whose re-simulation is more than 0.5 % off its prediction (the Zoe's WLTC
    same-stops at 0.95 x keeps 1.44 %) says so, and says which figure to trust; one
    within it does not."""
    import dataclasses

    res = optimize("nissan_leaf_30kwh", cycle="hwfet")
    assert res.success and abs(res.mismatch_percent) < 0.5
    assert "trust the re-simulated drop" not in res.report()
    off = dataclasses.replace(res, predicted_soc_drop=0.98 * res.predicted_soc_drop)
    assert off.mismatch_percent == pytest.approx(100 * (1 / 0.98 - 1) + res.mismatch_percent / 0.98)
    assert "more than the 0.5 % evplan states" in off.report()
    assert "trust the re-simulated drop" in off.report()
