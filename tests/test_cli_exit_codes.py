"""The README's exit-code table is true for every command: each command's failure paths
give the documented code, one located line, and exactly the documented files."""

from __future__ import annotations

import json

import pytest
from conftest import make_vehicle

from evplan.cli import main
from evplan.model.params import vehicle_to_toml


def _files(folder) -> list[str]:
    if not folder.exists():
        return []
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))


def _run(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    errors = [ln for ln in err if ln.startswith("evplan: error:")]
    return code, errors, err


@pytest.fixture
def weak_battery(tmp_path):
    """A vehicle whose battery cannot deliver US06's power (Voc²/4R)."""
    veh = make_vehicle(**{"battery.cell_resistance_ohm": 0.45, "battery.cells_in_parallel": 1})
    path = tmp_path / "weak.toml"
    path.write_text(vehicle_to_toml(veh))
    return str(path)


@pytest.fixture
def tight_battery(tmp_path):
    """A vehicle whose SOC window is far too small for any trip."""
    veh = make_vehicle(**{"battery.initial_soc": 0.0525, "battery.min_soc": 0.05})
    path = tmp_path / "tight.toml"
    path.write_text(vehicle_to_toml(veh))
    return str(path)


LEAF = ["--vehicle", "nissan_leaf_30kwh"]

BAD_INPUT = [
    ["simulate", *LEAF, "--cycle", "nope"],
    ["range", *LEAF, "--cycle", "udds", "--initial-soc", "2"],
    ["optimize", *LEAF, "--cycle", "udds", "--trip-time-s", "-1"],
    ["optimize", *LEAF, "--route", "three_lights"],
    # the closed loop's HVAC is the thermostat: a cabin band is refused with the reason
    [
        "replan",
        "--vehicle",
        "fastsim_chevrolet_bolt_ev_2020_thermal",
        "--route",
        "three_lights",
        "--trip-time-s",
        "300",
        "--cabin-band-k",
        "2",
    ],
    ["pareto", *LEAF, "--cycle", "udds", "--points", "1"],
    ["reproduce", "--nrel-class3", "missing.csv"],
    ["calibrate", "--parameters", "body.mass_kg,body.mass_kg"],
    ["cycles", "show", "nope"],
    ["vehicles", "show", "nope"],
    ["routes", "show", "nope"],
    ["sweep", "missing.toml"],
    ["trip", *LEAF, "--route", "hilly_commute", "--max-charge-soc", "0.05"],
    ["trip", "--vehicle", "urazel_keskin_calibrated", "--route", "long_highway"],
]


@pytest.mark.parametrize("argv", BAD_INPUT, ids=lambda a: " ".join(a[:2]))
def test_bad_input_is_exit_2_one_line_nothing_written(tmp_path, capsys, argv):
    out = tmp_path / "out"
    code, errors, _ = _run(
        [*argv, "--out", str(out)] if argv[0] not in ("cycles", "vehicles", "routes") else argv,
        capsys,
    )
    assert code == 2 and len(errors) == 1
    assert _files(out) == []


def test_simulate_beyond_the_battery_is_exit_1_nothing_written(tmp_path, capsys, weak_battery):
    out = tmp_path / "out"
    code, errors, _ = _run(
        ["simulate", "--vehicle", weak_battery, "--cycle", "us06", "--out", str(out)], capsys
    )
    assert code == 1 and len(errors) == 1 and "Voc²/4R" in errors[0]
    assert _files(out) == []


def test_range_that_never_depletes_is_exit_1_nothing_written(tmp_path, capsys):
    trace = tmp_path / "down.csv"
    rows = ["time_s,speed_mps,grade"] + [
        f"{t},{min(t, 300 - t, 10) if 0 < t < 300 else 0},-0.08" for t in range(301)
    ]
    trace.write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    code, errors, _ = _run(["range", *LEAF, "--cycle", str(trace), "--out", str(out)], capsys)
    assert code == 1 and len(errors) == 1 and "never depletes" in errors[0]
    assert _files(out) == []


@pytest.mark.slow
@pytest.mark.parametrize(
    ("argv", "files"),
    [
        (["optimize", *LEAF, "--route", "flat_town", "--trip-time-s", "120"], ["summary.json"]),
        (["optimize", *LEAF, "--route", "three_lights", "--trip-time-s", "150"], ["summary.json"]),
        (["replan", "--route", "three_lights", "--trip-time-s", "100"], ["summary.json"]),
        (
            ["pareto", *LEAF, "--cycle", "udds", "--trip-times-s", "500"],
            ["pareto.csv", "summary.json"],
        ),
    ],
    ids=lambda a: " ".join(a[:3]) if isinstance(a, list) and a and a[0] != "summary.json" else "",
)
def test_an_infeasible_plan_is_exit_1_with_its_documented_files(tmp_path, capsys, argv, files):
    out = tmp_path / "out"
    code, errors, _ = _run([*argv, "--out", str(out), "--quiet"], capsys)
    assert code == 1 and len(errors) == 1 and "infeasible" in errors[0]
    assert _files(out) == files
    doc = json.loads((out / "summary.json").read_text())
    assert doc["success"] is False


def test_a_battery_too_small_for_the_trip_is_exit_1_at_once(tmp_path, capsys, tight_battery):
    """Known from a physical bound, before any solve (was: minutes, then exit 2)."""
    out = tmp_path / "out"
    argv = ["optimize", "--vehicle", tight_battery, "--cycle", "udds", "--out", str(out)]
    code, errors, _ = _run([*argv, "--quiet"], capsys)
    assert code == 1 and "the battery holds 0.250 %-pt" in errors[0]
    doc = json.loads((out / "summary.json").read_text())
    assert doc["iterations"] == 0 and doc["failure"] == "infeasible"


def test_a_study_of_which_nothing_could_be_computed_is_exit_1(tmp_path, capsys, weak_battery):
    study = tmp_path / "s.toml"
    study.write_text(f'[study]\nvehicles = ["{weak_battery}"]\ncycles = ["us06"]\n')
    out = tmp_path / "out"
    code, _, err = _run(["sweep", str(study), "--out", str(out), "--quiet"], capsys)
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 2 and "Voc²/4R" in rows[1]
    assert code == 1 and any("1 cases failed" in ln for ln in err)
