"""Receding-horizon replanning: the closed loop against the full-horizon plan."""

from __future__ import annotations

import json

import pytest
from conftest import pdf_pages

import evplan
from evplan.cli import main
from evplan.errors import InputError
from evplan.ocp.replan import Disturbance, parse_disturbance, replan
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
