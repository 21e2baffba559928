"""The command line, run in-process through ``evplan.cli.main``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from conftest import pdf_pages

import evplan
from evplan.cli import main
from evplan.cycles import available
from evplan.model import available_vehicles


def test_vehicles_and_cycles_list_one_name_per_line(capsys):
    assert main(["vehicles", "list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == available_vehicles()
    assert main(["cycles", "list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == available()


def test_show_commands(capsys):
    assert main(["vehicles", "show", "nissan_leaf_30kwh"]) == 0
    out = capsys.readouterr().out
    assert "mass_kg" in out and "FASTSim" in out
    assert main(["cycles", "show", "nrel_class3_surrogate"]) == 0
    assert "surrogate" in capsys.readouterr().out.lower()


def test_simulate_writes_timeseries_and_summary(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        main(["simulate", "--vehicle", "nissan_leaf_30kwh", "--cycle", "udds", "--out", str(out)])
        == 0
    )
    ts = pd.read_csv(out / "timeseries.csv")
    assert {"time_s", "speed_mps", "battery_power_w", "battery_current_a", "soc"} <= set(ts)
    doc = json.loads((out / "summary.json").read_text())
    assert doc["summary"]["final_soc"] == pytest.approx(ts["soc"].iloc[-1])
    assert doc["audit"]["closure_relative_error"] < 1e-6
    assert "Wh/km" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "--vehicle", "nissan_leaf", "--cycle", "udds"],
        ["simulate", "--vehicle", "nissan_leaf_30kwh", "--cycle", "nope"],
        ["simulate", "--vehicle", "nissan_leaf_30kwh", "--cycle", "BAD"],
        ["simulate", "--vehicle", "nissan_leaf_30kwh", "--cycle", "udds", "--initial-soc", "1.5"],
    ],
)
def test_bad_input_one_line_error_nothing_written(tmp_path, capsys, args):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,speed_mps\n0,0\n1,-4\n", encoding="utf-8")
    args = [str(bad) if a == "BAD" else a for a in args]
    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("evplan: error: ") and err.count("\n") == 1
    assert "Traceback" not in err
    assert not out.exists()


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


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_cli_optimize_writes_the_contract(tmp_path):
    """The files of an optimize run agree with each other and with an independent
    simulation: the profile re-simulates to the summary's SOC drop, the baseline is the
    cycle, the saving is their ratio, and the PDF says so."""
    out = tmp_path / "opt"
    argv = ["optimize", "--vehicle", "nissan_leaf_30kwh", "--cycle", "nedc", "--out", str(out)]
    assert main(argv) == 0
    leaf, nedc = evplan.load_vehicle("nissan_leaf_30kwh"), evplan.load_cycle("nedc")
    prof = evplan.load_cycle(str(out / "profile.csv"))
    assert prof.duration_s == pytest.approx(nedc.duration_s)
    assert prof.total_distance_m == pytest.approx(nedc.total_distance_m, rel=1e-6)
    s = json.loads((out / "summary.json").read_text())
    assert s["success"] and s["mode"] == "same-schedule"
    assert s["soc_drop"] == pytest.approx(evplan.simulate(leaf, prof).summary["soc_drop"], rel=1e-9)
    assert s["baseline_soc_drop"] == pytest.approx(evplan.simulate(leaf, nedc).summary["soc_drop"])
    saving = 100 * (s["baseline_soc_drop"] - s["soc_drop"]) / s["baseline_soc_drop"]
    assert s["saving_percent"] == pytest.approx(saving) and saving > 0
    assert abs(s["mismatch_percent"]) < 0.5
    pages = pdf_pages(out / "eco_driving.pdf")
    assert len(pages) == 3 and all(f"page {i + 1}/3" in p for i, p in enumerate(pages))
    assert pages[0].startswith("Eco-driving: nedc (same-schedule)")
    assert f"{s['soc_drop'] * 100:.3f}" in pages[0]  # the headline figure is the summary's


@pytest.mark.slow
def test_example_script_runs(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "eco_driving.py"), str(tmp_path / "eco")],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    assert "NEDC saving" in proc.stdout
