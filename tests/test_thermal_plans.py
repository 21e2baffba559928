"""Weather in every job: range against ambient, plans with thermal states, the heating as a
decision of the plan (checked on the re-simulated drive), the CLI giving the library's answer."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import evplan
from evplan.cli import main
from evplan.errors import InputError
from evplan.model.range import estimate_range, range_vs_ambient
from evplan.ocp.trip import Comfort

BOLT = "fastsim_chevrolet_bolt_ev_2020_thermal"
#: A winter highway trip: HWFET with its stops, at -10 °C, the cabin and pack warm at the start.
WINTER_HWFET = {
    "cycle": "hwfet",
    "mode": "same-stops",
    "ambient_temp_c": -10.0,
    "cabin_start_c": 21.0,
    "pack_start_c": 15.0,
}


def test_range_falls_in_the_cold_and_a_heat_pump_keeps_more_of_it():
    v = evplan.load_vehicle(BOLT)
    cyc = evplan.load_cycle("hwfet")
    t = range_vs_ambient(v, cyc, (-10.0, 0.0, 22.0, 35.0))
    res = t[t.heat_source == "resistance"].set_index("ambient_temp_c")
    hp = t[t.heat_source == "heat_pump"].set_index("ambient_temp_c")
    assert res.range_km[-10.0] < res.range_km[0.0] < res.range_km[22.0]
    assert res.range_km[35.0] < res.range_km[22.0]  # cooling costs too
    assert hp.range_km[-10.0] > res.range_km[-10.0] and hp.range_km[0.0] > res.range_km[0.0]
    assert hp.range_km[35.0] == pytest.approx(res.range_km[35.0], rel=1e-12)  # cooling alike
    one = estimate_range(v, cyc, ambient_temp_c=0.0)
    assert res.range_km[0.0] == pytest.approx(one.range_km, rel=1e-12)
    assert res.range_vs_own_22c_percent[22.0] == 0.0
    with pytest.raises(InputError, match="no thermal model"):
        range_vs_ambient(evplan.load_vehicle("nissan_leaf_30kwh"), cyc, (0.0,))


def test_a_sweep_over_the_ambient_soaks_each_variant_at_its_ambient():
    v = evplan.load_vehicle(BOLT)
    cyc = evplan.load_cycle("udds")
    temps = np.array([-15.0, 5.0, 22.0])
    batch = evplan.simulate_batch(v, cyc, {"environment.ambient_temp_c": temps})
    for t, drop in zip(temps, batch["soc_drop"], strict=True):
        assert drop == pytest.approx(
            evplan.simulate(v, cyc, ambient_temp_c=t).summary["soc_drop"], rel=1e-10
        )


def test_a_plan_carries_the_temperatures_and_re_simulates_to_its_prediction():
    r = evplan.optimize(BOLT, **WINTER_HWFET)
    assert r.success, r.message
    assert abs(r.mismatch_percent) < 0.5
    s = r.summary()
    assert s["hvac"] == "thermostat" and s["ambient_temp_c"] == -10.0
    ts = r.simulation.timeseries
    assert ts["cabin_temp_c"].iloc[0] == 21.0 and ts["pack_temp_c"].iloc[0] == 15.0
    assert s["hvac_energy_wh"] > 100.0


def test_the_planned_heating_keeps_the_band_and_beats_the_thermostat_on_the_same_drive():
    r = evplan.optimize(BOLT, **WINTER_HWFET, comfort=Comfort(cabin_band_k=2.0, cabin_warmup_s=0.0))
    assert r.success, r.message
    ts = r.simulation.timeseries
    assert (ts["cabin_temp_c"] - 22.0).abs().max() <= 2.0 + 1e-6  # the band, re-simulated
    th = r.thermostat_simulation
    assert th is not None and np.array_equal(th.cycle.speed_mps, r.simulation.cycle.speed_mps)
    assert r.resimulated_soc_drop < th.summary["soc_drop"]
    assert r.summary()["heating_saving_percent"] > 0
    assert abs(r.mismatch_percent) < 0.5
    # the planned HVAC within its electrical limit at every step
    assert ts["hvac_power_w"].max() <= 5000.0 + 5000.0 + 1.0


def test_options_that_would_be_ignored_are_refused(capsys):
    base = ["range", "--vehicle", BOLT, "--cycle", "hwfet", "--vs-ambient"]
    assert main([*base, "--cabin-start-c", "20"]) == 2
    assert main([*base, "--precondition-min", "10", "--precondition-kw", "3"]) == 2
    assert main(["optimize", "--vehicle", BOLT, "--cycle", "hwfet", "--cabin-warmup-s", "100"]) == 2
    err = capsys.readouterr().err
    assert "--vs-ambient starts soaked" in err and "applies with --cabin-band-k" in err


def test_a_band_for_a_vehicle_without_temperatures_is_refused():
    with pytest.raises(InputError, match="no thermal model"):
        evplan.optimize(
            "nissan_leaf_30kwh", cycle="hwfet", mode="same-stops", comfort=Comfort(cabin_band_k=2)
        )
    with pytest.raises(InputError, match="no thermal model"):
        evplan.optimize("nissan_leaf_30kwh", cycle="hwfet", ambient_temp_c=-5.0)


@pytest.mark.slow
def test_cli_weather_options_give_the_librarys_answers(tmp_path):
    out = tmp_path / "opt"
    args = ["optimize", "--vehicle", BOLT, "--cycle", "hwfet", "--mode", "same-stops"]
    args += ["--ambient-c", "-10", "--cabin-start-c", "21", "--pack-start-c", "15"]
    args += ["--cabin-band-k", "2", "--cabin-warmup-s", "0", "--out", str(out), "--quiet"]
    assert main(args) == 0
    cli = json.loads((out / "summary.json").read_text())
    lib = evplan.optimize(
        BOLT, **WINTER_HWFET, comfort=Comfort(cabin_band_k=2.0, cabin_warmup_s=0.0)
    ).summary()
    for key in ("soc_drop", "hvac_energy_wh", "heating_saving_percent"):
        assert cli[key] == pytest.approx(lib[key], rel=1e-9), key
    rng = tmp_path / "rng"
    assert (
        main(["range", "--vehicle", BOLT, "--cycle", "hwfet", "--vs-ambient", "--out", str(rng)])
        == 0
    )
    table = pd.read_csv(rng / "range_vs_ambient.csv")
    lib_t = range_vs_ambient(evplan.load_vehicle(BOLT), evplan.load_cycle("hwfet"))
    np.testing.assert_allclose(table["range_km"], lib_t["range_km"], rtol=1e-9)
    assert (rng / "range_vs_ambient.pdf").stat().st_size > 10_000
    sim = tmp_path / "sim"
    assert (
        main(
            [
                "simulate",
                "--vehicle",
                BOLT,
                "--cycle",
                "udds",
                "--ambient-c",
                "-6.7",
                "--out",
                str(sim),
            ]
        )
        == 0
    )
    got = json.loads((sim / "summary.json").read_text())
    ref = evplan.simulate(evplan.load_vehicle(BOLT), evplan.load_cycle("udds"), ambient_temp_c=-6.7)
    assert got["summary"]["soc_drop"] == pytest.approx(ref.summary["soc_drop"], rel=1e-12)


def test_preconditioning_draws_on_the_grid_within_its_power_and_saves_battery():
    from evplan.model.simulate import precondition

    v = evplan.load_vehicle(BOLT).replace(**{"environment.ambient_temp_c": -10.0})
    cyc = evplan.load_cycle("udds")
    pre = precondition(v, 30.0, 7.4)
    info = pre.meta["precondition"]
    assert 0 < info["grid_energy_wh"] <= 7.4 * 1000 * 0.5 + 1e-6  # ≤ P for 30 min
    assert info["cabin_c"] > 15.0 and info["pack_c"] > -10.0
    cold = evplan.simulate(v, cyc).summary
    warm = evplan.simulate(v, cyc, precondition_min=30.0, precondition_kw=7.4).summary
    assert warm["precondition_grid_energy_wh"] == pytest.approx(info["grid_energy_wh"])
    assert warm["cabin_start_c"] == pytest.approx(info["cabin_c"])
    assert warm["soc_drop"] < cold["soc_drop"] and warm["initial_soc"] == cold["initial_soc"]
    # a nearly empty battery does not cut the preconditioning short: the grid supplies it
    low = v.replace(**{"battery.initial_soc": 0.12, "battery.min_soc": 0.1})
    assert precondition(low, 30.0, 7.4).meta["precondition"] == pytest.approx(info)
    with pytest.raises(InputError, match="needs both its time"):
        evplan.simulate(v, cyc, precondition_min=30.0)
    with pytest.raises(InputError, match=r"\(0, 50\]"):
        evplan.simulate(v, cyc, precondition_min=30.0, precondition_kw=0.0)


def test_a_band_that_cannot_be_kept_is_infeasible_before_any_solve():
    """Known up front (no IPOPT iteration): a warm-up past the trip's end, a band the HVAC
    at its limits reaches only after the warm-up, a band it cannot hold at all."""
    cases = (
        (
            {"ambient_temp_c": -10.0},
            Comfort(cabin_band_k=2.0, cabin_warmup_s=5000.0),
            "never holds",
        ),
        (
            {"ambient_temp_c": -10.0},
            Comfort(cabin_band_k=2.0, cabin_warmup_s=100.0),
            "after the warm-up",
        ),
        ({"ambient_temp_c": -30.0}, Comfort(cabin_band_k=0.5, cabin_warmup_s=0.0), "cannot keep"),
    )
    for weather, comfort, text in cases:
        r = evplan.optimize(BOLT, cycle="hwfet", mode="same-stops", comfort=comfort, **weather)
        assert not r.success and r.failure == "infeasible" and r.iterations == 0
        assert text in r.message


def test_a_thermal_vehicle_plans_a_cycle_with_short_micro_trips_in_same_stops_mode():
    """NEDC's micro-trips are short under the cycle's top speed: the free phases' first
    guess was a trapezoid at tens of m/s², and a thermal vehicle's temperature guess (the
    thermostat driving it) refused it as a trace, a crash before any solve. Every free
    phase's guess now keeps the comfort bounds' acceleration, and the plan converges."""
    from evplan.ocp import trip_from_cycle
    from evplan.ocp.problem import TripNLP

    vehicle = evplan.load_vehicle(BOLT)
    cycle = evplan.load_cycle("nedc")
    trip, _ = trip_from_cycle(cycle, "same-stops", trip_time_s=cycle.duration_s)
    nlp = TripNLP(vehicle, trip)  # the guess before the cycle's speeds replace it
    v, h, _ = nlp.samples(nlp.x0)
    a = np.diff(v) / h
    comfort = nlp.comfort
    assert a.max() <= comfort.max_acceleration_mps2 * (1 + 1e-9)
    assert a.min() >= -comfort.max_deceleration_mps2 * (1 + 1e-9)
    res = evplan.optimize(BOLT, cycle="nedc", mode="same-stops", trip_time_s=cycle.duration_s)
    assert res.success, res.message
    assert abs(res.mismatch_percent) < 0.5


def test_a_plan_from_a_pack_outside_its_bounds_is_refused_before_any_solve():
    """The plan keeps the pack within battery_thermal's min and max at every sample: from
    -35 °C (the Tesla's floor is -30 °C) no plan exists. It used to take 48 s of solves to
    say "Infeasible_Problem_Detected; the shortest trip time could not be found either"."""
    tesla = "fastsim_tesla_model_3_rwd_2022_thermal"
    floor = evplan.load_vehicle(tesla).battery_thermal.min_temp_c
    with pytest.raises(InputError, match=r"the pack starts at -35 °C, outside the") as err:
        evplan.optimize(tesla, cycle="udds", ambient_temp_c=-20.0, pack_start_c=floor - 5)
    assert err.value.source == "pack_start_c"
    res = evplan.optimize(tesla, cycle="hwfet", ambient_temp_c=-20.0, pack_start_c=floor + 1)
    assert res.success, res.message


@pytest.mark.slow
@pytest.mark.parametrize("ambient_c", [-10.0, 22.0])
def test_a_thermal_plan_at_its_set_point_converges_fast(ambient_c):
    """The Tesla (thermal) on NEDC same-stops at 1.1 x its duration: at 22 °C, its set
    point, the blend of traction and regeneration took 818 iterations over four attempts
    (31 s); with the torque as a control 25, and 45 at -10 °C."""
    res = evplan.optimize(
        "fastsim_tesla_model_3_rwd_2022_thermal",
        cycle="nedc",
        mode="same-stops",
        trip_time_s=1298.0,
        ambient_temp_c=ambient_c,
    )
    assert res.success and abs(res.mismatch_percent) < 0.5
    assert res.iterations <= 60, res.initial_guess
