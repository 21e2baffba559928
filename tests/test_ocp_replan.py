"""Receding-horizon replanning: the closed loop against the full-horizon plan."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import pdf_pages

import evplan
from evplan.cli import main
from evplan.driving.rules import GradedRoad, on_road
from evplan.errors import EvplanWarning, InputError
from evplan.ocp.inputs import as_route
from evplan.ocp.problem import TripNLP
from evplan.ocp.replan import (
    Disturbance,
    grid_reserve_s,
    hindsight_optimum,
    parse_disturbance,
    replan,
)
from evplan.ocp.road import trip_from_route
from evplan.routes import crossings, load_route

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")
ROUTE = load_route("three_lights")


@pytest.fixture(scope="module")
def undisturbed():
    return replan(LEAF, ROUTE, 300.0)


def test_undisturbed_closed_loop_reproduces_the_full_horizon_optimum(undisturbed):
    res = undisturbed
    assert res.success and res.summary()["replans_failed"] == 0
    # energy within 0.5 % of the plan, arrival on time, every light on green
    assert abs(res.energy_gap_percent) < 0.5
    assert res.simulation.summary["duration_s"] <= 300.0 + res.step_s
    assert res.summary()["lights_passed_on_green"] is True
    # the plant's coulomb counting and evplan.simulate of the closed-loop trace agree
    assert res.plant_soc_drop == pytest.approx(res.simulation.summary["soc_drop"], rel=1e-9)
    # undisturbed, every horizon ends on the plan: the terminal slack stays at zero
    assert res.trace["terminal_slack_m"].max() < 0.01


def test_closed_loop_honours_limits_and_comfort(undisturbed):
    ts = undisturbed.simulation.timeseries
    assert ts["speed_mps"].max() <= ROUTE.default_limit_mps + 1e-6
    assert ts["acceleration_mps2"].max() <= 2.0 + 1e-6
    assert ts["acceleration_mps2"].min() >= -2.5 - 1e-6
    assert 0 <= ts["soc"].min() <= ts["soc"].max() <= 1


def test_disturbed_closed_loop_still_passes_on_green_and_costs_more():
    dist = [
        Disturbance("gust", 30, 60, 10.0),
        Disturbance("lead", 100, 130, 6.0),
        Disturbance("light", 150, 150, 10.0, light=3),
    ]
    res = replan(LEAF, ROUTE, 300.0, disturbances=dist)
    assert res.success
    c = crossings(res.simulation.cycle, res.final_route.lights)
    assert c["green"].all()
    assert res.energy_gap_percent > 0  # a head wind and a hold-up cannot save energy
    ts = res.simulation.timeseries.set_index("time_s")
    # held behind the lead vehicle: braking at the comfort bound to its speed, then at most it
    assert ts.loc[100:103, "acceleration_mps2"].min() >= -2.5 - 1e-9
    assert ts.loc[104:130, "speed_mps"].max() <= 6.0 + 1e-9
    assert res.plant_soc_drop == pytest.approx(res.simulation.summary["soc_drop"], rel=1e-9)


@pytest.mark.parametrize(
    ("kind", "text", "message"),
    [
        ("gust", "1,2", "three numbers"),
        ("lead", "5,3,20", "must be after start"),
        ("light", "0,10,5", "LIGHT must be 1, 2"),
        ("gust", "a,b,c", "three numbers"),
    ],
)
def test_bad_disturbances_are_explained(kind, text, message):
    with pytest.raises(InputError, match=message):
        parse_disturbance(kind, text)


def test_unknown_light_and_bad_horizon_are_refused():
    with pytest.raises(InputError, match="light #7 does not exist"):
        replan(LEAF, ROUTE, 300.0, disturbances=[Disturbance("light", 5, 5, 1.0, light=7)])
    with pytest.raises(InputError, match="multiple"):
        replan(LEAF, ROUTE, 300.0, horizon_s=10.5, step_s=1.0)


def test_cli_replan_writes_trace_times_and_report(tmp_path, capsys):
    out = tmp_path / "rp"
    assert (
        main(
            [
                "replan",
                "--route",
                "three_lights",
                "--trip-time-s",
                "300",
                "--horizon-s",
                "20",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert "median" in capsys.readouterr().out
    doc = json.loads((out / "summary.json").read_text())
    assert doc["horizon_s"] == 20 and doc["replans"] > 250
    import pandas as pd

    tr = pd.read_csv(out / "closed_loop.csv")
    assert {"time_s", "position_m", "speed_mps", "soc", "solve_time_s", "iterations"} <= set(tr)
    pages = pdf_pages(out / "replan.pdf")
    assert pages[0].startswith("Receding-horizon replanning: three_lights")
    assert f"energy gap {doc['energy_gap_percent']:+.2f} %" in pages[0]
    assert f"{doc['soc_drop'] * 100:.4f} %-pt" in pages[0]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("route", "limit", "disturbances"),
    [
        ("hilly_commute", 700.0, ()),
        ("flat_town", 600.0, ()),
        ("hilly_commute", 700.0, (Disturbance("lead", 100.0, 220.0, 25.0 / 3.6),)),
    ],
)
def test_closed_loop_stands_at_every_stop_sign_for_its_dwell(route, limit, disturbances):
    """Stop signs in the loop: held at or before each sign until the vehicle has stood there
    its dwell; the horizon's target is the sign, at rest, when the plan is there (or as soon
    as the vehicle can be). The audit checks every dwell on the closed loop's drive."""
    r = load_route(route)
    res = replan(LEAF, r, limit, disturbances=disturbances)
    assert res.success, res.violations
    d, t, v = (
        res.simulation.cycle.distance_m,
        res.simulation.cycle.time_s,
        res.simulation.cycle.speed_mps,
    )
    for x, dwell in r.stops:
        rest = (abs(d - x) < 0.05) & (v < 0.05)
        assert t[rest].max() - t[rest].min() >= dwell - 1e-6
    assert res.simulation.cycle.duration_s <= limit + 1e-6
    if not disturbances:
        assert abs(res.summary()["energy_gap_percent"]) < 5.0


