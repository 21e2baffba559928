"""Eco-driving OCP: consistency with the simulator, global check, bounds, oracles, I/O."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import evplan
from evplan.cli import main
from evplan.cycles import DriveCycle, available
from evplan.errors import InputError
from evplan.model import model_functions
from evplan.model.equations import POWER_FLOW_OUTPUTS
from evplan.ocp import Comfort, optimize, pareto_front
from evplan.ocp.dp import dp_microtrip
from evplan.routes import available_routes, load_route

#: every test here solves NLPs (seconds each): run with -m slow or the README command
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
LEAF = evplan.load_vehicle("nissan_leaf_30kwh")
#: Re-simulation must reproduce the predicted SOC drop within this share of the drop.
MISMATCH_PERCENT = 0.5
PB = POWER_FLOW_OUTPUTS.index("battery_power_w")


def _rezero(c: DriveCycle) -> DriveCycle:
    return DriveCycle(name=c.name, time_s=c.time_s - c.time_s[0], speed_mps=c.speed_mps)


@pytest.mark.parametrize("name", available())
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


def test_flat_road_long_trip_is_near_constant_cruise():
    t = np.arange(0.0, 601.0)
    v = np.interp(t, [0, 20, 580, 600], [0, 14.0, 14.0, 0])
    cyc = DriveCycle(name="cruise", time_s=t, speed_mps=v)
    res = optimize(LEAF, cycle=cyc)
    s = res.as_cycle().speed_mps[120:480]
    assert s.std() / s.mean() < 0.01


def test_pareto_front_is_monotone_and_above_bounds():
    ece = _rezero(evplan.load_cycle("nedc").microtrips()[2])
    front = pareto_front(LEAF, ece, [55, 60, 70, 85, 100])
    drops = [r.predicted_soc_drop for r in front]
    assert all(r.success for r in front)
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(drops))
    for r in front:
        assert r.predicted_soc_drop > r.bounds["same_stops_soc_drop"]
        assert r.duration_s <= r.trip_time_limit_s + 1e-6


def test_two_grid_resolutions_agree():
    # stated tolerance: halving the time step changes the optimal SOC drop by < 1 %
    nedc = evplan.load_cycle("nedc")
    coarse = optimize(LEAF, cycle=nedc)
    fine = optimize(LEAF, cycle=nedc.resample(0.5))
    assert fine.predicted_soc_drop == pytest.approx(coarse.predicted_soc_drop, rel=0.01)


@pytest.mark.parametrize("name", available_routes())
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


BAD_ROUTES = [
    (
        "[route]\nlength_m = 1000\n[[speed_limit]]\nstart_m = 0\nend_m = 600\nlimit_kmh = 50\n"
        "[[speed_limit]]\nstart_m = 500\nend_m = 1000\nlimit_kmh = 30\n",
        "[[speed_limit]] #2: starts at 500 m, before the previous segment ends (600 m)",
    ),
    (
        "[route]\nlength_m = 1000\n[[speed_limit]]\nstart_m = 0\nend_m = 600\nlimit_kmh = -5\n",
        "[[speed_limit]] #1: limit_kmh must be positive",
    ),
    (
        "[route]\nlength_m = 1000\n[[stop]]\nposition_m = 1200\ndwell_s = 5\n",
        "[[stop]] #1: position_m (1200) is at or beyond the route end",
    ),
    (
        "[route]\nlength_m = 1000\n[[stop]]\nposition_m = 700\n[[stop]]\nposition_m = 300\n",
        "[[stop]] #2: position_m (300) must be more than 1 m after the previous stop",
    ),
    ("[route]\nlength_m = 1000\nspeed_limit_kmh = 50\n", "[route]: unknown key 'speed_limit_kmh'"),
    (
        "[route]\nlength_m = 1000\n[[stops]]\nposition_m = 3\n",
        "unknown table [stops]. Did you mean 'stop'",
    ),
    (
        "[route]\nlength_m = 1000\n[elevation]\ndistance_m = [0, 500]\nelevation_m = [0, 1]\n",
        "[elevation]: distance_m must cover 0 to 1000 m",
    ),
    ("[route]\n", "[route]: missing length_m"),
]


@pytest.mark.parametrize(("text", "message"), BAD_ROUTES)
def test_bad_route_files_get_a_located_one_line_error(tmp_path, text, message, capsys):
    p = tmp_path / "route.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as exc:
        load_route(str(p))
    assert message in str(exc.value) and str(p) in str(exc.value)
    assert (
        main(
            [
                "optimize",
                "--vehicle",
                "nissan_leaf_30kwh",
                "--route",
                str(p),
                "--trip-time-s",
                "100",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err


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


def test_cli_optimize_writes_the_contract(tmp_path):
    out = tmp_path / "opt"
    assert (
        main(["optimize", "--vehicle", "nissan_leaf_30kwh", "--cycle", "nedc", "--out", str(out)])
        == 0
    )
    prof = evplan.load_cycle(str(out / "profile.csv"))
    assert prof.duration_s == pytest.approx(1180)
    s = json.loads((out / "summary.json").read_text())
    for k in (
        "success",
        "status",
        "duration_s",
        "distance_m",
        "predicted_soc_drop",
        "soc_drop",
        "baseline_soc_drop",
        "saving_percent",
        "solve_time_s",
    ):
        assert k in s
    assert s["success"] and s["saving_percent"] > 0
    assert (out / "eco_driving.pdf").stat().st_size > 10_000


def test_example_script_runs(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "eco_driving.py"), str(tmp_path / "eco")],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    assert "NEDC saving" in proc.stdout


def test_fatrop_is_refused_with_a_clear_reason():
    ece = _rezero(evplan.load_cycle("nedc").microtrips()[2])
    with pytest.raises(InputError, match="FATROP is not offered: its structure detection"):
        optimize(LEAF, cycle=ece, solver="fatrop")
    with pytest.raises(InputError, match="must be one of ipopt"):
        optimize(LEAF, cycle=ece, solver="snopt")
