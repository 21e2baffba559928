"""Trips across charges (evplan.ocp.charging): the leg drive against a step-by-step
construction, charging against its closed form, the plan against its dynamic-program
bound, the baselines and its own re-simulation, and the errors a user can make."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest
from conftest import FLAT_OCV, make_vehicle

import evplan
from evplan.cli import main
from evplan.errors import InfeasibleError, InputError
from evplan.model.params import Charging
from evplan.ocp.charging import (
    ChargeTable,
    charge_time_table,
    drive,
    integrate_charge,
    plan_trip,
)
from evplan.routes import Charger, read_route_text
from evplan.units import kmh_to_mps

LEAF = "nissan_leaf_30kwh"


def _route(length_km: float, chargers, *, limits=((0.0, 1.0, 110.0),), hills=30.0, name="r"):
    """A synthetic route TOML: limits as (from, to) fractions of the length and km/h,
    chargers as (km, kW), a sine of hills [m]."""
    length = length_km * 1000.0
    lines = ["[route]", f'name = "{name}"', f"length_m = {length}", "synthetic = true"]
    for a, b, kmh in limits:
        lines += ["[[speed_limit]]", f"start_m = {a * length}", f"end_m = {b * length}"]
        lines += [f"limit_kmh = {kmh}"]
    for km, kw in chargers:
        lines += ["[[charger]]", f"position_m = {km * 1000.0}", f"max_power_kw = {kw}"]
    d = np.linspace(0.0, length, 41)
    z = 200.0 + hills * np.sin(d / 9000.0)
    lines += ["[elevation]", f"distance_m = {d.tolist()}", f"elevation_m = {z.tolist()}"]
    return read_route_text("\n".join(lines), source=f"{name}.toml")


def test_the_leg_drive_is_the_step_by_step_rule_driver():
    """The closed-form passes (cumulative minima of v² ∓ 2as) against the loop."""
    route = _route(12.0, [], limits=((0.0, 0.4, 90.0), (0.4, 0.7, 50.0), (0.7, 1.0, 120.0)))
    caps = [(0.0, 6000.0, kmh_to_mps(100.0)), (6000.0, 12000.0, kmh_to_mps(80.0))]
    cyc = drive(route, 0.0, 12000.0, caps, rest_start=True, rest_end=True)
    s = cyc.distance_m
    cap = np.minimum(route.limit_at(s), np.where(s <= 6000.0, caps[0][2], caps[1][2]))
    v = cap.copy()
    v[[0, -1]] = 0.0
    for i in range(s.size - 1):
        v[i + 1] = min(v[i + 1], math.sqrt(v[i] ** 2 + 2 * 1.0 * (s[i + 1] - s[i])))
    for i in range(s.size - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * 1.0 * (s[i + 1] - s[i])))
    assert np.allclose(cyc.speed_mps, v, atol=1e-6)
    assert cyc.total_distance_m == pytest.approx(12000.0, rel=1e-9)
    through = drive(route, 0.0, 12000.0, caps, rest_start=False, rest_end=False)
    assert through.speed_mps[0] == pytest.approx(kmh_to_mps(90.0))
    assert through.duration_s < cyc.duration_s


def test_charging_time_is_the_closed_form_on_a_flat_battery():
    """Flat OCV, constant charger power: the SOC rate is constant, from Voc·I = I²R + P
    solved for I (charging: P < 0), so the time is ΔSOC / rate exactly."""
    veh = make_vehicle(**{"battery.cell_ocv_soc": [0.0, 1.0], "battery.cell_ocv_v": FLAT_OCV})
    veh = dataclasses.replace(veh, charging=Charging(dc_soc=(0.0, 1.0), dc_power_w=(5e5, 5e5)))
    ch = Charger(1000.0, 40e3)
    b = veh.battery
    voc = b.cells_in_series * b.cell_ocv_v[0]
    p = -veh.charging.charging_efficiency * 40e3
    r = b.resistance_ohm
    current = (voc - math.sqrt(voc**2 - 4 * r * p)) / (2 * r)  # negative
    rate = -current * b.charge_efficiency / (3600.0 * b.capacity_ah)
    table = charge_time_table(veh, ch)
    assert table.duration_s(0.2, 0.7) == pytest.approx(0.5 / rate, rel=1e-9)
    t_int, e_int = integrate_charge(veh, ch, 0.2, 0.7)
    assert t_int == pytest.approx(0.5 / rate, rel=1e-9)
    assert e_int == pytest.approx(40e3 * 0.5 / rate / 3600.0, rel=1e-9)


def test_the_leaf_charges_as_its_curve_says():
    """The table and a time integration agree on the packaged Leaf (a tapering curve)."""
    veh = evplan.load_vehicle(LEAF)
    ch = Charger(1000.0, 150e3)
    table = charge_time_table(veh, ch)
    assert isinstance(table, ChargeTable)
    t_int, e_int = integrate_charge(veh, ch, 0.1, 0.9)
    assert table.duration_s(0.1, 0.9) == pytest.approx(t_int, rel=1e-4)
    assert table.energy_wh(0.1, 0.9) == pytest.approx(e_int, rel=1e-4)
    # above 80 % the curve tapers: the last 10 %-pt take longer than the 10 before them
    assert table.duration_s(0.8, 0.9) > 1.2 * table.duration_s(0.7, 0.8)


def _check_plan(res, reserve):
    s = res.summary()
    p = res.plan
    assert res.success
    assert p.total_time_s <= res.dp_total_s + 1e-6  # never slower than its bound
    assert p.total_time_s >= 0.98 * res.dp_total_s  # and the bound is within 2 %
    assert s["resimulated_min_soc"] >= reserve - 1e-9
    for c in s["charge_checks"]:
        assert c["table_s"] == pytest.approx(c["integrated_s"], rel=1e-3)
        assert c["table_wh"] == pytest.approx(c["integrated_wh"], rel=1e-3)
    # SOC book-keeping: start + charged − used = arrival, stop by stop
    charged = p.departure_soc - p.arrival_soc[:-1]
    assert np.all(charged >= -1e-12)
    assert np.all(charged[~p.stopped[:-1]] == pytest.approx(0.0, abs=1e-12))
    # every stop the plan makes is at a charger and charges
    for i in np.flatnonzero(p.stopped[1:-1]) + 1:
        assert res.stops[i].charger is not None and p.charge_s[i] > 0
    if res.rule is not None:
        assert p.total_time_s < res.rule.total_time_s


def test_a_two_charger_trip_is_planned_within_its_bound_and_re_simulates():
    route = _route(260.0, [(80.0, 50.0), (150.0, 150.0), (205.0, 75.0)], name="two_day")
    res = plan_trip(LEAF, route, reserve_soc=0.1)
    _check_plan(res, 0.1)
    assert res.plan.stops_made >= 1
    files = res.files()
    assert set(files) == {"plan.csv", "timeseries.csv", "summary.json"}
    ts = res.timeseries()
    assert ts["trip_time_s"].is_monotonic_increasing
    assert ts["trip_time_s"].iloc[-1] == pytest.approx(res.plan.total_time_s, rel=0.01)


def test_no_charger_can_save_a_trip_beyond_reach():
    # a 400-km leg: beyond a 30 kWh Leaf even at the slowest cruise (60 km/h, about 85 Wh/km)
    route = _route(500.0, [(60.0, 150.0), (460.0, 150.0)], name="gap")
    with pytest.raises(InfeasibleError, match=r"leg 2 .* out of reach"):
        plan_trip(LEAF, route)


def test_a_vehicle_without_a_charging_curve_is_told_what_to_add():
    veh = make_vehicle()
    with pytest.raises(InputError, match=r"\[charging\]"):
        plan_trip(veh, _route(50.0, [(20.0, 50.0)]))


def test_charger_entries_are_checked():
    bad = "[route]\nlength_m = 10000.0\n[[charger]]\nposition_m = 5000.0\nmax_power = 50.0\n"
    with pytest.raises(InputError, match="max_power_kw"):
        read_route_text(bad, "x.toml")
    outside = "[route]\nlength_m = 10000.0\n[[charger]]\nposition_m = 20000.0\nmax_power_kw = 50\n"
    with pytest.raises(InputError, match="inside the route"):
        read_route_text(outside, "x.toml")


def test_the_charging_table_is_checked():
    veh = make_vehicle()
    with pytest.raises(InputError, match="dc_soc must increase"):
        dataclasses.replace(
            veh, charging=Charging(dc_soc=(0.0, 0.5, 0.4, 1.0), dc_power_w=(1e4,) * 4)
        )
    with pytest.raises(InputError, match="dc_power_w must be positive"):
        dataclasses.replace(veh, charging=Charging(dc_soc=(0.0, 1.0), dc_power_w=(1e4, 0.0)))


def test_cli_trip_equals_the_library_and_an_unreachable_trip_is_exit_1(tmp_path, capsys):
    route = _route(260.0, [(80.0, 50.0), (150.0, 150.0), (205.0, 75.0)], name="two_day")
    path = tmp_path / "two_day.toml"
    path.write_text(_route_text(route))
    out = tmp_path / "out"
    assert (
        main(["trip", "--vehicle", LEAF, "--route", str(path), "--out", str(out), "--quiet"]) == 0
    )
    cli = json.loads((out / "summary.json").read_text())
    lib = plan_trip(LEAF, str(path)).summary()
    assert cli["plan"]["total_time_s"] == pytest.approx(lib["plan"]["total_time_s"], rel=1e-12)
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "plan.csv",
        "summary.json",
        "timeseries.csv",
        "trip.pdf",
    ]
    gap = tmp_path / "gap.toml"
    gap.write_text(_route_text(_route(500.0, [(60.0, 150.0), (460.0, 150.0)], name="gap")))
    capsys.readouterr()
    code = main(["trip", "--vehicle", LEAF, "--route", str(gap), "--out", str(tmp_path / "g")])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("evplan: error")]
    assert code == 1 and len(err) == 1 and "out of reach" in err[0]
    assert not (tmp_path / "g").exists() or not any((tmp_path / "g").iterdir())


def _route_text(route) -> str:
    """A route TOML of a route made by :func:`_route` (limits, chargers, elevation)."""
    lines = ["[route]", f'name = "{route.name}"', f"length_m = {route.length_m}"]
    lines.append("synthetic = true")
    for a, b, v in route.limits:
        lines += ["[[speed_limit]]", f"start_m = {a}", f"end_m = {b}", f"limit_kmh = {v * 3.6}"]
    for ch in route.chargers:
        lines += ["[[charger]]", f"position_m = {ch.position_m}"]
        lines += [f"max_power_kw = {ch.max_power_w / 1000.0}"]
    lines += ["[elevation]", f"distance_m = {[float(x) for x in route.elevation_distance_m]}"]
    lines += [f"elevation_m = {[float(x) for x in route.elevation_m]}"]
    return "\n".join(lines) + "\n"


@pytest.mark.slow
@pytest.mark.parametrize(
    "vehicle",
    [
        "nissan_leaf_30kwh",
        "fastsim_chevrolet_bolt_ev_2020",
        "fastsim_tesla_model_3_rwd_2022",
        "fastsim_renault_zoe_ze50_2022",
    ],
)
def test_the_packaged_long_route_for_every_production_vehicle(vehicle):
    """Within 2 % of its DP bound, never slower, faster than the rule planner, and the
    re-simulated SOC keeps the reserve (the route: 500 km, 8 chargers)."""
    res = plan_trip(vehicle, "long_highway")
    _check_plan(res, res.reserve_soc)
    assert res.rule is not None  # the rule planner finishes: the margin is a real one


@pytest.mark.slow
@pytest.mark.parametrize(
    "chargers,limits",
    [
        ([(70.0, 50.0), (140.0, 150.0), (230.0, 100.0), (300.0, 50.0)], ((0.0, 1.0, 130.0),)),
        (
            [(55.0, 150.0), (110.0, 50.0), (165.0, 50.0), (250.0, 150.0), (330.0, 75.0)],
            ((0.0, 0.5, 100.0), (0.5, 1.0, 120.0)),
        ),
    ],
)
def test_other_routes_stay_within_the_bound(chargers, limits):
    route = _route(380.0, chargers, limits=limits, hills=120.0, name="other")
    res = plan_trip("fastsim_renault_zoe_ze50_2022", route)
    _check_plan(res, res.reserve_soc)


def test_the_least_energy_plan_arrives_in_time_and_uses_less_than_the_fastest():
    """The Lagrangian search: the plan keeps the latest arrival, uses no more energy than
    the fastest plan, and the time-energy front trades one for the other monotonically."""
    route = _route(260.0, [(80.0, 50.0), (150.0, 150.0), (205.0, 75.0)], name="two_day")
    fast = plan_trip(LEAF, route)
    latest = fast.plan.total_time_s + 1200.0
    slow = plan_trip(LEAF, route, objective="energy", latest_arrival_s=latest)
    assert slow.success
    assert slow.plan.total_time_s <= latest + 1e-6
    assert slow.plan.energy_wh < fast.plan.energy_wh
    assert slow.summary()["resimulated_min_soc"] >= slow.reserve_soc - 1e-9
    front = sorted(fast.front, key=lambda f: f["total_time_s"])
    assert len(front) >= 3
    energies = [f["energy_wh"] for f in front]
    assert all(b <= a + 1e-6 for a, b in itertools.pairwise(energies))
    with pytest.raises(InfeasibleError, match="latest arrival"):
        plan_trip(LEAF, route, latest_arrival_s=0.5 * fast.plan.total_time_s)
    with pytest.raises(InputError, match="latest arrival"):
        plan_trip(LEAF, route, objective="energy")


def test_a_latest_arrival_the_least_time_plan_keeps_is_accepted():
    """The feasibility of a latest arrival is judged on the least-time plan (the DP's,
    refined continuously), not on the DP's grid: the Zoe's least-time plan of long_highway
    arrives about 40 s before the grid's, and a limit between the two was refused as "the
    fastest takes 6 h 01 min" for a limit of 6 h 01 min."""
    zoe = "fastsim_renault_zoe_ze50_2022"
    fast = plan_trip(zoe, "long_highway")
    assert fast.plan.total_time_s < fast.dp.total_time_s  # the refinement gains here
    latest = 0.5 * (fast.plan.total_time_s + fast.dp.total_time_s)
    slow = plan_trip(zoe, "long_highway", objective="energy", latest_arrival_s=latest)
    assert slow.success, slow.message
    assert slow.plan.total_time_s <= latest + 1e-6
    with pytest.raises(InfeasibleError, match=r"the fastest takes .* h\)"):
        plan_trip(zoe, "long_highway", latest_arrival_s=fast.plan.total_time_s - 120.0)