@pytest.mark.slow
@pytest.mark.parametrize(("step_s", "horizon_s"), [(2.0, 60.0), (5.0, 100.0), (10.0, 100.0)])
def test_a_coarse_grid_keeps_dwells_and_a_tight_limit(step_s, horizon_s):
    """On a coarse grid the loop's arrival at a stop waits for a sample and its dwell ends
    on one: the dwell is rounded up to whole steps (a 15-s dwell on a 2-s grid stood 14 s)
    and the plan ends what the grid can cost inside the limit (a 5-s grid ran 25 s over
    hilly_commute's 500 s with no disturbance)."""
    r = load_route("hilly_commute")
    res = replan(LEAF, r, 500.0, step_s=step_s, horizon_s=horizon_s, hindsight=False)
    assert res.success, res.message
    assert res.simulation.cycle.duration_s <= 500.0 + 1e-6
    assert res.grid_reserve_s == res.grid_reserve_needed_s > 0
    assert res.plan.duration_s <= 500.0 - res.grid_reserve_s + 1e-6


def test_grid_reserve_counts_each_stop_its_dwell_rounding_and_the_end():
    r = load_route("hilly_commute")  # stops with dwells of 15 s and 10 s
    dwells = [d for _, d in r.stops]
    assert sorted(dwells) == [10.0, 15.0]
    # 1-s grid: a sample's wait per stop; a limit on the grid costs nothing at the end
    assert grid_reserve_s(r, 1.0, 500.0) == pytest.approx(2.0)
    # 2-s grid: 2 + 1 (15 s rounded up to 16) at one stop, 2 at the other
    assert grid_reserve_s(r, 2.0, 500.0) == pytest.approx(5.0)
    # a limit 0.5 s past a sample: the arrival may wait for the next one
    assert grid_reserve_s(r, 2.0, 501.5) == pytest.approx(6.5)
    # past both stops: only the end; a minimum per stop (the re-solve's) where larger
    x_last = max(x for x, _ in r.stops)
    assert grid_reserve_s(r, 2.0, 501.5, from_m=x_last + 1) == pytest.approx(1.5)
    assert grid_reserve_s(r, 1.0, 500.0, per_stop_s=3.0) == pytest.approx(6.0)


