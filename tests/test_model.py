"""The symbolic model and the simulator: analytic cases, closure, consistency."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import FLAT_OCV, constant_cycle, make_vehicle

import evplan
from evplan.cycles import DriveCycle, available, load
from evplan.errors import BatteryPowerError
from evplan.model import model_functions, simulate, simulate_batch
from evplan.model.equations import BATTERY_OUTPUTS, POWER_FLOW_OUTPUTS
from evplan.model.simulate import AUDIT_PARTS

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


# ------------------------------------------------------------ road and driveline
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
    # the 2-D B-spline lookup reproduces the tabulated physics loss model closely
    expected_loss = physics_loss(vehicle, f["motor_torque_nm"], f["motor_speed_radps"])
    assert f["motor_loss_w"] == pytest.approx(expected_loss, rel=2e-3)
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


# ----------------------------------------------------------------- battery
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


# --------------------------------------------------------------- simulation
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
    res = evplan.simulate(vehicle, evplan.load_cycle("udds"))
    for c in ("time_s", "speed_mps", "battery_power_w", "battery_current_a", "soc"):
        assert c in res.timeseries
    for k in (
        "final_soc",
        "soc_drop",
        "distance_m",
        "duration_s",
        "battery_energy_wh",
        "energy_wh_per_km",
        "max_battery_power_w",
        "min_battery_power_w",
        "max_battery_current_a",
        "min_battery_current_a",
    ):
        assert k in res.summary
    assert 0 < res.summary["final_soc"] < 1
    assert res.timeseries["soc"].between(0, 1).all()
    assert isinstance(res.audit, dict)
