"""The simulator (evplan.model.simulate): coulomb counting, energy closure, battery limits,
depletion, batches equal single runs, the public contract."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FLAT_OCV, constant_cycle, make_vehicle

import evplan
from evplan.cycles import DriveCycle, available, load
from evplan.errors import BatteryPowerError, InputError
from evplan.model import model_functions, simulate, simulate_batch
from evplan.model.equations import (
    BATTERY_OUTPUTS,
    POWER_FLOW_OUTPUTS,
)
from evplan.model.params import PARAMETER_NAMES, THERMAL_SECTIONS
from evplan.model.simulate import AUDIT_PARTS


def battery(vehicle, soc, p_w) -> dict:
    fns = model_functions(vehicle)
    out = fns.battery(soc, p_w, vehicle.parameter_vector())
    return {n: float(x) for n, x in zip(BATTERY_OUTPUTS, out, strict=True)}


def test_constant_current_soc_drop_by_coulomb_counting():
    aux_w = 5000.0
    veh = make_vehicle(
        **{
            "battery.cell_ocv_v": FLAT_OCV,
            "battery.cell_ocv_soc": [0.0, 1.0],
            "auxiliaries.power_w": aux_w,
        }
    )
    t = 1800.0
    res = simulate(veh, constant_cycle(0.0, t, dt_s=2.0), initial_soc=0.8)
    ts = res.timeseries
    i = ts["battery_current_a"].iloc[1:]
    assert np.ptp(i) < 1e-9  # flat OCV, constant power: constant current
    i0 = i.iloc[0]
    cap_ah = 3 * 23.3
    assert res.summary["soc_drop"] == pytest.approx(i0 * t / (3600 * cap_ah * 0.993), rel=1e-12)


def test_lossless_accelerate_then_brake_returns_to_start_soc():
    veh = make_vehicle(
        **{
            "driveline.transmission_efficiency": 1.0,
            "motor.loss_scale": 0.0,
            "body.drag_coefficient": 1e-12,
            "body.rolling_resistance_coefficient": 0.0,
            "battery.cell_resistance_ohm": 1e-12,
            "battery.cell_ocv_v": FLAT_OCV,
            "battery.cell_ocv_soc": [0.0, 1.0],
            "battery.charge_efficiency": 1.0,
            "battery.discharge_efficiency": 1.0,
            "auxiliaries.power_w": 0.0,
            "battery.max_charge_power_w": 2e6,
        }
    )
    v = np.concatenate([np.linspace(0, 20, 21), np.full(10, 20.0), np.linspace(20, 0, 41)])
    cyc = DriveCycle(name="updown", time_s=np.arange(v.size, dtype=float), speed_mps=v)
    res = simulate(veh, cyc, initial_soc=0.6)
    assert res.summary["final_soc"] == pytest.approx(0.6, abs=1e-9)
    assert res.timeseries["soc"].min() < 0.6 - 1e-3  # it did discharge on the way


def test_battery_power_beyond_voc2_over_4r_is_a_clear_error():
    veh = make_vehicle(
        **{
            "battery.cells_in_series": 10,
            "battery.cell_resistance_ohm": 0.2,
            "battery.cells_in_parallel": 1,
        }
    )
    with pytest.raises(BatteryPowerError, match=r"step \d+ \(t = [\d.]+ s\).*Voc²/4R"):
        simulate(veh, load("udds"))


def test_weak_motor_reports_trace_misses_without_clipping():
    veh = make_vehicle(**{"motor.peak_power_w": 20000.0})
    res = simulate(veh, load("us06"))
    misses = res.trace_misses
    assert res.summary["trace_miss_steps"] == len(misses) > 10
    assert (misses["torque_shortfall_nm"] > 0).any()
    # the power shown is what following the trace would take, not a clipped value
    assert res.summary["max_battery_power_w"] > 20000.0
    assert simulate(make_vehicle(), load("udds")).summary["trace_miss_steps"] == 0


@pytest.mark.parametrize("name", available())
def test_energy_audit_agrees_with_independent_integrals(name):
    """The audit against integrals computed here from the cycle, the parameters and the
    SOC trace, not from the model's power terms."""
    veh = evplan.load_vehicle("nissan_leaf_30kwh")
    cyc = load(name)
    res = simulate(veh, cyc)
    a, ts = res.audit, res.timeseries.iloc[1:]
    body, env, bat = veh.body, veh.environment, veh.battery
    vbar = 0.5 * (cyc.speed_mps[1:] + cyc.speed_mps[:-1])
    dt = np.diff(cyc.time_s)
    moving = vbar > 0
    k_aero = 0.5 * env.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2
    # road side: closed forms on the trace (level road, still air)
    aero_wh = np.sum(k_aero * vbar**3 * dt) / 3600
    rolling_wh = (
        body.rolling_resistance_coefficient
        * body.mass_kg
        * env.gravity_mps2
        * np.sum((vbar * dt)[moving])
        / 3600
    )
    assert a["aero_wh"] == pytest.approx(aero_wh, rel=1e-9)
    assert a["rolling_wh"] == pytest.approx(rolling_wh, rel=1e-9)
    assert abs(a["inertia_wh"]) < 1e-9 * a["traction_wh"]  # rest to rest: ½ m_eff Δ(v²) = 0
    assert a["grade_wh"] == 0.0
    # battery side: chemical energy from the coulomb-counted SOC trace, Voc·dQ per step
    dsoc = -np.diff(res.timeseries["soc"].to_numpy())  # > 0 while discharging
    discharging = ts["battery_current_a"].to_numpy() > 0
    eta = np.where(discharging, bat.discharge_efficiency, 1 / bat.charge_efficiency)
    dq_as = dsoc * 3600 * bat.capacity_ah * eta
    chem_wh = np.sum(ts["ocv_v"].to_numpy() * dq_as) / 3600
    assert a["battery_internal_wh"] == pytest.approx(chem_wh, rel=1e-9)
    # the parts add up to it, each loss is a loss
    assert sum(a[k] for k in AUDIT_PARTS) == pytest.approx(chem_wh, rel=1e-6)
    assert a["battery_internal_wh"] == pytest.approx(
        a["battery_terminal_wh"] + a["battery_loss_wh"], rel=1e-9
    )
    for k in ("friction_brake_wh", "driveline_loss_wh", "motor_loss_wh", "battery_loss_wh"):
        assert a[k] >= -1e-9


