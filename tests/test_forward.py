"""Forward-facing simulation, driver design (python-control) and J2951 metrics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import evplan
from evplan.cli import main
from evplan.cycles import DriveCycle
from evplan.driving.driver import DriverGains, design_driver, linearize
from evplan.driving.forward import TRACE_TOLERANCE_MPS, simulate_forward
from evplan.driving.quality import J2951_METRICS, j2951, within_bands
from evplan.model import model_functions
from evplan.model.equations import POWER_FLOW_OUTPUTS

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")
#: Stated tolerance: on cycles the vehicle can follow, forward and backward SOC drops
#: agree within 1 % of the drop (measured: UDDS 0.18 %, US06 0.28 %).
SOC_GAP_PERCENT = 1.0


def test_linearisation_matches_finite_differences():
    ss = linearize(LEAF, 17.0)
    fns = model_functions(LEAF)
    p = LEAF.parameter_vector()
    pf = fns.power_flow(17.0, 0, 0, 0, p)
    f0 = float(pf[POWER_FLOW_OUTPUTS.index("tractive_force_n")])  # at steady speed
    h = 1e-4

    def acc(v, fw):
        return float(fns.longitudinal(v, fw, 0, 0, p))

    assert float(ss.A[0, 0]) == pytest.approx(
        (acc(17 + h, f0) - acc(17 - h, f0)) / (2 * h), rel=1e-6
    )
    assert float(ss.B[0, 0]) == pytest.approx((acc(17, f0 + 1) - acc(17, f0 - 1)) / 2, rel=1e-9)
    assert acc(17.0, f0) == pytest.approx(0.0, abs=1e-12)  # steady state


@pytest.mark.parametrize(("bandwidth", "pm"), [(0.8, 65.0), (1.5, 50.0), (0.4, 75.0)])
def test_closed_loop_margins_meet_the_request(bandwidth, pm):
    d = design_driver(LEAF, bandwidth_radps=bandwidth, phase_margin_deg=pm)
    mg = d.margins
    assert (mg["phase_margin_deg"] >= pm - 0.5).all()  # midpoints use interpolated gains
    assert np.all(np.isinf(mg["gain_margin"]) | (mg["gain_margin"] > 2.0))
    assert np.allclose(mg["crossover_radps"], bandwidth, rtol=0.02)


def test_cruise_converges_with_the_designed_time_constant():
    d = design_driver(LEAF, bandwidth_radps=0.8, phase_margin_deg=65.0)
    t = np.arange(0.0, 41.0)
    cruise = DriveCycle(name="cruise", time_s=t, speed_mps=np.full(t.size, 16.0))
    fr = simulate_forward(LEAF, cruise, d, initial_speed_mps=15.0)
    err = fr.tracking["error_mps"].to_numpy()
    lin = d.step_data(16.0, duration_s=40.0)
    lin_err = 1.0 - lin["response"].to_numpy()

    def first_below(times, e, level):
        return times[np.argmax(e < level)]

    t_sim = first_below(fr.tracking["time_s"].to_numpy(), err, np.exp(-1))
    t_lin = first_below(lin["time_s"].to_numpy(), lin_err, np.exp(-1))
    assert t_sim == pytest.approx(t_lin, abs=1.0)  # 1-s samples in the simulation
    assert abs(err[-1]) < 1e-3


def test_j2951_identical_trace_is_exactly_zero():
    c = evplan.load_cycle("udds")
    m = j2951(
        c.time_s,
        c.speed_mps,
        c.speed_mps,
        f0_n=131.0,
        f1_n_per_mps=0.7,
        f2_n_s2_per_m2=0.43,
        mass_kg=1711.0,
    )
    for k in J2951_METRICS:
        assert m[k] == 0.0


def test_j2951_hand_worked_example():
    # target 0-2-2-0 m/s, driven 0-1-2-0 m/s at 1 s; road load 10 + 0.5 v² N, mass 1000 kg
    # target: vbar 1,2,1; a 2,0,-2; d 1,2,1; F 2010.5,12,-1989.5 -> CE 2034.5 J, IW 2000 J,
    #         ASC 4 m/s, D 4 m
    # driven: vbar 0.5,1.5,1; a 1,1,-2; d 0.5,1.5,1; F 1010.125,1011.125,-1989.5
    #         -> CE 505.0625 + 1516.6875 = 2021.75 J, IW 500 + 1500 = 2000 J, ASC 4, D 3
    m = j2951(
        [0, 1, 2, 3],
        [0, 2, 2, 0],
        [0, 1, 2, 0],
        f0_n=10.0,
        f1_n_per_mps=0.0,
        f2_n_s2_per_m2=0.5,
        mass_kg=1000.0,
    )
    er = 100 * (2021.75 - 2034.5) / 2034.5
    assert m["ER_percent"] == pytest.approx(er, rel=1e-12)
    assert m["DR_percent"] == pytest.approx(-25.0, rel=1e-12)
    assert m["EER_percent"] == pytest.approx(100 * (1 - 0.75 / (1 + er / 100)), rel=1e-12)
    assert m["ASCR_percent"] == pytest.approx(0.0, abs=1e-12)
    assert m["IWR_percent"] == pytest.approx(0.0, abs=1e-12)
    assert m["RMSSE_mps"] == pytest.approx(0.5, rel=1e-12)
    # EPA's bands (IWR -2 … +4.5 %, RMSSE ≤ 0.8 mph) decide pass/fail at their edges
    rms_edge = 0.8 * 0.44704
    ok = {"IWR_percent": 4.49, "RMSSE_mps": rms_edge - 1e-6}
    assert all(within_bands(ok).values())
    assert not within_bands({**ok, "IWR_percent": 4.51})["IWR_percent"]
    assert not within_bands({**ok, "IWR_percent": -2.01})["IWR_percent"]
    assert not within_bands({**ok, "RMSSE_mps": rms_edge + 1e-6})["RMSSE_mps"]


@pytest.mark.parametrize("name", ["udds", "us06", "nedc"])
def test_forward_and_backward_soc_agree_when_the_vehicle_can_follow(name):
    fr = simulate_forward(LEAF, evplan.load_cycle(name))
    assert abs(fr.soc_gap_percent) < SOC_GAP_PERCENT
    assert fr.misses.empty
    assert fr.metrics["within_bands"]["RMSSE_mps"]
    assert fr.result.audit["closure_relative_error"] < 1e-6  # same result type and audit


def test_weak_motor_falls_behind_and_says_where():
    weak = LEAF.replace(**{"motor.peak_power_w": 20000.0})
    fr = simulate_forward(weak, evplan.load_cycle("us06"))
    assert len(fr.misses) > 0
    assert fr.misses["max_error_mps"].max() > 3 * TRACE_TOLERANCE_MPS
    assert (fr.misses["distance_behind_m"] > 0).all()
    assert not fr.metrics["within_bands"]["RMSSE_mps"]


def test_user_gains_are_used_and_feedback_matters_without_feedforward():
    udds = evplan.load_cycle("udds")
    designed = dataclasses.replace(design_driver(LEAF).gains, feedforward=False)
    loose = DriverGains((5.0, 30.0), (300.0, 300.0), (20.0, 20.0), feedforward=False)
    r_designed = simulate_forward(LEAF, udds, designed)
    r_loose = simulate_forward(LEAF, udds, loose)
    assert r_loose.metrics["RMSSE_mps"] > 2 * r_designed.metrics["RMSSE_mps"]
    assert r_designed.gains is designed


def test_eco_driving_profile_is_drivable():
    from evplan.ocp import optimize

    trip = evplan.load_cycle("nedc").microtrips()[2]
    trip = DriveCycle(name="ece", time_s=trip.time_s - trip.time_s[0], speed_mps=trip.speed_mps)
    res = optimize(LEAF, cycle=trip)
    fr = simulate_forward(LEAF, res.as_cycle())
    assert fr.result.summary["soc_drop"] == pytest.approx(res.predicted_soc_drop, rel=0.01)


def test_cli_forward(tmp_path, capsys):
    out = tmp_path / "fwd"
    assert (
        main(
            [
                "simulate",
                "--forward",
                "--vehicle",
                "nissan_leaf_30kwh",
                "--cycle",
                "udds",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "J2951" in text and "phase margin" in text
    for f in ("timeseries.csv", "tracking.csv", "summary.json", "forward_report.pdf"):
        assert (out / f).is_file()


def test_a_driver_of_the_wrong_kind_and_a_nan_start_speed_are_refused():
    from evplan.errors import InputError

    with pytest.raises(InputError, match="must be a DriverDesign or DriverGains"):
        simulate_forward("nissan_leaf_30kwh", "udds", driver="pi")
    with pytest.raises(InputError, match="initial_speed_mps"):
        simulate_forward("nissan_leaf_30kwh", "udds", initial_speed_mps=float("nan"))