# ------------------------------------------------------------ re-solving the rest
def test_trip_started_under_way_is_checked():
    with pytest.raises(InputError, match="cannot start braking"):
        trip_from_route(ROUTE, 200.0, start_m=100.0, initial_acceleration_mps2=-1.0)
    with pytest.raises(InputError, match=r"must be in \[0, 3200\)"):
        trip_from_route(ROUTE, 200.0, start_m=ROUTE.length_m)
    trip, _ = trip_from_route(ROUTE, 200.0, start_m=1000.0, initial_speed_mps=10.0)
    assert trip.phases[0].start_m == 1000.0 and len(trip.crossings) == 2  # two lights ahead
    with pytest.raises(InputError, match="no state 'cabin_temp_c'"):
        TripNLP(LEAF, dataclasses.replace(trip, initial_state={"cabin_temp_c": 20.0}))


def test_rest_of_the_plan_from_its_own_state_is_its_own_tail():
    """Bellman: re-solved from the plan's own state a third of the way, with the plan's
    windows, the rest costs what the plan's tail costs (another grid: within 1 %) and
    keeps the start: speed, acceleration (the jerk bound from the first interval), SOC."""
    from evplan.ocp.lights import optimize_lights
    from evplan.ocp.replan import resolve_from_plan

    lights = optimize_lights(LEAF, ROUTE, 300.0, baselines=False)
    plan = lights.optimum
    ts = plan.simulation.timeseries
    row = ts.iloc[int(np.searchsorted(ts["time_s"], 100.0))]
    state = {
        "time_s": row["time_s"],
        "position_m": row["distance_m"],
        "speed_mps": row["speed_mps"],
    }
    rest, figures = resolve_from_plan(LEAF, ROUTE, plan, 100.0, 300.0)
    assert figures["success"] and rest is not None
    assert rest.speed_mps[0] == pytest.approx(state["speed_mps"], abs=1e-12)
    assert rest.position_m[0] == state["position_m"] and rest.time_s[0] == state["time_s"]
    tail = float(row["soc"]) - plan.simulation.summary["final_soc"]
    cyc = evplan.DriveCycle(
        name="rest", time_s=rest.time_s - rest.time_s[0], speed_mps=rest.speed_mps
    )
    _, road = trip_from_route(ROUTE, 300.0)
    s0 = state["position_m"]
    shifted = GradedRoad(lambda d: road.grade(d + s0), lambda d: road.elevation_m(d + s0))
    on = on_road(cyc, shifted)
    sim = evplan.simulate(LEAF.replace(**{"battery.initial_soc": float(row["soc"])}), on)
    assert sim.summary["soc_drop"] == pytest.approx(tail, rel=0.01)
    assert rest.time_s[-1] <= 300.0 + 1e-6
    # the jerk bound holds from the measured acceleration on
    h1 = rest.time_s[1] - rest.time_s[0]
    a1 = (rest.speed_mps[1] - rest.speed_mps[0]) / h1
    assert abs(a1 - row["acceleration_mps2"]) / h1 <= 2.5 + 1e-6


@pytest.mark.slow
def test_resolving_after_a_hold_up_saves_energy_and_the_hindsight_bounds_it():
    """Held behind a slow vehicle, re-solving the rest of the trip from the measured state
    spends less than only rejoining the first plan; the hindsight optimum (the hold-up
    known) lies between the plan and either closed loop."""
    dist = [Disturbance("lead", 60, 100, 20 / 3.6)]
    never = replan(LEAF, ROUTE, 300.0, disturbances=dist, resolve_lag_m=None)
    resolved = replan(LEAF, ROUTE, 300.0, disturbances=dist, plan=never.plan)
    assert never.success and resolved.success
    assert never.summary()["resolves"] == 0 < resolved.summary()["resolves_succeeded"]
    drop_never = never.simulation.summary["soc_drop"]
    drop_resolved = resolved.simulation.summary["soc_drop"]
    assert drop_resolved < 0.98 * drop_never
    plan = never.plan.resimulated_soc_drop
    for res in (never, resolved):
        hs = res.hindsight
        assert hs.success, hs.message
        assert plan < hs.soc_drop <= res.simulation.summary["soc_drop"] * (1 + 1e-6)
        assert res.cost_of_not_knowing_percent >= -1e-4
        assert res.cost_of_disturbances_percent > 0


