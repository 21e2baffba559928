"""Measured motor-loss maps (CSV in the vehicle file): read, validated, used by the
simulator and the optimiser."""

from __future__ import annotations

import numpy as np
import pytest

import evplan
from evplan.errors import InputError
from evplan.model.params import vehicle_to_toml
from evplan.units import rpm_to_radps

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")


def _analytic_loss(m, t, w):
    return (
        m.copper_loss_coefficient_w_per_nm2 * t**2
        + m.iron_loss_coefficient_w_per_radps * w
        + m.windage_loss_coefficient_w_per_radps3 * w**3
    )


def _write_map(folder, *, torques=12, speeds=15, rpm=True, scale=1.0, drop_row=False):
    m = LEAF.motor
    tq = np.linspace(0, 1.05 * m.peak_torque_nm, torques)
    w = np.linspace(0, 1.05 * rpm_to_radps(m.max_speed_rpm), speeds)
    lines = ["torque_nm,speed_rpm,loss_w" if rpm else "torque_nm,speed_radps,loss_w"]
    for t in tq[::-1]:  # any order
        for s in w:
            speed = s * 60 / (2 * np.pi) if rpm else s
            lines.append(
                f"{float(t)!r},{float(speed)!r},{float(scale * _analytic_loss(m, t, s))!r}"
            )
    if drop_row:
        lines.pop(7)
    path = folder / "em57_loss.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _vehicle_file(folder, extra_motor: str) -> str:
    text = vehicle_to_toml(LEAF)
    text = text.replace("[motor]\n", f"[motor]\n{extra_motor}\n", 1)
    text = text.replace('map_method = "analytic"', 'map_method = "bspline"')
    path = folder / "leaf_measured.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_a_measured_map_of_the_loss_model_reproduces_the_analytic_vehicle(tmp_path):
    _write_map(tmp_path)
    veh = evplan.load_vehicle(_vehicle_file(tmp_path, 'loss_map_file = "em57_loss.csv"'))
    assert veh.motor.measured_map and veh.motor.map_method == "bspline"
    assert "motor.copper_loss_coefficient_w_per_nm2" not in veh.variable_parameters()
    cyc = evplan.load_cycle("udds")
    a, b = evplan.simulate(LEAF, cyc), evplan.simulate(veh, cyc)
    # the cubic B-spline reproduces the degree-3 loss model it was sampled from
    np.testing.assert_allclose(
        b.timeseries["motor_loss_w"], a.timeseries["motor_loss_w"], rtol=1e-7, atol=1e-6
    )
    assert b.summary["soc_drop"] == pytest.approx(a.summary["soc_drop"], rel=1e-9)
    # the table, not the coefficients, drives the result: a 1.5x map costs more
    _write_map(tmp_path, scale=1.5)
    worse = evplan.load_vehicle(_vehicle_file(tmp_path, 'loss_map_file = "em57_loss.csv"'))
    assert evplan.simulate(worse, cyc).audit["motor_loss_wh"] == pytest.approx(
        1.5 * a.audit["motor_loss_wh"], rel=1e-6
    )


def test_the_map_round_trips_through_toml(tmp_path):
    _write_map(tmp_path, rpm=False)
    veh = evplan.load_vehicle(_vehicle_file(tmp_path, 'loss_map_file = "em57_loss.csv"'))
    again = evplan.model.params.vehicle_from_toml(vehicle_to_toml(veh))
    assert again.motor.loss_map_w == veh.motor.loss_map_w
    assert again.structure_key() == veh.structure_key() != LEAF.structure_key()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"drop_row": True}, "not a full grid"),
        ({"torques": 3}, "at least 4 torques"),
    ],
)
def test_bad_maps_are_refused_with_the_reason(tmp_path, kwargs, message):
    _write_map(tmp_path, **kwargs)
    with pytest.raises(InputError, match=message):
        evplan.load_vehicle(_vehicle_file(tmp_path, 'loss_map_file = "em57_loss.csv"'))


def test_map_errors_name_the_file_and_line(tmp_path):
    p = tmp_path / "em57_loss.csv"
    p.write_text("torque_nm,speed_rpm,loss_w\n0,0,0\n0,100,abc\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"em57_loss.csv.*line 3"):
        evplan.load_vehicle(_vehicle_file(tmp_path, 'loss_map_file = "em57_loss.csv"'))
    p.write_text("torque,rpm,loss\n", encoding="utf-8")
    with pytest.raises(InputError, match="unknown column 'torque'"):
        evplan.load_vehicle(_vehicle_file(tmp_path, 'loss_map_file = "em57_loss.csv"'))
    with pytest.raises(InputError, match="no such file"):
        evplan.load_vehicle(_vehicle_file(tmp_path, 'loss_map_file = "nope.csv"'))


def test_a_map_that_does_not_reach_the_limits_is_refused(tmp_path):
    m = LEAF.motor
    lines = ["torque_nm,speed_radps,loss_w"]
    for t in np.linspace(0, 0.8 * m.peak_torque_nm, 5):
        for s in np.linspace(0, 1.1 * rpm_to_radps(m.max_speed_rpm), 5):
            lines.append(f"{t},{s},{_analytic_loss(m, t, s)}")
    (tmp_path / "em57_loss.csv").write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(InputError, match="must reach the peak torque"):
        evplan.load_vehicle(_vehicle_file(tmp_path, 'loss_map_file = "em57_loss.csv"'))


def test_analytic_method_with_a_map_is_refused(tmp_path):
    _write_map(tmp_path)
    text = vehicle_to_toml(LEAF).replace("[motor]\n", '[motor]\nloss_map_file = "em57_loss.csv"\n')
    path = tmp_path / "v.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match='needs map_method = "bspline"'):
        evplan.load_vehicle(str(path))


@pytest.mark.slow
def test_the_optimiser_uses_a_measured_map(tmp_path):
    from evplan.ocp import optimize

    _write_map(tmp_path)
    veh = evplan.load_vehicle(_vehicle_file(tmp_path, 'loss_map_file = "em57_loss.csv"'))
    ece = evplan.load_cycle("nedc").microtrips()[2]
    ece = evplan.DriveCycle(name="ece", time_s=ece.time_s - ece.time_s[0], speed_mps=ece.speed_mps)
    a, b = optimize(LEAF, cycle=ece), optimize(veh, cycle=ece)
    assert a.success and b.success
    assert b.predicted_soc_drop == pytest.approx(a.predicted_soc_drop, rel=1e-6)
    assert abs(b.mismatch_percent) < 0.5
