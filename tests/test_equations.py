"""The catalogue's equations (evplan.model.equations): analytic cases of the road load, driveline,
motor and battery Functions, derivatives, no NaN at the edges."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from conftest import make_vehicle

from evplan.cycles import load
from evplan.model import model_functions, simulate
from evplan.model.equations import (
    BATTERY_OUTPUTS,
    POWER_FLOW_OUTPUTS,
)
from evplan.model.params import (
    PARAMETER_NAMES,
    RUN_PARAMETERS,
    BatteryThermal,
    Cabin,
    Hvac,
)

G = 9.8066


RHO = 1.187


def flow(vehicle, v, a=0.0, grade=0.0, wind=0.0) -> dict:
    fns = model_functions(vehicle)
    out = fns.power_flow(v, a, grade, wind, vehicle.parameter_vector())
    return {n: float(x) for n, x in zip(POWER_FLOW_OUTPUTS, out, strict=True)}


def battery(vehicle, soc, p_w) -> dict:
    fns = model_functions(vehicle)
    out = fns.battery(soc, p_w, vehicle.parameter_vector())
    return {n: float(x) for n, x in zip(BATTERY_OUTPUTS, out, strict=True)}


def physics_loss(vehicle, torque, omega):
    m = vehicle.motor
    return (
        m.copper_loss_coefficient_w_per_nm2 * torque**2
        + m.iron_loss_coefficient_w_per_radps * omega
        + m.windage_loss_coefficient_w_per_radps3 * omega**3
    )


def test_constant_speed_flat_road_matches_closed_form(vehicle):
    v = 23.7
    f = flow(vehicle, v)
    b = vehicle.body
    force = (
        b.rolling_resistance_coefficient * b.mass_kg * G
        + 0.5 * RHO * b.drag_coefficient * b.frontal_area_m2 * v**2
    )
    assert f["tractive_force_n"] == pytest.approx(force, rel=1e-12)
    assert f["wheel_power_w"] == pytest.approx(force * v, rel=1e-12)
    ratio = 7.31 * 1.13
    assert f["motor_speed_radps"] == pytest.approx(v / 0.3123 * ratio, rel=1e-12)
    assert f["motor_torque_nm"] == pytest.approx(force * 0.3123 / (ratio * 0.953), rel=1e-12)
    assert f["motor_mechanical_power_w"] == pytest.approx(force * v / 0.953, rel=1e-12)
    # the analytic loss model, exactly: s (k_c T² + k_i ω + k_w ω³)
    expected_loss = vehicle.motor.loss_scale * physics_loss(
        vehicle, f["motor_torque_nm"], f["motor_speed_radps"]
    )
    assert vehicle.motor.map_method == "analytic"
    assert f["motor_loss_w"] == pytest.approx(expected_loss, rel=1e-12)
    assert f["battery_power_w"] == pytest.approx(
        f["motor_mechanical_power_w"] + f["motor_loss_w"] + 333.0, rel=1e-12
    )


def test_pure_grade_force():
    veh = make_vehicle(
        **{"body.drag_coefficient": 1e-12, "body.rolling_resistance_coefficient": 0.0}
    )
    grade = 0.083
    f = flow(veh, 4.0, grade=grade)
    assert f["grade_force_n"] == pytest.approx(1234.5 * G * np.sin(np.arctan(grade)), rel=1e-12)
    assert f["tractive_force_n"] == pytest.approx(f["grade_force_n"], rel=1e-6)
    veh2 = make_vehicle()
    f2 = flow(veh2, 4.0, grade=grade)
    assert f2["rolling_force_n"] == pytest.approx(
        0.0097 * 1234.5 * G * np.cos(np.arctan(grade)), rel=1e-12
    )


def test_wind_adds_to_airspeed(vehicle):
    k = 0.5 * RHO * 0.291 * 2.17
    assert flow(vehicle, 10.0, wind=5.0)["aero_force_n"] == pytest.approx(k * 15**2, rel=1e-12)
    assert flow(vehicle, 10.0, wind=-14.0)["aero_force_n"] == pytest.approx(-k * 4**2, rel=1e-12)


def test_effective_mass_includes_rotating_inertia(vehicle):
    a = 1.3
    f = flow(vehicle, 10.0, a=a)
    ratio = 7.31 * 1.13
    m_eff = 1234.5 + 2.9 / 0.3123**2 + 0.047 * ratio**2 / 0.3123**2
    assert f["inertia_force_n"] == pytest.approx(m_eff * a, rel=1e-12)


def test_driveline_losses_point_the_right_way(vehicle):
    trac = flow(vehicle, 15.0, a=0.8)
    assert trac["motor_mechanical_power_w"] == pytest.approx(trac["wheel_power_w"] / 0.953)
    assert trac["driveline_loss_w"] > 0
    brake = flow(vehicle, 15.0, a=-0.8)
    assert brake["wheel_power_w"] < 0
    assert brake["motor_mechanical_power_w"] == pytest.approx(0.953 * brake["wheel_power_w"])
    assert brake["driveline_loss_w"] > 0
    assert brake["friction_brake_power_w"] == pytest.approx(0, abs=1e-6)  # round-off only


def test_regen_gain_splits_braking_with_friction():
    veh = make_vehicle(**{"driveline.regen_gain": 0.4})
    f = flow(veh, 12.0, a=-0.7)
    assert f["friction_brake_power_w"] == pytest.approx(-0.6 * f["wheel_power_w"], rel=1e-12)
    assert f["motor_mechanical_power_w"] == pytest.approx(
        0.4 * 0.953 * f["wheel_power_w"], rel=1e-12
    )


def test_regen_beyond_motor_torque_goes_to_friction(vehicle):
    f = flow(vehicle, 5.0, a=-9.0)  # hard braking at low speed: torque-limited regen
    assert f["motor_torque_nm"] == pytest.approx(-f["motor_torque_limit_nm"])
    assert f["friction_brake_power_w"] > 0
    assert f["torque_shortfall_nm"] == 0  # braking is never a trace miss


def test_motor_torque_limit_is_min_of_torque_and_power(vehicle):
    low = flow(vehicle, 3.0)
    assert low["motor_torque_limit_nm"] == pytest.approx(271.0)
    high = flow(vehicle, 35.0)
    assert high["motor_torque_limit_nm"] == pytest.approx(83000.0 / high["motor_speed_radps"])


def test_standstill_draws_only_auxiliaries(vehicle):
    f = flow(vehicle, 0.0, grade=0.1)
    assert f["battery_power_w"] == pytest.approx(333.0)
    assert f["motor_loss_w"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("p_w", [-60e3, -5e3, 0.0, 1e3, 42e3, 150e3])
@pytest.mark.parametrize("soc", [0.0, 0.37, 1.0])
def test_current_satisfies_the_power_equation(vehicle, p_w, soc):
    b = battery(vehicle, soc, p_w)
    r = 97 / 3 * 0.00213
    i = b["battery_current_a"]
    assert b["ocv_v"] * i == pytest.approx(i**2 * r + p_w, abs=1e-6 * max(abs(p_w), 1.0))
    assert b["terminal_voltage_v"] == pytest.approx(b["ocv_v"] - i * r, rel=1e-12)
    assert b["battery_loss_w"] == pytest.approx(i**2 * r, rel=1e-12)
    ocv_expected = 97 * np.interp(soc, [0, 0.5, 1], [3.41, 3.72, 4.11])
    assert b["ocv_v"] == pytest.approx(ocv_expected, rel=1e-12)


def test_casadi_jacobians_match_finite_differences(vehicle):
    fns = model_functions(vehicle)
    v, a, p = ca.SX.sym("v"), ca.SX.sym("a"), ca.SX.sym("p", len(vehicle.parameter_vector()))
    pb = fns.power_flow(v, a, 0.0, 0.0, p)[POWER_FLOW_OUTPUTS.index("battery_power_w")]
    soc = ca.SX.sym("soc")
    cur = fns.battery(soc, pb, p)[0]
    x = ca.vertcat(v, a, soc, p)
    jac = ca.Function("j", [x], [ca.jacobian(cur, x), cur])
    p0 = vehicle.parameter_vector()
    for v0, a0, s0 in [(12.3, 0.41, 0.77), (27.1, -0.23, 0.41), (5.5, 1.1, 0.93)]:
        x0 = np.concatenate([[v0, a0, s0], p0])
        J = np.asarray(jac(x0)[0]).ravel()
        for i in range(x0.size):
            h = 1e-6 * max(abs(x0[i]), 1e-3)
            xp, xm = x0.copy(), x0.copy()
            xp[i] += h
            xm[i] -= h
            fd = (float(jac(xp)[1]) - float(jac(xm)[1])) / (2 * h)
            assert J[i] == pytest.approx(fd, rel=2e-4, abs=1e-7), f"d current / d x[{i}]"


def test_no_nan_or_inf_at_standstill_and_soc_bounds(vehicle):
    for v, a in [(0.0, 0.0), (0.0, 1.0), (1e-9, 0.0), (1e-9, -3.0)]:
        assert all(np.isfinite(list(flow(vehicle, v, a).values())))
    for soc in [-0.01, 0.0, 1.0, 1.01]:
        for p_w in [-50e3, 0.0, 50e3]:
            assert all(np.isfinite(list(battery(vehicle, soc, p_w).values())))
    res = simulate(vehicle, load("udds"), initial_soc=1.0)
    assert np.isfinite(res.timeseries.drop(columns=["trace_miss", "at_max_soc"]).to_numpy()).all()


def test_charge_limited_torque_is_the_root_of_the_power_balance(vehicle):
    """Where the battery accepts less than regeneration would give, the regenerative torque
    is backed off exactly to the acceptance (the closed-form root of the power balance);
    where it accepts more, nothing changes. Both kinds of case are checked."""
    fns = model_functions(vehicle)
    p = vehicle.parameter_vector()
    kinds = set()
    for w, acc in [(80.0, 20e3), (400.0, 61e3), (900.0, 5e3), (600.0, 300e3), (250.0, 1e3)]:
        v = w * 0.3123 / (7.31 * 1.13)
        free, out = (
            dict(
                zip(
                    POWER_FLOW_OUTPUTS,
                    map(float, fns.power_flow_limited(v, -8, 0, 0, a, p)),
                    strict=True,
                )
            )
            for a in (1e9, acc)
        )
        if free["battery_power_w"] < -acc:  # regeneration beyond the acceptance: backed off
            kinds.add("limited")
            assert out["battery_power_w"] == pytest.approx(-acc, rel=1e-9)
            assert out["motor_torque_nm"] > free["motor_torque_nm"]  # less braking torque
        else:  # within the acceptance: the same as without a limit
            kinds.add("free")
            assert out["battery_power_w"] == pytest.approx(free["battery_power_w"], rel=1e-12)
    assert kinds == {"limited", "free"}


@pytest.mark.parametrize("thermal", [False, True])
def test_every_parameter_vector_entry_is_read_by_the_step(thermal):
    """Every entry the vehicle can vary is read, and nothing else (without a thermal
    model neither the thermal tables nor the ambient temperature)."""
    veh = make_vehicle()
    if thermal:
        veh = dataclasses.replace(veh, cabin=Cabin(), hvac=Hvac(), battery_thermal=BatteryThermal())
    fns = model_functions(veh)
    p = ca.SX.sym("p", len(PARAMETER_NAMES))
    x = ca.SX.sym("x", fns.n_states) if fns.n_states > 1 else ca.SX.sym("soc")
    v, a = ca.SX.sym("v"), ca.SX.sym("a")
    out = ca.vertcat(*fns.step(x, v, a, ca.SX.sym("g"), ca.SX.sym("w"), ca.SX.sym("dt"), p))
    used = np.asarray(ca.DM(ca.jacobian(out, p).sparsity(), 1)).any(axis=0)
    read = {n for n, u in zip(PARAMETER_NAMES, used, strict=True) if u}
    assert read == set(veh.variable_parameters()) - set(RUN_PARAMETERS)