@pytest.mark.slow
def test_hindsight_knows_the_gust():
    """A head-wind gust on an open road: no lag, so no re-solve; the hindsight optimum
    (the gust known) spends less than the closed loop and more than the calm plan."""
    res = replan(LEAF, ROUTE, 300.0, disturbances=[Disturbance("gust", 30, 90, 10.0)])
    assert res.success and res.hindsight.success
    assert res.plan.resimulated_soc_drop < res.hindsight.soc_drop
    assert res.hindsight.soc_drop <= res.simulation.summary["soc_drop"]
    # its re-simulation has the gust as wind
    assert res.hindsight.simulation.timeseries["wind_speed_mps"].max() == pytest.approx(10.0)


@pytest.mark.slow
def test_hindsight_tries_the_neighbouring_green_phases():
    """Knowing a head-wind gust, passing light 2 a signal cycle later than the closed loop
    and the plan did spends less: the local search over the green phases finds it, and
    its drive (re-simulated, every light on green in the loop's trip time) is below both
    hindsights that keep a drive's own phases."""
    dist = [Disturbance("gust", 30, 90, 10.0)]
    res = replan(LEAF, ROUTE, 300.0, disturbances=dist)
    hs = res.hindsight
    assert res.success and hs.success
    kept = [
        hindsight_optimum(LEAF, ROUTE, 300.0, dist, res.simulation, choices_from=d, choices=w)
        for d, w in ((res.simulation, "closed loop"), (res.plan.simulation, "plan"))
    ]
    assert all(k.success for k in kept)
    assert any(hs.phase_shift)
    assert hs.soc_drop < min(k.soc_drop for k in kept) * (1 - 1e-3)
    assert "cycle later" in hs.green_phases or "cycle earlier" in hs.green_phases
    assert res.summary()["hindsight_phase_shift"] == list(hs.phase_shift)
    assert res.cost_of_not_knowing_percent > 0


@pytest.mark.slow
def test_thermal_vehicle_resolves_from_its_measured_temperatures():
    """The Bolt's cabin and pack temperatures are states of the re-solve too: after the
    hold-up it re-solves, and the hindsight optimum in the loop's trip time costs no more
    than the loop (the HVAC draws while the clock runs)."""
    bolt = evplan.load_vehicle("fastsim_chevrolet_bolt_ev_2020_thermal")
    res = replan(
        bolt,
        ROUTE,
        320.0,
        disturbances=[Disturbance("lead", 60, 100, 20 / 3.6)],
        ambient_temp_c=-5.0,
    )
    assert res.success and res.summary()["resolves_succeeded"] >= 1
    hs = res.hindsight
    assert hs.success, hs.message
    assert hs.simulation.summary["duration_s"] <= res.simulation.summary["duration_s"] + 1e-9
    assert hs.soc_drop <= res.simulation.summary["soc_drop"]


def test_a_timing_shift_of_zero_and_a_missing_light_are_refused():
    from evplan.ocp.replan import check_disturbances

    with pytest.raises(InputError, match="changes nothing"):
        check_disturbances(ROUTE, [parse_disturbance("light", "1,10,0")])
    with pytest.raises(InputError, match="does not exist"):
        check_disturbances(ROUTE, [parse_disturbance("light", "4,10,5")])


@pytest.mark.slow
def test_a_timing_shift_judges_crossings_from_its_time_on():
    """Light 1 shifts by +10 s at 200 s, long after the loop passed it (at about 71 s in
    its old green): the audit judges that crossing by the old timing, and the hindsight
    knows nothing that mattered (no cost of the disturbance)."""
    res = replan(LEAF, ROUTE, 300.0, disturbances=[Disturbance("light", 200, 200, 10.0, light=1)])
    assert res.success, res.message
    assert abs(res.cost_of_disturbances_percent) < 0.05