def test_audit_closes_with_grade_wind_and_friction_braking():
    veh = make_vehicle(**{"driveline.regen_gain": 0.7})
    u = load("udds")
    d = u.distance_m
    cyc = DriveCycle(
        name="hilly",
        time_s=u.time_s,
        speed_mps=u.speed_mps,
        grade=0.03 * np.sin(d / 800.0),
        wind_speed_mps=np.full(u.n_samples, 3.1),
    )
    res = simulate(veh, cyc)
    assert res.audit["closure_relative_error"] < 1e-6
    assert res.audit["friction_brake_wh"] > 1.0
    # grade work from the trace here: m g sin(atan(mean grade)) over the moving intervals
    g_int = 0.5 * (cyc.grade[1:] + cyc.grade[:-1])
    vbar, dt = cyc.interval_speed_mps, np.diff(cyc.time_s)
    sin_t = g_int / np.sqrt(1 + g_int**2)
    grade_wh = np.sum(
        (veh.body.mass_kg * veh.environment.gravity_mps2 * sin_t * vbar * dt)[vbar > 0]
    )
    assert res.audit["grade_wh"] == pytest.approx(grade_wh / 3600, rel=1e-9)
    assert abs(res.audit["grade_wh"]) > 1.0


def test_mapped_evaluation_equals_a_python_loop(vehicle):
    cyc = load("nedc")
    res = simulate(vehicle, cyc)
    fns = model_functions(vehicle)
    p = vehicle.parameter_vector()
    soc = vehicle.battery.initial_soc
    v, a, dt = cyc.interval_speed_mps, cyc.acceleration_mps2[1:], cyc.dt_s
    socs, currents, powers = [], [], []
    for k in range(cyc.n_samples - 1):
        out = fns.power_flow(v[k], a[k], 0.0, 0.0, p)
        pb = float(out[POWER_FLOW_OUTPUTS.index("battery_power_w")])
        step = fns.battery_step(soc, pb, dt[k], p)
        soc = float(step[0])
        socs.append(soc)
        currents.append(float(step[1]))
        powers.append(pb)
    ts = res.timeseries.iloc[1:]
    np.testing.assert_allclose(ts["battery_power_w"], powers, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(ts["battery_current_a"], currents, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ts["soc"], socs, rtol=1e-13)


def test_batch_equals_individual_simulations(vehicle):
    masses = [1011.0, 1777.0, 2466.0]
    cyc = load("udds")
    batch = simulate_batch(vehicle, cyc, {"body.mass_kg": masses})
    for i, m in enumerate(masses):
        single = simulate(vehicle.replace(**{"body.mass_kg": m}), cyc).summary
        for k in ("final_soc", "battery_energy_wh", "max_battery_current_a", "min_battery_power_w"):
            assert batch[k].iloc[i] == pytest.approx(single[k], rel=1e-12), k
    assert batch["soc_drop"].is_monotonic_increasing


def test_public_contract(vehicle):
    """The summary's figures are the time series': each recomputed from the columns."""
    res = evplan.simulate(vehicle, evplan.load_cycle("udds"))
    ts, s = res.timeseries, res.summary
    dt = ts["time_s"].diff().to_numpy()[1:]
    run = ts.iloc[1:]  # row k >= 1 holds interval k
    assert s["final_soc"] == ts["soc"].iloc[-1]
    assert s["soc_drop"] == pytest.approx(s["initial_soc"] - ts["soc"].iloc[-1], abs=1e-15)
    assert s["distance_m"] == pytest.approx(ts["distance_m"].iloc[-1], rel=1e-12)
    assert s["duration_s"] == pytest.approx(ts["time_s"].iloc[-1] - ts["time_s"].iloc[0])
    energy = float(run["battery_power_w"].to_numpy() @ dt) / 3600
    assert s["battery_energy_wh"] == pytest.approx(energy, rel=1e-12)
    assert s["energy_wh_per_km"] == pytest.approx(energy / (s["distance_m"] / 1000), rel=1e-12)
    for k, col, f in (
        ("max_battery_power_w", "battery_power_w", max),
        ("min_battery_power_w", "battery_power_w", min),
        ("max_battery_current_a", "battery_current_a", max),
        ("min_battery_current_a", "battery_current_a", min),
    ):
        assert s[k] == f(run[col]), k
    assert 0 < s["final_soc"] < s["initial_soc"] <= 1
    assert res.audit["battery_terminal_wh"] == pytest.approx(energy, rel=1e-12)


def _ramp_cycle(speed, seconds, grade=0.0, wind=0.0, dt=1.0):
    """Accelerate from rest over 5 s, cruise, brake to rest over 5 s."""
    t = np.arange(0.0, seconds + dt / 2, dt)
    v = np.full(t.size, speed)
    ramp = np.minimum(1.0, np.minimum(t, t[-1] - t) / 5.0)
    return DriveCycle(
        name="ramp",
        time_s=t,
        speed_mps=v * ramp,
        grade=np.full(t.size, grade),
        wind_speed_mps=np.full(t.size, wind),
    )


def _variant_value(veh, name):
    base = veh.get(name) if "." in name else None
    special = {
        "battery.initial_soc": 0.8,
        "battery.min_soc": 0.05,
        "battery.max_soc": 0.95,
        "driveline.regen_gain": 0.7,
        "driveline.transmission_efficiency": 0.91,
        "battery.charge_efficiency": 0.95,
        "battery.discharge_efficiency": 0.96,
        "environment.gravity_mps2": 9.75,
        "environment.air_density_kgpm3": 1.05,
        "motor.loss_scale": 1.4,
        "motor.max_speed_rpm": 6000.0,  # below US06's demand: speed misses differ
        "battery.max_discharge_power_w": 40000.0,  # binding on US06: power misses differ
        "battery.max_charge_power_w": 15000.0,
    }
    return special.get(name, base * 1.37 if base else 0.5)


def test_downhill_from_full_never_charges_past_max_soc():
    """Was: SOC 1.067 after 8 km at -8 % from a full pack."""
    veh = make_vehicle(**{"battery.initial_soc": 0.99, "battery.max_soc": 0.995})
    res = evplan.simulate(veh, _ramp_cycle(10.0, 800, grade=-0.08))
    soc = res.timeseries["soc"]
    assert soc.max() <= 0.995 + 1e-15
    assert soc.iloc[-1] == pytest.approx(0.995, abs=1e-9)  # it fills up, then stays full
    s = res.summary
    assert s["time_at_max_soc_s"] > 500
    assert s["soc_limit_friction_wh"] > 100
    assert s["soc_limit_friction_wh"] <= res.audit["friction_brake_wh"] + 1e-9
    assert res.audit["closure_relative_error"] < 1e-9
    assert any("battery full" in w for w in s["warnings"])
    # at the limit the battery takes nothing net: regeneration covers only auxiliaries/losses
    ts = res.timeseries
    full_before = ts["soc"].shift(1) >= 0.995 - 1e-12
    assert (ts.loc[full_before, "battery_current_a"] > -1e-6).all()
    assert full_before.sum() > 500


def test_tail_wind_from_full_is_bounded_too():
    veh = make_vehicle(**{"battery.initial_soc": 1.0})
    # a strong tail wind pushes the vehicle: the motor brakes to hold the speed
    res = evplan.simulate(veh, _ramp_cycle(5.0, 600, wind=-40.0))
    assert res.timeseries["soc"].max() <= 1.0
    assert res.summary["time_at_max_soc_s"] > 0


def test_soc_limit_does_not_touch_a_run_that_never_reaches_it(vehicle):
    base = evplan.simulate(vehicle, evplan.load_cycle("udds"))
    assert base.summary["time_at_max_soc_s"] == 0
    assert base.summary["soc_limit_friction_wh"] == 0


def test_empty_battery_stops_the_run_with_range():
    """Was: SOC -234 % with exit 0 and 'trace misses 0'."""
    veh = make_vehicle(**{"battery.cell_capacity_ah": 0.9, "battery.min_soc": 0.15})
    cyc = evplan.load_cycle("udds")
    res = evplan.simulate(veh, cyc)
    s = res.summary
    assert s["depleted"] and not s["completed"]
    assert res.timeseries["soc"].min() >= 0.15
    assert s["final_soc"] >= 0.15
    t_last = res.timeseries["time_s"].iloc[-1]
    assert t_last <= s["depleted_at_s"] <= t_last + 1.0 + 1e-9
    d_last = res.timeseries["distance_m"].iloc[-1]
    assert d_last <= s["range_m"] <= d_last + 30.0
    assert s["range_m"] < cyc.total_distance_m
    assert s["distance_m"] == pytest.approx(d_last)
    assert res.audit["closure_relative_error"] < 1e-9
    assert any("depleted" in w for w in s["warnings"])


def test_initial_soc_outside_the_limits_is_an_input_error(vehicle):
    with pytest.raises(InputError, match="min_soc"):
        make_vehicle(**{"battery.initial_soc": 0.05, "battery.min_soc": 0.1})
    with pytest.raises(InputError, match="initial_soc"):
        evplan.simulate(vehicle, evplan.load_cycle("udds"), initial_soc=1.2)


def test_charge_power_limit_holds_at_the_battery_terminals():
    """Was: the limit capped the motor shaft, so the battery got ~5 % less than the limit."""
    veh = make_vehicle(**{"battery.max_charge_power_w": 12345.0, "battery.initial_soc": 0.5})
    res = evplan.simulate(veh, evplan.load_cycle("us06"))
    pb = res.timeseries["battery_power_w"]
    assert pb.min() == pytest.approx(-12345.0, rel=1e-9)
    assert (np.isclose(pb, -12345.0, rtol=1e-9)).sum() > 20  # binds on many steps
    # the torque backed off only as far as needed: more charge limit, more regeneration
    looser = evplan.simulate(veh.replace(**{"battery.max_charge_power_w": 12400.0}), res.cycle)
    assert looser.audit["regenerated_wh"] > res.audit["regenerated_wh"]


def test_batch_equals_replace_and_simulate_for_every_variable_name():
    """Was: motor-loss coefficients silently ignored in batches (copper loss x5: no change)."""
    veh = make_vehicle()
    cyc = evplan.load_cycle("us06").resample(1.0)
    names = veh.variable_parameters()
    thermal = {n for n in PARAMETER_NAMES if n.split(".")[0] in THERMAL_SECTIONS}
    assert set(PARAMETER_NAMES) - thermal - {
        "environment.ambient_temp_c",
        "environment.solar_load_w",
    } <= set(names)
    keys = (
        "final_soc",
        "battery_energy_wh",
        "max_battery_current_a",
        "min_battery_power_w",
        "trace_miss_steps",
        "time_at_max_soc_s",
    )
    base = evplan.simulate(veh, cyc).summary
    for name in names:
        value = _variant_value(veh, name)
        batch = evplan.simulate_batch(veh, cyc, {name: [veh.get(name), value]})
        single = evplan.simulate(veh.replace(**{name: value}), cyc).summary
        for k in keys:
            assert batch[k].iloc[1] == pytest.approx(single[k], rel=1e-10, abs=1e-12), (name, k)
            assert batch[k].iloc[0] == pytest.approx(base[k], rel=1e-10, abs=1e-12), (name, k)


@pytest.mark.parametrize(
    ("variants", "match"),
    [
        ({"body.mass_kg": [1200.0, -5.0]}, "variant 1.*outside its physical range"),
        ({"body.mass_kg": [np.nan]}, "variant 0"),
        ({"body.mas_kg": [1200.0]}, "Did you mean 'body.mass_kg'"),
        ({"battery.cell_ocv_v": [3.7]}, "cannot vary"),
        ({"body.mass_kg": [1.0, 2.0], "auxiliaries.power_w": [1.0]}, "differ in length"),
        ({"body.mass_kg": "heavy"}, "must be numbers"),
        ({}, "non-empty"),
    ],
)
def test_batch_rejects_what_a_single_run_rejects(variants, match):
    with pytest.raises(InputError, match=match):
        evplan.simulate_batch(make_vehicle(), constant_cycle(10.0, 20.0), variants)


def test_batch_refuses_coefficients_baked_into_a_table():
    veh = make_vehicle(**{"motor.map_method": "bspline"})
    with pytest.raises(InputError, match="tabulated motor map"):
        evplan.simulate_batch(veh, constant_cycle(10.0, 20.0), {"motor.peak_torque_nm": [300.0]})


def test_batch_has_depletion_and_trace_miss_columns():
    veh = make_vehicle()
    cyc = evplan.load_cycle("udds")
    b = evplan.simulate_batch(veh, cyc, {"battery.cell_capacity_ah": [23.3, 0.6]})
    assert list(b["depleted"]) == [False, True]
    single = evplan.simulate(veh.replace(**{"battery.cell_capacity_ah": 0.6}), cyc).summary
    assert b["range_m"].iloc[1] == pytest.approx(single["range_m"], rel=1e-12)
    assert b["depleted_at_s"].iloc[1] == pytest.approx(single["depleted_at_s"], rel=1e-12)
    assert np.isnan(b["range_m"].iloc[0])
    assert b["final_soc"].iloc[1] == pytest.approx(single["final_soc"], rel=1e-12)


def test_simulate_rejects_arguments_of_the_wrong_type(vehicle):
    with pytest.raises(InputError, match="DriveCycle"):
        evplan.simulate(vehicle, vehicle)
    with pytest.raises(InputError, match="Vehicle"):
        evplan.simulate(42, evplan.load_cycle("udds"))
    # names and paths are loaded, as every entry point does (the README says so)
    by_name = evplan.simulate("nissan_leaf_30kwh", "udds").summary["soc_drop"]
    loaded = evplan.simulate(
        evplan.load_vehicle("nissan_leaf_30kwh"), evplan.load_cycle("udds")
    ).summary["soc_drop"]
    assert by_name == loaded
    with pytest.raises(InputError, match="cycle name or a CSV path"):
        evplan.load_cycle(vehicle)
