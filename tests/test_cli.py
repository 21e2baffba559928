"""The command line, run in-process through ``evplan.cli.main``."""

from __future__ import annotations

import json

import pandas as pd
import pytest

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