def test_the_fixed_cruise_baseline_is_labelled_with_its_speed():
    """Below 100 km/h of --max-speed-kmh the fixed cruise runs at the cap: its label
    and the summary say so (it said "fixed 100 km/h" while driving 80)."""
    res = plan_trip("fastsim_renault_zoe_ze50_2022", "long_highway", max_speed_kmh=80.0)
    assert res.fixed_cruise_kmh == pytest.approx(80.0)
    assert res.summary()["fixed_cruise_kmh"] == pytest.approx(80.0)
    assert "fixed 80 km/h" in res.report() and "100 km/h" not in res.report()
    driving = res.fixed.leg_time_s.sum()
    assert driving == pytest.approx(500e3 / kmh_to_mps(80.0), rel=0.02)


@pytest.mark.slow
def test_the_default_reserve_and_top_fit_the_batterys_window():
    """A battery with min_soc 0.3 (or max_soc 0.7) was refused with '--reserve-soc: must be
    in [0.3, 0.9], got 0.1', an option the user never gave: the defaults now sit inside
    the battery's window."""
    leaf = evplan.load_vehicle(LEAF)
    narrow = leaf.replace(**{"battery.min_soc": 0.3})
    res = plan_trip(narrow, "long_highway")
    assert res.reserve_soc == pytest.approx(0.3)
    assert res.success, res.message
    low_top = leaf.replace(**{"battery.initial_soc": 0.7}).replace(**{"battery.max_soc": 0.7})
    assert plan_trip(low_top, "long_highway").max_charge_soc == pytest.approx(0.7)
