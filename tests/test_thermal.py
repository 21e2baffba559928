"""The thermal model (cabin and pack temperatures, HVAC): balances, closed forms, limits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import make_vehicle

import evplan
from evplan.cycles import DriveCycle
from evplan.errors import InputError
from evplan.model.equations import CABIN_MOVING_MPS, cabin_conductance
from evplan.model.params import BatteryThermal, Cabin, Hvac, vehicle_from_toml, vehicle_to_toml

BOLT = "fastsim_chevrolet_bolt_ev_2020_thermal"


def thermal(vehicle, **tables):
    """``vehicle`` with the default thermal tables, fields changed per table."""
    parts = {"cabin": Cabin(), "hvac": Hvac(), "battery_thermal": BatteryThermal()}
    for sec, changes in tables.items():
        parts[sec] = dataclasses.replace(parts[sec], **changes)
    return dataclasses.replace(vehicle, **parts)


def parked(duration_s: float, dt_s: float = 1.0) -> DriveCycle:
    t = np.arange(0.0, duration_s + dt_s / 2, dt_s)
    return DriveCycle(name="parked", time_s=t, speed_mps=np.zeros_like(t))


def test_a_thermal_model_that_never_acts_leaves_every_result_unchanged():
    """At the set point with no cabin-pack conduction and a constant resistance the HVAC
    stays off and the battery sees what it sees without a thermal model."""
    base = make_vehicle()
    hot = thermal(base, battery_thermal={"conductance_to_cabin_w_per_k": 0.0})
    cyc = evplan.load_cycle("udds")
    a, b = evplan.simulate(base, cyc), evplan.simulate(hot, cyc, ambient_temp_c=22.0)
    assert b.summary["hvac_energy_wh"] == 0.0
    for key in ("soc_drop", "battery_energy_wh", "max_battery_current_a"):
        assert b.summary[key] == pytest.approx(a.summary[key], rel=1e-12), key
    assert set(a.timeseries.columns) < set(b.timeseries.columns)
    assert "cabin_temp_c" not in a.timeseries.columns


@pytest.mark.parametrize("ambient", [-20.0, -6.7, 35.0])
def test_heat_balances_close_and_the_audit_holds(ambient):
    v = evplan.load_vehicle(BOLT)
    r = evplan.simulate(v, evplan.load_cycle("udds"), ambient_temp_c=ambient)
    s = r.summary
    assert s["cabin_heat_closure"] < 1e-9 and s["pack_heat_closure"] < 1e-9
    assert r.audit["closure_relative_error"] < 1e-9
    ts = r.timeseries
    hvac_wh = float((ts["hvac_power_w"].iloc[1:] * np.diff(ts["time_s"])).sum()) / 3600
    assert hvac_wh == pytest.approx(s["hvac_energy_wh"], rel=1e-12)
    assert r.audit["hvac_wh"] == pytest.approx(s["hvac_energy_wh"], rel=1e-12)
    assert ts["cabin_temp_c"].iloc[0] == ambient == ts["pack_temp_c"].iloc[0]


def test_a_parked_cabin_cools_as_the_discrete_closed_form():
    """HVAC off, no pack coupling: T_k − T_a = (T_0 − T_a)(1 − U·A·dt/C)^k, U the
    stopped coefficient in series with the shell."""
    v = thermal(
        make_vehicle(),
        hvac={"max_electrical_power_w": 0.0, "pack_max_electrical_power_w": 0.0},
        battery_thermal={"conductance_to_cabin_w_per_k": 0.0},
    )
    c = v.cabin
    r = evplan.simulate(v, parked(1800.0), ambient_temp_c=-10.0, cabin_start_c=22.0)
    ts = r.timeseries
    ua = c.length_m * c.width_m / (1 / c.stopped_htc_w_per_m2k + 1 / c.shell_htc_w_per_m2k)
    k = np.arange(len(ts))
    expected = -10.0 + 32.0 * (1 - ua * 1.0 / c.heat_capacity_j_per_k) ** k
    np.testing.assert_allclose(ts["cabin_temp_c"], expected, rtol=0, atol=1e-9)
    assert r.summary["hvac_energy_wh"] == 0.0


def test_the_outside_coefficient_is_flat_plate_convection_in_series_with_the_shell():
    """Moving: h = 1/(1/h_out + 1/h_shell), h_out = Nu k/L from the turbulent plate law."""
    v = make_vehicle()
    veh = thermal(v)
    from evplan.model.equations import Params

    P = Params(veh.parameter_vector())
    c = veh.cabin
    speed, t_cab, t_amb = 20.0, 20.0, 0.0
    tf = 10.0
    k_air, mu = 0.02436 + 7.6e-5 * tf, 1.7216e-5 + 5.0e-8 * tf
    rho = 101325.0 / (287.05 * (tf + 273.15))
    re = rho * speed * c.length_m / mu
    nu = (0.037 * re**0.8 - 871) * 0.709
    h = 1 / (1 / (nu * k_air / c.length_m) + 1 / c.shell_htc_w_per_m2k)
    ua = float(cabin_conductance(speed, t_cab, t_amb, P))
    assert ua == pytest.approx(c.length_m * c.width_m * h, rel=1e-5)
    stop = float(cabin_conductance(0.5 * CABIN_MOVING_MPS, t_cab, t_amb, P))
    h_stop = 1 / (1 / c.stopped_htc_w_per_m2k + 1 / c.shell_htc_w_per_m2k)
    assert stop == pytest.approx(c.length_m * c.width_m * h_stop, rel=1e-12)


def test_cold_costs_heat_and_a_heat_pump_costs_less_than_a_resistance_heater():
    base = evplan.load_vehicle(BOLT)
    cyc = evplan.load_cycle("udds")
    warm = evplan.simulate(base, cyc, ambient_temp_c=22.0).summary
    cold = evplan.simulate(base, cyc, ambient_temp_c=-6.7).summary
    pump = dataclasses.replace(base, hvac=dataclasses.replace(base.hvac, heat_source="heat_pump"))
    cold_hp = evplan.simulate(pump, cyc, ambient_temp_c=-6.7)
    assert cold["soc_drop"] > 2 * warm["soc_drop"]
    assert 0 < cold_hp.summary["hvac_energy_wh"] < cold["hvac_energy_wh"]
    # the imported heating COP is FASTSim's: frac x T_cab[K] / max(T_cab - T_amb, 5 K), at
    # least 1 (a resistive element below)
    assert pump.hvac.cop_lift == "cabin"
    ts = cold_hp.timeseries.iloc[1:]
    t_prev = cold_hp.timeseries["cabin_temp_c"].to_numpy()[:-1]
    h = pump.hvac
    expected = np.minimum(
        h.cop_fraction_of_ideal * (t_prev + 273.15) / np.maximum(t_prev + 6.7, h.min_lift_k),
        h.max_cop,
    )
    np.testing.assert_allclose(ts["hvac_heating_cop"], np.maximum(expected, 1.0), rtol=1e-9)


def test_the_supply_air_lift_keeps_a_soaked_heat_pump_honest_and_preconditioning_useful():
    """With the lift from the delivered air (at least the set point; the default of a
    vehicle file) a soaked cabin does not heat at a COP of 8, the COP is at least 1, and
    preconditioning never costs the trip SOC (with the cabin's lift, FASTSim's form, it
    can: the cold cabin's COP flatters the unconditioned start)."""
    base = evplan.load_vehicle(BOLT)
    hp = dataclasses.replace(
        base, hvac=dataclasses.replace(base.hvac, heat_source="heat_pump", cop_lift="supply")
    )
    cyc = evplan.load_cycle("udds")
    for t_amb in (-20.0, -10.0, 0.0):
        cold = evplan.simulate(hp, cyc, ambient_temp_c=t_amb)
        cop = cold.timeseries["hvac_heating_cop"].iloc[1:]
        h = hp.hvac
        lift = max(h.set_point_c - t_amb, h.min_lift_k)
        first = max(min(h.cop_fraction_of_ideal * (h.set_point_c + 273.15) / lift, h.max_cop), 1)
        assert cop.iloc[0] == pytest.approx(first, rel=1e-3) and cop.min() >= 1.0 - 1e-9
        warm = evplan.simulate(
            hp, cyc, ambient_temp_c=t_amb, precondition_min=10, precondition_kw=3
        )
        assert warm.summary["soc_drop"] < cold.summary["soc_drop"]


def test_the_hvac_keeps_its_limits_and_holds_the_cabin_near_its_set_point():
    v = evplan.load_vehicle(BOLT)
    r = evplan.simulate(v, evplan.load_cycle("udds").repeat(2), ambient_temp_c=-20.0)
    ts = r.timeseries
    h = v.hvac
    cab_el = ts["hvac_power_w"] - ts["pack_hvac_heat_w"].clip(lower=0)  # resistance pack heat
    assert cab_el.max() <= h.max_electrical_power_w + 1e-6
    assert ts["cabin_hvac_heat_w"].max() <= h.max_thermal_power_w + 1e-6
    late = ts[ts["time_s"] > 1800]
    assert abs(late["cabin_temp_c"].mean() - (h.set_point_c - h.deadband_k)) < 0.5
    # the pack is heated to its lower conditioning temperature and held near it
    assert late["pack_temp_c"].min() > h.pack_heat_below_c - 1.5


def test_temperatures_for_a_vehicle_without_a_thermal_model_are_refused():
    with pytest.raises(InputError, match="no thermal model"):
        evplan.simulate(make_vehicle(), evplan.load_cycle("udds"), ambient_temp_c=-5.0)
    with pytest.raises(InputError, match="no thermal model"):
        make_vehicle().replace(**{"cabin.heat_capacity_j_per_k": 1e5})
    with pytest.raises(InputError, match=r"outside \[-50, 60\]"):
        evplan.simulate(evplan.load_vehicle(BOLT), evplan.load_cycle("udds"), ambient_temp_c=99)


def test_thermal_tables_come_as_three_with_located_errors():
    text = vehicle_to_toml(evplan.load_vehicle(BOLT))
    assert vehicle_from_toml(text) == evplan.load_vehicle(BOLT)
    without_hvac = text.replace("[hvac]", "[hvac_removed]")
    with pytest.raises(InputError, match="table"):
        vehicle_from_toml(without_hvac)
    head, rest = text.split("[battery_thermal]")
    cut = head + "[charging]" + rest.split("[charging]")[1]
    with pytest.raises(InputError, match=r"\[battery_thermal\] missing"):
        vehicle_from_toml(cut)
    bad = text.replace("resistance_temp_c = [0.0, 23.0", "resistance_temp_c = [30.0, 23.0")
    with pytest.raises(InputError, match="increase strictly"):
        vehicle_from_toml(bad)


def test_the_sun_heats_the_cabin_the_balance_counts_it_and_the_thermostat_cools_it():
    v = evplan.load_vehicle(BOLT)
    cyc = evplan.load_cycle("udds")
    shade = evplan.simulate(v, cyc, ambient_temp_c=30.0).summary
    sun = evplan.simulate(
        v.replace(**{"environment.solar_load_w": 800.0}), cyc, ambient_temp_c=30.0
    )
    s = sun.summary
    assert s["cabin_heat_closure"] < 1e-9
    assert sun.timeseries["cabin_solar_heat_w"].iloc[1:].eq(800.0).all()
    assert s["hvac_energy_wh"] > shade["hvac_energy_wh"]  # more to cool
    late = sun.timeseries[sun.timeseries["time_s"] > 600]
    assert abs(late["cabin_temp_c"].mean() - (v.hvac.set_point_c + v.hvac.deadband_k)) < 0.5
    with pytest.raises(InputError, match="no thermal model"):
        evplan.simulate_batch(make_vehicle(), cyc, {"environment.solar_load_w": [0.0, 500.0]})


def test_an_hvac_schedule_beyond_the_hvacs_limit_is_refused_by_interval():
    """50 kW of cabin heat into a 15-kW HVAC ran to a 465 °C cabin without a word."""
    veh = evplan.load_vehicle(BOLT)
    cyc = evplan.load_cycle("udds")
    n = cyc.time_s.size - 1
    q = np.full(n, 2000.0)
    q[100] = 50e3
    with pytest.raises(InputError, match=r"interval 100: 50000 W is beyond the HVAC's"):
        evplan.simulate(veh, cyc, hvac_cabin_heat_w=q)
    q[100] = np.nan
    with pytest.raises(InputError, match="interval 100: nan is not a finite heat"):
        evplan.simulate(veh, cyc, hvac_cabin_heat_w=q)
    q[100] = 2000.0
    assert evplan.simulate(veh, cyc, hvac_cabin_heat_w=q).summary["soc_drop"] > 0
