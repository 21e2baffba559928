"""Regression tests of the trust issue: SOC limits, charge limit, batch validation, grade from
elevation, safe outputs, clean errors. Each test names the defect it guards against."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import casadi as ca
import numpy as np
import pytest
from conftest import constant_cycle, make_vehicle

import evplan
from evplan.cli import main
from evplan.cycles import DriveCycle, read_csv
from evplan.errors import EvplanWarning, InfeasibleError, InputError, OutputError
from evplan.io import MANIFEST_NAME, OutputSet
from evplan.model.equations import STEP_OUTPUTS, model_functions
from evplan.model.params import PARAMETER_NAMES
from evplan.model.range import estimate_range

G = 9.8066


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


# --------------------------------------------------------------- full battery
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


# --------------------------------------------------------------- empty battery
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


def test_cli_prints_one_depletion_warning(tmp_path, capsys):
    from conftest import vehicle_dict

    from evplan.model import vehicle_from_dict, vehicle_to_toml

    d = vehicle_dict(**{"battery.cell_capacity_ah": 0.9})
    path = tmp_path / "small.toml"
    path.write_text(vehicle_to_toml(vehicle_from_dict(d)))
    code = main(["simulate", "--vehicle", str(path), "--cycle", "udds"])
    err = capsys.readouterr().err
    assert code == 0
    assert sum("warning: battery depleted" in line for line in err.splitlines()) == 1


def test_range_repeats_the_cycle_until_depletion():
    veh = make_vehicle(**{"battery.cell_capacity_ah": 4.0, "battery.min_soc": 0.1})
    cyc = evplan.load_cycle("udds")
    rr = estimate_range(veh, cyc)
    # independent: one cycle at a time, each starting at the SOC the last one ended with
    soc, total = 0.9, 0.0
    for _ in range(100):
        s = evplan.simulate(veh, cyc, initial_soc=soc).summary
        if s["depleted"]:
            total += s["range_m"]
            break
        total += s["distance_m"]
        soc = s["final_soc"]
    assert rr.range_m == pytest.approx(total, rel=1e-9)
    n = rr.cycles_completed
    assert not evplan.simulate(veh, cyc.repeat(n)).summary["depleted"]
    assert evplan.simulate(veh, cyc.repeat(n + 1)).summary["depleted"]
    assert rr.per_cycle["complete"].sum() == n
    assert rr.per_cycle["distance_m"].sum() == pytest.approx(
        rr.run.timeseries["distance_m"].iloc[-1]
    )


def test_range_of_a_charging_cycle_is_refused():
    veh = make_vehicle(**{"battery.initial_soc": 0.5})
    with pytest.raises(InfeasibleError, match="unbounded"):
        estimate_range(veh, _ramp_cycle(10.0, 300, grade=-0.06))


def test_initial_soc_outside_the_limits_is_an_input_error(vehicle):
    with pytest.raises(InputError, match="min_soc"):
        make_vehicle(**{"battery.initial_soc": 0.05, "battery.min_soc": 0.1})
    with pytest.raises(InputError, match="initial_soc"):
        evplan.simulate(vehicle, evplan.load_cycle("udds"), initial_soc=1.2)


# ----------------------------------------------------------- charge power limit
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


def test_charge_limited_torque_is_the_root_of_the_power_balance(vehicle):
    fns = model_functions(vehicle)
    p = vehicle.parameter_vector()
    for w, acc in [(80.0, 20e3), (400.0, 61e3), (900.0, 5e3)]:
        out = fns.power_flow_limited(w * 0.3123 / (7.31 * 1.13), -8.0, 0.0, 0.0, acc, p)
        o = dict(zip(STEP_OUTPUTS, (float(x) for x in out), strict=False))
        if o["motor_torque_nm"] > -o["motor_torque_limit_nm"] + 1e-6:  # charge-limited
            assert o["battery_power_w"] == pytest.approx(-acc, rel=1e-9)


# ------------------------------------------------------------------- batches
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


def test_batch_equals_replace_and_simulate_for_every_variable_name():
    """Was: motor-loss coefficients silently ignored in batches (copper loss x5: no change)."""
    veh = make_vehicle()
    cyc = evplan.load_cycle("us06").resample(1.0)
    names = veh.variable_parameters()
    assert set(PARAMETER_NAMES) <= set(names)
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


def test_every_parameter_vector_entry_is_read_by_the_step():
    veh = make_vehicle()
    fns = model_functions(veh)
    p = ca.SX.sym("p", len(PARAMETER_NAMES))
    soc, v, a = ca.SX.sym("soc"), ca.SX.sym("v"), ca.SX.sym("a")
    out = ca.vertcat(*fns.step(soc, v, a, ca.SX.sym("g"), ca.SX.sym("w"), ca.SX.sym("dt"), p))
    used = np.asarray(ca.DM(ca.jacobian(out, p).sparsity(), 1)).any(axis=0)
    unused = [n for n, u in zip(PARAMETER_NAMES, used, strict=True) if not u]
    assert not unused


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
        evplan.simulate("nissan_leaf_30kwh", evplan.load_cycle("udds"))
    with pytest.raises(InputError, match="cycle name or a CSV path"):
        evplan.load_cycle(vehicle)


# ----------------------------------------------------------- grade, elevation
def _elevation_csv(tmp_path, t, v, z, name="trip.csv"):
    rows = "\n".join(f"{a:.3f},{b:.6f},{c:.6f}" for a, b, c in zip(t, v, z, strict=True))
    p = tmp_path / name
    p.write_text("time_s,speed_mps,elevation_m\n" + rows + "\n")
    return p


def test_grade_work_equals_m_g_dz_for_an_elevation_cycle(tmp_path):
    """Was: tan instead of sin, and the slope averaged twice (smeared, halved at stops)."""
    t = np.arange(0, 301.0)
    # accelerate, cruise, a stop around t = 110 s in the middle of the climb, cruise, brake
    v = np.clip(np.minimum.reduce([t / 4, (300 - t) / 4, np.abs(t - 110) / 2 - 5]), 0, 12.0)
    d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
    z = 200 + 30 * np.sin(d / d[-1] * 2.5) + 0.002 * d  # hilly, net climb
    veh = make_vehicle()
    for window in (0.0, 100.0):
        cyc = read_csv(_elevation_csv(tmp_path, t, v, z), elevation_window_m=window)
        res = evplan.simulate(veh, cyc)
        dz = cyc.elevation_m[-1] - cyc.elevation_m[0]
        assert dz == pytest.approx(z[-1] - z[0], abs=2e-6)  # net climb kept (CSV: 6 decimals)
        assert res.audit["grade_wh"] == pytest.approx(1234.5 * G * dz / 3600, rel=1e-9)


def test_noisy_gps_elevation_is_accepted_and_smoothed(tmp_path):
    """Was: refused with 'use a *_percent column'."""
    rng = np.random.default_rng(7)
    t = np.arange(0, 601.0)
    v = np.full(t.size, 1.4)
    v[0] = 0
    d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
    z = 50 + 0.03 * d + rng.normal(0, 0.3, t.size)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cyc = read_csv(_elevation_csv(tmp_path, t, v, z))
    assert np.abs(cyc.interval_grade).max() < 0.1  # the raw noise is ±40 % grade
    assert any("smoothed" in n for n in cyc.notes)
    assert all(issubclass(w.category, EvplanWarning) for w in caught)


def test_climb_at_rest_is_removed_with_a_warning(tmp_path):
    t = np.arange(0, 41.0)
    v = np.where((t > 10) & (t < 30), 0.0, 5.0)
    v[0] = 0
    z = np.where(t >= 20, 150.0, 100.0)  # a 50 m lift while standing
    with pytest.warns(EvplanWarning, match="50.00 m of change while standing still"):
        cyc = read_csv(_elevation_csv(tmp_path, t, v, z))
    assert cyc.elevation_m[-1] - cyc.elevation_m[0] == pytest.approx(0.0, abs=1e-9)


def test_impossible_elevation_names_the_column(tmp_path):
    t = np.arange(0, 5.0)
    p = _elevation_csv(tmp_path, t, [0, 1, 1, 1, 0], [0, 0, 30, 60, 60])
    with pytest.raises(InputError, match=r"elevation_m.*no road is that steep"):
        read_csv(p, elevation_window_m=0)


def test_absurd_wind_is_an_input_error(tmp_path):
    p = tmp_path / "wind.csv"
    p.write_text("time_s,speed_mps,wind_speed_mps\n0,0,0\n1,1,1000\n")
    with pytest.raises(InputError, match=r"line 3.*wind speed 1000"):
        read_csv(p)


# ------------------------------------------------------------------- outputs
def test_output_set_never_touches_a_users_file(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "summary.json").write_text("my own summary")
    with pytest.raises(OutputError, match="not written by evplan"):
        OutputSet(out, ["summary.json", "timeseries.csv"])
    assert (out / "summary.json").read_text() == "my own summary"
    with OutputSet(out, ["a.csv", "sub/b.csv"]) as s:
        s.write("a.csv", "1")
        s.write("sub/b.csv", "2")
    assert (out / "notes.txt").read_text() == "mine"
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert set(manifest["files"]) == {"a.csv", "sub/b.csv"}
    # a later run replaces its own files; one that writes less removes its stale ones
    with OutputSet(out, ["a.csv", "sub/b.csv"]) as s:
        s.write("a.csv", "3")
    assert (out / "a.csv").read_text() == "3"
    assert not (out / "sub").exists()
    # an evplan file the user edited is theirs now
    (out / "a.csv").write_text("edited")
    with pytest.raises(OutputError, match="changed since evplan wrote it"):
        OutputSet(out, ["a.csv"])


def test_failed_run_leaves_the_previous_set(tmp_path):
    out = tmp_path / "o"
    with OutputSet(out, ["x.csv", "y.csv"]) as s:
        s.write("x.csv", "old x")
        s.write("y.csv", "old y")
    with pytest.raises(RuntimeError), OutputSet(out, ["x.csv", "y.csv"]) as s:
        s.write("x.csv", "new x")
        raise RuntimeError("solver crashed")
    assert (out / "x.csv").read_text() == "old x"
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST_NAME, "x.csv", "y.csv"]


@pytest.mark.parametrize("kind", ["file", "empty"])
def test_bad_out_fails_before_computing(tmp_path, capsys, kind):
    target = tmp_path / "afile"
    target.write_text("x")
    out = str(target) if kind == "file" else ""
    code = main(["simulate", "--vehicle", "nissan_leaf_30kwh", "--cycle", "udds", "--out", out])
    cap = capsys.readouterr()
    assert code == 2
    assert cap.err.startswith("evplan: error:")
    assert "SOC" not in cap.out  # nothing was computed
    assert target.read_text() == "x"


def test_simulate_wrote_line_lists_what_was_written(tmp_path, capsys):
    out = tmp_path / "r"
    assert (
        main(["simulate", "--vehicle", "nissan_leaf_30kwh", "--cycle", "nedc", "--out", str(out)])
        == 0
    )
    line = next(x for x in capsys.readouterr().out.splitlines() if "wrote" in x)
    assert "timeseries.csv" in line and "summary.json" in line
    assert sorted(p.name for p in out.iterdir()) == [
        MANIFEST_NAME,
        "summary.json",
        "timeseries.csv",
    ]
    doc = json.loads((out / "summary.json").read_text())
    assert doc["summary"]["depleted"] is False


# -------------------------------------------------------------- clean errors
def _toml(tmp_path, text, name="v.toml", encoding="utf-8"):
    p = tmp_path / name
    p.write_bytes(text.encode(encoding))
    return str(p)


def _leaf_text():
    from importlib import resources

    return (
        resources.files("evplan.model") / "data" / "vehicles" / "nissan_leaf_30kwh.toml"
    ).read_text()


@pytest.mark.parametrize(
    ("edit", "encoding", "match"),
    [
        (lambda s: s.replace("Nissan", "Nißan"), "latin-1", "not UTF-8"),
        (lambda s: s.replace("3.30, 3.45", '"3.30", 3.45'), "utf-8", r"cell_ocv_v\[0\]"),
        (
            lambda s: s.replace("loss_scale = 1.0", "loss_scale = 1.0\nmap_torque_points = 2.5"),
            "utf-8",
            "whole number",
        ),
        (lambda s: s.replace("min_soc = 0.0", "min_soc = 1.0"), "utf-8", "must be below max_soc"),
    ],
)
def test_bad_vehicle_files_give_one_line_errors(tmp_path, capsys, edit, encoding, match):
    path = _toml(tmp_path, edit(_leaf_text()), encoding=encoding)
    code = main(["simulate", "--vehicle", path, "--cycle", "udds"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert err.startswith("evplan: error:")
    assert path in err
    assert __import__("re").search(match, err)


@pytest.mark.parametrize(
    "elevation",
    [
        '[elevation]\ndistance_m = "0, 100"\nelevation_m = [1, 2]',
        'elevation = "hilly"',
        "elevation = 5",
        "[elevation]\ndistance_m = [0, 1000]\nelevation_m = [1, {a = 1}]",
    ],
)
def test_bad_route_elevation_is_a_located_error(elevation):
    from evplan.routes import read_route_text

    text = f'[route]\nname = "r"\nlength_m = 1000\n{elevation}\n'
    with pytest.raises(InputError, match="elevation"):
        read_route_text(text, source="r.toml")


@pytest.mark.parametrize(
    "argv",
    [
        ["pareto", "--vehicle", "nissan_leaf_30kwh", "--cycle", "nedc", "--points", "0"],
        ["pareto", "--vehicle", "nissan_leaf_30kwh", "--cycle", "nedc", "--points", "-3"],
        [
            "optimize",
            "--vehicle",
            "nissan_leaf_30kwh",
            "--cycle",
            "nedc",
            "--max-acceleration-mps2",
            "0",
        ],
        [
            "optimize",
            "--vehicle",
            "nissan_leaf_30kwh",
            "--cycle",
            "udds",
            "--mode",
            "same-stops",
            "--trip-time-s",
            "-5",
        ],
    ],
)
def test_bad_planner_arguments_fail_at_once(argv, capsys):
    import time

    t0 = time.perf_counter()
    assert main(argv) == 2
    assert time.perf_counter() - t0 < 5  # refused before solving anything
    assert capsys.readouterr().err.startswith("evplan: error:")


def test_version_and_exit_code_documentation():
    out = subprocess.run(
        [sys.executable, "-m", "evplan", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == f"evplan {evplan.__version__}"
    helptext = subprocess.run(
        [sys.executable, "-m", "evplan", "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "Exit codes" in helptext
