"""FASTSim 3 vehicle import, checked against FASTSim's own per-step outputs.

``tests/data/fastsim`` holds every BEV that FASTSim 3.1.0 ships, as its ``to_yaml()``
gives it, and FASTSim's history on its UDDS and HWFET (``tools/fastsim_reference.py``
regenerates them; fastsim is not needed to run these tests).

The SOC comparison splits evplan − FASTSim into three terms, each computed on FASTSim's
own trace and each with its own bound (``docs/fastsim_import.md``):

* ``A − fs``: FASTSim's motor and battery equations re-implemented here, fed with
  evplan's shaft power, against FASTSim. Zero to round-off for a constant battery
  efficiency; the Bolt's C-rate table moves with FASTSim's battery temperature, which
  the import reads at the start temperature (bound 0.05 % of the drop).
* ``B − A``: evplan's fitted motor losses instead of FASTSim's efficiency curve (the fit
  error; bound 3 % of the drop, and the sign the importer reports for the cycle).
* ``C − B``: evplan's battery instead of FASTSim's (exact up to the negligible
  resistance, 1e-5 of the drop; the Bolt's fitted resistance, 0.1 %).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import evplan
from evplan.cli import main
from evplan.errors import InputError
from evplan.importers import fastsim as fsi
from evplan.importers.fastsim.fit import envelope
from evplan.importers.fastsim.reader import battery_curve

DATA = Path(__file__).parent / "data" / "fastsim"
FILES = sorted(DATA.glob("*.yaml"))
CYCLES = ("udds", "hwfet")


@pytest.fixture(scope="module")
def imported():
    return {f.stem: fsi.import_fastsim(f) for f in FILES}


def _run(result: fsi.FastsimImport, stem: str, cycle: str):
    ref = pd.read_csv(DATA / f"{stem}_{cycle}.csv")
    cyc = evplan.DriveCycle(
        name=f"fastsim_{cycle}", time_s=ref.time_s.to_numpy(), speed_mps=ref.cycle_speed_mps
    )
    return ref, evplan.simulate(result.vehicle, cyc)


def test_every_fastsim_bev_is_in_the_test_data():
    assert len(FILES) == 4  # Leaf, Bolt, Model 3, Zoe: the BEVs FASTSim 3.1.0 ships
    for f in FILES:
        for c in CYCLES:
            assert (DATA / f"{f.stem}_{c}.csv").exists()


@pytest.mark.parametrize("cycle", CYCLES)
@pytest.mark.parametrize("stem", [f.stem for f in FILES])
def test_wheel_and_shaft_power_agree_with_fastsim_at_every_step(imported, stem, cycle):
    ref, sim = _run(imported[stem], stem, cycle)
    ts = sim.timeseries
    assert sim.summary["trace_miss_steps"] == 0
    assert (ref.speed_mps == ref.cycle_speed_mps).all()  # FASTSim met the trace too
    for ours, theirs in (
        ("wheel_power_w", "wheel_power_w"),
        ("motor_mechanical_power_w", "motor_shaft_power_w"),
    ):
        scale = np.abs(ref[theirs]).max()
        np.testing.assert_allclose(ts[ours], ref[theirs], rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(ts.aux_power_w.to_numpy()[1:], ref.aux_power_w.to_numpy()[1:])
    assert ts.soc.iloc[0] == ref.soc.iloc[0]  # FASTSim starts at max_soc; so does the import


@pytest.mark.parametrize("cycle", CYCLES)
@pytest.mark.parametrize("stem", [f.stem for f in FILES])
def test_soc_drop_agrees_within_the_decomposed_tolerance(imported, stem, cycle):
    result = imported[stem]
    ref, sim = _run(result, stem, cycle)
    ts = sim.timeseries
    doc = fsi.read_fastsim_yaml((DATA / f"{stem}.yaml").read_text())
    res = doc["pt_type"]["BEV"]["res"]
    energy_j = res["energy_capacity_joules"]
    curve = fsi.motor_curve(doc["pt_type"]["BEV"]["em"], stem)
    thrml = res["thrml"] if isinstance(res["thrml"], dict) else {}
    temp_k = thrml.get("RESLumpedThermal", {}).get("state", {}).get("temperature_kelvin")
    batt = battery_curve(res["eff_interp"], (temp_k or 295.15) - 273.15, stem)
    dt = np.r_[0.0, np.diff(ts.time_s.to_numpy())]
    aux = np.where(dt > 0, ts.aux_power_w, 0.0)

    def fastsim_battery_drop(motor_electric_w):  # FASTSim's energy-based SOC
        p = motor_electric_w + aux
        eta = batt if isinstance(batt, float) else batt(p / (energy_j / 3600))
        chemical = np.where(p >= 0, p / eta, p * eta)
        return float(np.sum(chemical * dt) / energy_j)

    shaft = ts.motor_mechanical_power_w.to_numpy()
    p_max = result.vehicle.motor.peak_power_w
    fastsim_motor = shaft + fsi.fastsim_motor_loss_w(shaft, curve, p_max)
    np.testing.assert_allclose(fastsim_motor, ref.motor_electric_power_w, rtol=0, atol=1e-6)
    fs = ref.soc.iloc[0] - ref.soc.iloc[-1]
    A = fastsim_battery_drop(fastsim_motor)
    B = fastsim_battery_drop(ts.motor_electrical_power_w.to_numpy())
    C = ts.soc.iloc[0] - ts.soc.iloc[-1]
    constant = isinstance(batt, float)
    bound_thermal = (1e-9 if constant else 5e-4) * fs
    bound_motor = 0.03 * fs
    bound_battery = (1e-5 if constant else 1e-3) * fs
    assert abs(A - fs) <= bound_thermal
    assert abs(B - A) <= bound_motor
    assert np.sign(B - A) == np.sign(result.motor_fit["loss_energy_error_pct"][cycle])
    assert abs(C - B) <= bound_battery
    assert abs(C - fs) <= bound_thermal + bound_motor + bound_battery


def test_fit_reports_and_sources(imported):
    for r in imported.values():
        v = r.vehicle
        src = v.meta["sources"]
        numbers = [*v.variable_parameters(), "battery.cell_ocv_soc", "battery.cell_ocv_v"]
        for key in numbers:
            assert key in src, f"{v.name}: no source for {key}"
        m = r.motor_fit
        assert m["points"] > 3000 and m["rms_w"] < 1500
        assert all(abs(e) < 3 for e in m["loss_energy_error_pct"].values())
        assert "motor_fit_rms_w" in v.meta["import"]
        assert "RMS error" in r.report()


def test_the_fit_is_a_least_squares_optimum(imported):
    """The fitted coefficients meet the optimality conditions of the non-negative least
    squares problem: every positive coefficient sits where the weighted residual is
    stationary (moving it up or down makes it worse), every zero one where the gradient
    pushes it below zero (KKT), for every imported BEV."""
    for stem, r in imported.items():
        doc = fsi.read_fastsim_yaml((DATA / f"{stem}.yaml").read_text())
        curve = fsi.motor_curve(doc["pt_type"]["BEV"]["em"], stem)
        env = envelope(r.vehicle, fsi.ENVELOPE_CYCLES)
        T = np.concatenate([e["torque_nm"] for e in env.values()])
        W = np.concatenate([e["speed_radps"] for e in env.values()])
        dt = np.concatenate([e["dt_s"] for e in env.values()])
        target = fsi.fastsim_motor_loss_w(T * W, curve, r.vehicle.motor.peak_power_w)
        coef = np.array(list(r.motor_fit["coefficients"].values()))
        X = np.column_stack([T**2, W, W**3])
        w = dt * (W > 0)

        def cost(c, X=X, target=target, w=w):
            return float(np.sum(w * (X @ c - target) ** 2))

        grad = 2 * X.T @ (w * (X @ coef - target))
        scale = np.abs(X).max(axis=0)
        base = cost(coef)
        for i in range(3):
            step = np.zeros(3)
            step[i] = 1e-4 * max(coef[i], 1e-3 / scale[i] * np.abs(target).max())
            assert cost(coef + step) > base, (stem, i, "up")
            if coef[i] > 0:
                assert cost(coef - np.minimum(step, coef)) > base, (stem, i, "down")
                assert abs(grad[i]) * coef[i] < 1e-6 * base, (stem, i, "stationary")
            else:
                assert grad[i] >= -1e-9 * base, (stem, i, "KKT")


def test_packaged_imports_are_the_importers_output():
    """The packaged FASTSim vehicles are what the importer makes of the test files."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "ipv", Path(__file__).parents[1] / "tools" / "import_packaged_vehicles.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for name in [*mod.PACKAGED, *mod.THERMAL]:
        assert evplan.load_vehicle(name) == mod.build(name).vehicle


