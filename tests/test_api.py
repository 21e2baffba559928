"""The library and the CLI give the same answer to the same question (evplan.ocp.api, the
top-level entry points): every CLI form of optimize, pareto, replan and range against the
library call, summary.json field by field (solver timings excepted)."""

from __future__ import annotations

import json
import warnings
from importlib import resources

import pytest

import evplan
from evplan.cli import main
from evplan.errors import EvplanWarning
from evplan.io import to_json
from evplan.ocp import Disturbance, LightsResult

GPX = str(resources.files("evplan.cycles") / "data" / "gps" / "sample_commute.gpx")

#: Wall-clock figures: the only fields allowed to differ between two runs.
TIMINGS = {
    "solve_time_s",
    "build_time_s",
    "solve_time_median_s",
    "solve_time_max_s",
    "solve_time_p95_s",
}


def _strip(doc):
    """The summary without wall-clock figures, as JSON would read it back."""
    if isinstance(doc, dict):
        return {k: _strip(v) for k, v in doc.items() if k not in TIMINGS}
    if isinstance(doc, list):
        return [_strip(v) for v in doc]
    return doc


def _cli_summary(tmp_path, argv) -> dict:
    out = tmp_path / "cli"
    quiet = ["--quiet"] if argv[0] in ("optimize", "pareto", "replan") else []
    assert main([*argv, "--out", str(out), *quiet]) == 0
    return json.loads((out / "summary.json").read_text())


def _lib_summary(result) -> dict:
    return json.loads(to_json(result.summary()))


def _same(a: dict, b: dict) -> None:
    a, b = _strip(a), _strip(b)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k] == b[k], k


LEAF = "nissan_leaf_30kwh"

OPTIMIZE_FORMS = [
    (["--cycle", "udds"], {"cycle": "udds"}),
    (
        ["--cycle", "nedc", "--mode", "same-stops", "--trip-time-s", "1250"],
        {"cycle": "nedc", "mode": "same-stops", "trip_time_s": 1250},
    ),
    (
        ["--route", "hilly_commute", "--trip-time-s", "600"],
        {"route": "hilly_commute", "trip_time_s": 600},
    ),
    (
        ["--route", "three_lights", "--trip-time-s", "300"],
        {"route": "three_lights", "trip_time_s": 300},
    ),
    (["--route", GPX], {"route": GPX}),
    (
        ["--cycle", "udds", "--max-jerk-mps3", "0", "--comfort-weight", "0.5"],
        {"cycle": "udds", "comfort": evplan.Comfort(max_jerk_mps3=None, weight=0.5)},
    ),
]


@pytest.mark.slow
@pytest.mark.parametrize(("argv", "kwargs"), OPTIMIZE_FORMS, ids=lambda x: str(x)[:40])
def test_optimize_cli_equals_library(tmp_path, argv, kwargs):
    cli = _cli_summary(tmp_path, ["optimize", "--vehicle", LEAF, *argv])
    with warnings.catch_warnings():  # the logged sample's elevation cleaning is reported
        warnings.simplefilter("ignore", EvplanWarning)
        lib = evplan.optimize(LEAF, **kwargs)
    _same(cli, _lib_summary(lib))
    assert cli["success"]


@pytest.mark.slow
def test_pareto_cli_equals_library(tmp_path):
    cli = _cli_summary(
        tmp_path, ["pareto", "--vehicle", LEAF, "--cycle", "nedc", "--trip-times-s", "1100,1300"]
    )
    lib = evplan.pareto(LEAF, "nedc", [1100, 1300])
    _same(cli, _lib_summary(lib))
    assert [p["trip_time_limit_s"] for p in cli["points"]] == [1100, 1300]


@pytest.mark.slow
def test_replan_cli_equals_library(tmp_path):
    argv = ["replan", "--route", "three_lights", "--trip-time-s", "300", "--gust", "30,60,8"]
    cli = _cli_summary(tmp_path, argv)
    lib = evplan.replan(LEAF, "three_lights", 300, disturbances=[Disturbance("gust", 30, 60, 8)])
    _same(cli, _lib_summary(lib))


def test_range_cli_equals_library(tmp_path):
    cli = _cli_summary(tmp_path, ["range", "--vehicle", LEAF, "--cycle", "udds"])
    lib = evplan.estimate_range(evplan.load_vehicle(LEAF), evplan.load_cycle("udds"))
    doc = json.loads(to_json({**lib.summary(), "run": lib.run.to_json_dict()}))
    _same(cli, doc)


def test_simulate_cli_equals_library(tmp_path):
    cli = _cli_summary(tmp_path, ["simulate", "--vehicle", LEAF, "--cycle", "us06"])
    lib = evplan.simulate(evplan.load_vehicle(LEAF), evplan.load_cycle("us06"))
    _same(cli, json.loads(to_json(lib.to_json_dict())))


def test_top_level_entry_points_exist_and_load_lazily():
    for name in ("optimize", "pareto", "replan", "estimate_range", "simulate", "sweep"):
        assert callable(getattr(evplan, name))
    assert set(evplan.__all__) == {*evplan._EXPORTS, "__version__"}
    with pytest.raises(AttributeError):
        evplan.no_such_thing  # noqa: B018


@pytest.mark.parametrize(
    ("kwargs", "source"),
    [
        ({"cycle": "udds", "route": "three_lights"}, "cycle"),
        ({}, "cycle"),
        ({"cycle": "udds", "mode": "fast"}, "mode"),
        ({"route": "three_lights"}, "trip_time_s"),
        ({"route": "three_lights", "trip_time_s": 300, "mode": "same-stops"}, "mode"),
        ({"cycle": "udds", "trip_time_s": -3}, "trip_time_s"),
        ({"cycle": "udds", "trip_time_s": float("inf")}, "trip_time_s"),
        ({"cycle": "udds", "speed_limits": "x.csv"}, "speed_limits"),
        ({"cycle": 3}, "cycle"),
        ({"route": ["a"], "trip_time_s": 300}, "route"),
        ({"cycle": "udds", "comfort": {"weight": 1}}, "comfort"),
        ({"cycle": "udds", "solver": "snopt"}, "solver"),
    ],
)
def test_optimize_refuses_bad_arguments_by_name(kwargs, source):
    with pytest.raises(evplan.InputError) as exc:
        evplan.optimize(LEAF, **kwargs)
    assert exc.value.source == source


@pytest.mark.slow
def test_a_lights_route_through_the_library_passes_on_green():
    """Was: evplan.ocp.optimize on a lights route returned the lights-blind optimum."""
    res = evplan.optimize(LEAF, route="three_lights", trip_time_s=300)
    assert isinstance(res, LightsResult) and res.success
    c = res.crossings().query("drive == 'optimal'")
    assert c["green"].all() and len(c) == 3
