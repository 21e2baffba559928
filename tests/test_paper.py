"""Paper reproduction: calibrated vehicle, calibration method, `reproduce`, the PDF."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from conftest import pdf_pages

import evplan
from evplan.calibration import Target, calibrate, implied_battery_model, load_targets
from evplan.cli import main
from evplan.model import model_functions
from evplan.model.equations import BATTERY_OUTPUTS
from evplan.reports.pdf import count_pages
from evplan.studies.urazel_keskin import PAPER_TIME_STEP_S, PDF_NAME, reproduce

ROOT = Path(__file__).resolve().parents[1]
TOLERANCE_PERCENT = 5.0
#: The one figure that no R-int battery can match together with the others (see
#: test_paper_current_figures_are_mutually_inconsistent): it is checked against what the
#: battery must draw at the paper's own peak power instead (test below).
CONFLICTING = {("udds", "max_battery_current_a")}


def test_calibrated_vehicle_reproduces_paper_figures():
    veh = evplan.load_vehicle("urazel_keskin_calibrated")
    targets, _ = load_targets("urazel_keskin")
    sims = {
        c: evplan.simulate(veh, evplan.load_cycle(c).resample(PAPER_TIME_STEP_S)).summary
        for c in ("nedc", "udds")
    }
    checked = 0
    for t in targets:
        if t.cycle not in sims:
            continue
        if (t.cycle, t.metric) in CONFLICTING:
            continue
        dev = 100 * (sims[t.cycle][t.metric] - t.value) / abs(t.value)
        assert abs(dev) <= TOLERANCE_PERCENT, f"{t.cycle} {t.metric}: {dev:+.2f} %"
        checked += 1
    assert checked == 9
    # the UDDS peak demand falls where the paper says (180-320 s)
    ts = evplan.simulate(veh, evplan.load_cycle("udds").resample(PAPER_TIME_STEP_S)).timeseries
    assert 180 <= ts["time_s"][ts["battery_power_w"].idxmax()] <= 320


@pytest.mark.parametrize(
    "name",
    [
        "urazel_keskin_calibrated",
        "urazel_keskin_constant_ocv",
        "urazel_keskin_minimax",
        "urazel_keskin_constant_ocv_minimax",
    ],
)
def test_calibrated_vehicle_file_reproduces_its_recorded_fit(name):
    """The fit recorded in the file's [meta] is what the file's numbers give today."""
    veh = evplan.load_vehicle(name)
    cal = veh.meta["calibration"]
    assert cal["command"].startswith("evplan calibrate")
    assert veh.battery.cells_in_series == round(veh.battery.cells_in_series)
    assert all(k in veh.meta["sources"] for k in veh.meta["calibration_parameters"])
    step = cal["time_step_s"]
    sims = {}
    for key, rec in veh.meta["calibration_fit"].items():
        cycle, metric = key.split(".")
        if cycle not in sims:
            sims[cycle] = evplan.simulate(veh, evplan.load_cycle(cycle).resample(step)).summary
        # the file stores estimates to 6 significant digits
        assert sims[cycle][metric] == pytest.approx(rec["fitted"], rel=1e-4), key


def test_the_conflicting_current_is_what_the_paper_power_demands():
    """The UDDS peak current the paper reports cannot come with its peak power on the
    battery that fits everything else. At the paper's peak power this battery draws
    I_p; evplan's peak current matches I_p to the same 5 % as every other figure, while
    the paper's current is more than 5 % from I_p: the miss is the paper's inconsistency."""
    veh = evplan.load_vehicle("urazel_keskin_calibrated")
    targets = {(t.cycle, t.metric): t.value for t in load_targets("urazel_keskin")[0]}
    ts = evplan.simulate(veh, evplan.load_cycle("udds").resample(PAPER_TIME_STEP_S)).timeseries
    k = ts["battery_current_a"].idxmax()
    soc_before = ts["soc"][k - 1]
    out = model_functions(veh).battery(
        soc_before, targets[("udds", "max_battery_power_w")], veh.parameter_vector()
    )
    i_at_paper_power = float(out[BATTERY_OUTPUTS.index("battery_current_a")])
    assert ts["battery_current_a"][k] == pytest.approx(
        i_at_paper_power, rel=TOLERANCE_PERCENT / 100
    )
    paper_current = targets[("udds", "max_battery_current_a")]
    assert abs(i_at_paper_power / paper_current - 1) > TOLERANCE_PERCENT / 100


def test_paper_current_figures_are_mutually_inconsistent():
    targets, _ = load_targets("urazel_keskin")
    imp = implied_battery_model(targets)
    # UDDS peaks happen early (SOC about 99 %), NEDC peaks late (about 94 %): with an OCV that
    # rises with SOC, UDDS should imply the higher Voc. The paper's figures imply a lower one.
    assert imp.loc["udds", "ocv_v"] < 0.95 * imp.loc["nedc", "ocv_v"]


def _synthetic_targets(truth, cycles):
    out = []
    for name, cyc in cycles.items():
        s = evplan.simulate(truth, cyc).summary
        for m in (
            "max_battery_power_w",
            "min_battery_power_w",
            "soc_drop",
            "max_battery_current_a",
            "min_battery_current_a",
        ):
            out.append(Target(cycle=name, metric=m, value=s[m]))
    return out


def test_calibration_recovers_known_parameters_from_synthetic_targets():
    prior = evplan.load_vehicle("nissan_leaf_30kwh")
    truth_values = {
        "body.mass_kg": 1411.0,
        "battery.cell_capacity_ah": 33.7,
        "battery.cell_resistance_ohm": 0.0031,
        "auxiliaries.power_w": 640.0,
    }
    truth = prior.replace(**truth_values)
    cycles = {"nedc": evplan.load_cycle("nedc"), "udds": evplan.load_cycle("udds")}
    res = calibrate(
        prior,
        _synthetic_targets(truth, cycles),
        cycles,
        parameters=tuple(truth_values),
        sigma=1e-3,  # exact (noise-free) targets
    )
    assert res.success
    for name, value in truth_values.items():
        assert res.parameters.loc[name, "estimate"] == pytest.approx(value, rel=0.01), name
        assert res.parameters.loc[name, "data_share"] > 0.9
    assert res.residuals["deviation_percent"].abs().max() < 0.5


def test_over_parameterised_fit_is_visible():
    prior = evplan.load_vehicle("nissan_leaf_30kwh")
    truth = prior.replace(**{"body.drag_coefficient": 0.29, "body.mass_kg": 1500.0})
    cycles = {"nedc": evplan.load_cycle("nedc")}
    res = calibrate(
        prior,
        _synthetic_targets(truth, cycles),
        cycles,
        parameters=("body.mass_kg", "body.drag_coefficient", "body.frontal_area_m2"),
    )
    sv = res.singular_values
    assert sv[-1] < 1e-6 * sv[0]  # only C_d·A is seen by the targets
    cda = res.vehicle.body.drag_coefficient * res.vehicle.body.frontal_area_m2
    assert cda == pytest.approx(0.29 * prior.body.frontal_area_m2, rel=0.01)


@pytest.mark.slow
def test_reproduce_writes_the_contract_and_the_report(tmp_path):
    out = tmp_path / "paper"
    rep = reproduce(out)
    assert (out / PDF_NAME).is_file()
    from evplan.reports.paper import report_pages

    # every page drawn is in the file, and the pages say what the data say
    pages = pdf_pages(out / PDF_NAME)
    assert len(pages) == count_pages(out / PDF_NAME) == len(list(report_pages(rep))) >= 9
    assert pages[0].startswith("Reproduction of Urazel & Keskin")
    ok = int((rep.comparison["deviation_percent"].abs() <= 5).sum())
    assert f"Summary: {ok} of the 10 NEDC/UDDS figures" in pages[0]
    tables = next(p for p in pages if "Table 1: maximum and minimum battery current" in p)
    for r in rep.comparison.itertuples():  # every deviation is printed as computed
        assert f"{r.deviation_percent:+.1f} %" in tables, (r.cycle, r.figure)
    for folder in ("nedc", "udds", "nrel_class3_surrogate"):
        ts = pd.read_csv(out / folder / "timeseries.csv")
        doc = json.loads((out / folder / "summary.json").read_text())
        assert {"summary", "audit", "vehicle", "cycle"} <= set(doc)
        assert doc["summary"]["final_soc"] == pytest.approx(ts["soc"].iloc[-1])
    assert doc["cycle"]["surrogate"] is True
    comp = pd.read_csv(out / "comparison.csv")
    assert list(comp.columns) == ["cycle", "figure", "paper", "evplan", "deviation_percent"]
    assert len(comp) == 13
    assert rep.nrel_is_surrogate
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no staging left


@pytest.mark.slow
def test_reproduce_with_a_real_drivecat_file(tmp_path):
    cyc = evplan.load_cycle("nrel_class3_surrogate")
    csv = tmp_path / "drivecat.csv"
    lines = ["Time (s),Speed (mph)"] + [
        f"{t:g},{v / 0.44704:.4f}" for t, v in zip(cyc.time_s, cyc.speed_mps, strict=True)
    ]
    csv.write_text("\n".join(lines) + "\n", encoding="utf-8")
    rep = reproduce(tmp_path / "out", nrel_class3=csv)
    assert not rep.nrel_is_surrogate
    assert (tmp_path / "out" / "nrel_class3" / "summary.json").is_file()


def test_reproduce_bad_nrel_file_fails_clearly_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "class3.csv"
    bad.write_text("Time (s),Speed (mph)\n0,0\n1,5\n1,6\n", encoding="utf-8")
    out = tmp_path / "out"
    assert main(["reproduce", "--out", str(out), "--nrel-class3", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "class3.csv, line 4: duplicate time stamp" in err and err.count("\n") == 1
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["class3.csv"]


@pytest.mark.slow
def test_example_script_runs(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "reproduce_paper.py"), str(tmp_path / "ex")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "largest deviation" in proc.stdout
    assert (tmp_path / "ex" / PDF_NAME).is_file()


def test_minimax_fits_trade_the_worst_miss_for_parameters_on_bounds():
    """The four calibrations as the report states them: minimax lowers the largest miss
    below least squares' but puts more parameters on their bounds; none reaches ±5 %
    on all ten figures; constant Voc holds the OCV flat."""
    from evplan.studies.urazel_keskin import PAPER_FITS, compare_fits

    targets, _ = load_targets("urazel_keskin")
    cycles = {c: evplan.load_cycle(c).resample(PAPER_TIME_STEP_S) for c in ("nedc", "udds")}
    f = compare_fits(cycles, targets)
    worst = f.groupby(["objective", "ocv"]).deviation_percent.apply(lambda d: d.abs().max())
    n_bound = f.groupby(["objective", "ocv"]).at_bound.first().str.count(",") + 1
    for ocv in ("SOC-dependent Voc", "constant Voc"):
        assert worst[("minimax", ocv)] < worst[("least squares", ocv)]
        assert n_bound[("minimax", ocv)] > n_bound[("least squares", ocv)]
    assert worst.min() > 5.0  # the open question's answer: not within ±5 % everywhere
    flat = evplan.load_vehicle(PAPER_FITS[("least squares", "constant Voc")]).battery
    assert len(set(flat.cell_ocv_v)) == 1