def test_cli_import_writes_a_loadable_vehicle(tmp_path, capsys):
    out = tmp_path / "my_leaf.toml"
    src = DATA / "2016_nissan_leaf_30_kwh.yaml"
    assert (
        main(
            [
                "vehicles",
                "import-fastsim",
                str(src),
                "--out",
                str(out),
                "--gear-ratio",
                "8.19",
                "--peak-torque-nm",
                "254",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "RMS error" in err and "udds" in err
    v = evplan.load_vehicle(out)
    assert v.name == "my_leaf" and v.driveline.gear_ratio == 8.19
    assert v.body.mass_kg == 1636.03 and v.battery.initial_soc == 0.95
    assert v.meta["sources"]["driveline.gear_ratio"].startswith("given to the importer")
    # a file evplan did not write is never overwritten
    foreign = tmp_path / "theirs.toml"
    foreign.write_text("mine\n")
    assert main(["vehicles", "import-fastsim", str(src), "--out", str(foreign)]) == 2
    assert foreign.read_text() == "mine\n"


@pytest.mark.parametrize(
    "text, message",
    [
        ("name: x\npt_type:\n  HEV: {}\n", "not BEV"),
        ("name: x\npt_type: [\n", "line"),
        ("name: x\n", "missing key 'pt_type'"),
        ("- 1\n- 2\n", "YAML mapping"),
    ],
)
def test_bad_fastsim_files_are_located_errors(tmp_path, capsys, text, message):
    f = tmp_path / "car.yaml"
    f.write_text(text)
    with pytest.raises(InputError, match=message):
        fsi.import_fastsim(f)
    assert main(["vehicles", "import-fastsim", str(f), "--out", str(tmp_path / "o.toml")]) == 2
    assert str(f) in capsys.readouterr().err
    assert not (tmp_path / "o.toml").exists()


def test_missing_numbers_are_named(tmp_path):
    text = (DATA / "2022_renault_zoe_ze50_r135.yaml").read_text()
    f = tmp_path / "car.yaml"
    f.write_text(text.replace("  drag_coef: 0.33\n", ""))
    with pytest.raises(InputError, match=r"chassis\.drag_coef"):
        fsi.import_fastsim(f)
    f.write_text(text.replace("mass_kilograms: 1600.0", "mass_kilograms: ~"))
    with pytest.raises(InputError, match="mass_kilograms is not given"):
        fsi.import_fastsim(f)
    with pytest.raises(InputError, match=r"gear_ratio: must be in \(0, 30\]"):
        fsi.import_fastsim(DATA / "2022_renault_zoe_ze50_r135.yaml", gear_ratio=0)
    f.write_text(text.replace("energy_capacity_joules: ", "energy_capacity_joules: -"))
    with pytest.raises(InputError, match="energy_capacity_joules must be positive"):
        fsi.import_fastsim(f)


def test_import_options_belong_to_the_import(capsys):
    assert main(["vehicles", "show", "nissan_leaf_30kwh", "--gear-ratio", "3"]) == 2
    assert "--gear-ratio: applies to vehicles import-fastsim only" in capsys.readouterr().err


def test_the_older_x_f_x_curve_layout_reads_the_same(tmp_path):
    """FASTSim 3.0 wrote 1-D curves as Interp1D {x, f_x, strategy}: the same vehicle."""
    import yaml

    src = DATA / "2022_renault_zoe_ze50_r135.yaml"
    doc = fsi.read_fastsim_yaml(src.read_text())
    em = doc["pt_type"]["BEV"]["em"]
    cur = em["eff_interp_achieved"]
    em["eff_interp_achieved"] = {
        "Interp1D": {
            "x": cur["data"]["grid"][0],
            "f_x": cur["data"]["values"],
            "strategy": cur["strategy"],
        }
    }
    f = tmp_path / src.name
    f.write_text(yaml.safe_dump(doc))
    a, b = fsi.import_fastsim(src), fsi.import_fastsim(f)
    assert a.vehicle == b.vehicle