@pytest.mark.slow
def test_logged_trip_with_a_hold_up_arrives_on_time_when_resolved():
    """The packaged logged commute (four stops) at its logged time with a slower vehicle
    ahead: re-solving the rest keeps the trip time (each re-solved rest keeps a reserve per
    stop sign) and spends less than only rejoining the first plan."""
    path = Path(evplan.__file__).parent / "cycles/data/gps/sample_commute.gpx"
    with pytest.warns(EvplanWarning):  # the log's elevation is cleaned (GPS drift)
        route = as_route(str(path))
    dist = [Disturbance("lead", 100, 150, 15 / 3.6)]
    resolved = replan(LEAF, route, 505.0, disturbances=dist, hindsight=False)
    assert resolved.success, resolved.message
    never = replan(
        LEAF,
        route,
        505.0,
        disturbances=dist,
        hindsight=False,
        plan=resolved.plan,
        resolve_lag_m=None,
    )
    assert never.success
    assert resolved.simulation.summary["soc_drop"] < never.simulation.summary["soc_drop"]


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["ipopt", "auto"])
@pytest.mark.parametrize("sig, code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_stops_the_closed_loop_at_once(tmp_path, sig, code, solver):
    """Ctrl-C (or SIGTERM) during the closed loop: the exit code of the signal within
    seconds, nothing written (CasADi would turn a signal inside a solve into a failed
    replan and drive on: a loop once ran 11 minutes past SIGTERM)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "evplan", "replan", "--route", "three_lights"]
    cmd += ["--trip-time-s", "330", "--step-s", "0.1", "--solver", solver, "--out", str(out)]
    # as a job started in the background by a shell, which ignores Ctrl-C: SIGTERM
    # (e.g. from ``timeout``) must stop it still (it once drove on for 11 minutes)
    background = sig == "SIGTERM"
    proc = subprocess.Popen(
        cmd,
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if background else None,
    )
    t0 = time.time()
    for line in proc.stderr:  # wait until the loop has run a while (about 10 s)
        if line.strip().startswith("t = 30 s") or time.time() - t0 > 120:
            break
    assert proc.poll() is None, "the loop ended before the signal"
    os.kill(proc.pid, getattr(signal, sig))
    t_sig = time.time()
    rest = proc.communicate(timeout=120)[1]
    assert proc.returncode == code, rest
    assert time.time() - t_sig < 10
    assert "nothing was written" in rest and "Traceback" not in rest
    assert not out.exists()


def test_a_disturbance_after_the_trip_is_refused_by_name(tmp_path, capsys):
    """A gust from 5000 s on a 330-s trip would never act (seconds taken for something
    else, perhaps): a located error before any solve, not a silent "+0.00 %"."""
    route = load_route("three_lights")
    out = tmp_path / "out"
    gust = Disturbance("gust", 5000.0, 6000.0, 8.0)
    with pytest.raises(InputError, match="never act") as err:
        replan(LEAF, route, 330.0, disturbances=[gust])
    assert err.value.source == "gust"
    assert (
        main(
            [
                "replan",
                "--route",
                "three_lights",
                "--trip-time-s",
                "330",
                "--gust",
                "5000,6000,8",
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert not out.exists()
    assert "--gust: starts at 5000 s" in capsys.readouterr().err


def test_a_plan_of_another_trip_or_vehicle_is_refused():
    """A plan of HWFET was tracked along three_lights (an 'energy gap' of -86 %)."""
    other = evplan.optimize(LEAF, cycle="hwfet")
    with pytest.raises(InputError, match="route three_lights is"):
        replan(LEAF, ROUTE, 300.0, plan=other, hindsight=False)
    with pytest.raises(InputError, match=r"must be the result of evplan\.optimize"):
        replan(LEAF, ROUTE, 300.0, plan="x", hindsight=False)
