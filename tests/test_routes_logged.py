"""A logged trip as an OCP route: stops and dwells, limits, grade; optimise end to end."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import pdf_pages

import evplan
from evplan.cli import main
from evplan.cycles.gps import GpsLog
from evplan.errors import InputError
from evplan.routes import (
    load_logged_route,
    load_route,
    read_route_text,
    read_speed_limits,
    route_from_log,
)

sys.path.insert(0, str(Path(__file__).parent))
from gps_trip import OUT, truth

pytestmark = pytest.mark.filterwarnings("ignore::evplan.errors.EvplanWarning")


def _trip():
    """Idle 7 s, drive, rest 12 s, drive, rest 3 s + creep 4 m + rest 5 s, drive, idle 9 s."""
    t, v = [0.0], [0.0]

    def hold(seconds):
        for _ in range(int(seconds)):
            t.append(t[-1] + 1)
            v.append(0.0)

    def drive(top, seconds):
        for k in range(1, int(seconds) + 1):
            t.append(t[-1] + 1)
            v.append(top * np.sin(np.pi * k / seconds) if k < seconds else 0.0)

    hold(7)
    drive(14.0, 60)
    hold(12)
    drive(9.0, 40)
    hold(3)
    drive(2.0, 4)  # creeping a few metres in a queue
    hold(5)
    drive(16.0, 70)
    hold(9)
    t, v = np.array(t), np.array(v)
    d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
    z = 100 + 0.02 * d  # a steady 2 % climb
    return evplan.DriveCycle(name="trip", time_s=t, speed_mps=v, elevation_m=z)


def test_stops_dwells_trimming_and_grade():
    c = _trip()
    r = route_from_log(c)
    lg = r.logged
    assert lg.time_s[0] == 0 and lg.speed_mps[0] == 0 and lg.speed_mps[-1] == 0
    assert lg.duration_s == pytest.approx(c.duration_s - 7 - 9)  # idle before/after gone
    assert r.length_m == pytest.approx(c.total_distance_m)
    d = c.distance_m
    # the first rest, then the two rests 2.5 m apart merged into one with both dwells
    first = d[np.flatnonzero((c.speed_mps == 0) & (np.arange(d.size) > 10))[0]]
    assert len(r.stops) == 2
    assert r.stops[0] == pytest.approx((first, 12.0))
    assert r.stops[1][1] == pytest.approx(3.0 + 5.0)
    # elevations are written to the millimetre
    assert r.net_elevation_change_m == pytest.approx(0.02 * r.length_m, abs=1e-3)
    np.testing.assert_allclose(r.grade_at(np.linspace(1, r.length_m - 1, 50)), 0.02, atol=2e-5)
    # default limits: each stretch's top logged speed rounded up to 10 km/h
    tops = [lim * 3.6 for _, _, lim in r.limits]
    assert tops == pytest.approx([60.0, 40.0, 60.0])  # 50.4 -> 60, 32.4 -> 40, 57.6 -> 60
    # the derived route file reads back as the same route
    assert read_route_text(r.toml, source=r.source) == r


def test_limits_from_a_table_and_from_a_column(tmp_path):
    c = _trip()
    L = c.total_distance_m
    table = tmp_path / "limits.csv"
    table.write_text(f"start_m,end_m,limit_kmh\n0,400,50\n400,{L},70\n")
    r = route_from_log(c, speed_limits=read_speed_limits(table))
    assert [(a, b, round(v * 3.6, 9)) for a, b, v in r.limits] == [
        (0, 400, 50),
        (400, pytest.approx(L), 70),
    ]
    lim = np.where(c.distance_m < 300, 50 / 3.6, 80 / 3.6)
    r2 = route_from_log(GpsLog(c, lim))
    assert [round(v * 3.6, 6) for _, _, v in r2.limits] == [50, 80]
    assert r2.limits[0][1] == pytest.approx(c.distance_m[np.argmax(c.distance_m >= 300)])


def test_a_csv_log_with_a_limit_column(tmp_path):
    t, _, _, z, lat, lon = truth()
    rows = ["time_s,lat,lon,elevation_m,speed_limit_kmh"]
    rows += [
        f"{a},{b:.7f},{c:.7f},{e:.1f},{60 if a < 250 else 90}"
        for a, b, c, e in zip(t, lat, lon, z, strict=True)
    ]
    p = tmp_path / "log.csv"
    p.write_text("\n".join(rows))
    r = load_logged_route(p)
    assert {round(x * 3.6) for _, _, x in r.limits} == {60, 90}


@pytest.mark.parametrize(
    "text, message",
    [
        ("start_m,limit_kmh\n0,50\n", "missing end_m column"),
        (
            "start_m,end_m,limit_kmh\n0,100,abc\n",
            "line 2: value 'abc' in column 'limit_kmh' is not a number",
        ),
        ("start_m,end_m,limit_kmh\n0,300,50\n200,400,60\n", r"limits.csv, line 3: starts at 200 m"),
        ("start_m,end_m,limit_kmh\n0,300,50\n90000,90500,60\n", r"limits.csv, line 3: .*beyond"),
        ("start_m,end_m,limit_kmh\n0,300,-5\n", r"limit_kmh must be in \(0, 250\]"),
    ],
)
def test_bad_limit_tables_are_located(tmp_path, text, message):
    p = tmp_path / "limits.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=message):
        route_from_log(_trip(), speed_limits=read_speed_limits(p))


def test_a_log_that_never_moves_is_refused():
    c = evplan.DriveCycle(name="parked", time_s=np.arange(10.0), speed_mps=np.zeros(10))
    with pytest.raises(InputError, match="never moves"):
        route_from_log(c)


def test_cli_refuses_speed_limits_without_a_log(tmp_path, capsys):
    args = [
        "optimize",
        "--vehicle",
        "nissan_leaf_30kwh",
        "--route",
        "flat_town",
        "--trip-time-s",
        "400",
        "--speed-limits",
        "x.csv",
        "--out",
        str(tmp_path / "o"),
    ]
    assert main(args) == 2
    assert (
        "--speed-limits: a speed-limit table applies to a route given as a GPX"
        in capsys.readouterr().err
    )


@pytest.mark.slow
def test_optimize_a_logged_gpx_trip_from_the_cli(tmp_path, capsys):
    """The packaged commute: same stops, same trip time, against the logged drive."""
    out = tmp_path / "commute"
    args = [
        "optimize",
        "--vehicle",
        "nissan_leaf_30kwh",
        "--route",
        str(OUT),
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(args) == 0
    s = json.loads((out / "summary.json").read_text())
    route = load_route(out / "route.toml")  # written, and a valid route file
    logged = load_logged_route(OUT).logged
    assert s["baseline"] == "logged drive" and s["mode"] == "route"
    assert s["duration_s"] <= logged.duration_s + 1e-6
    assert 0 < s["saving_percent"] < 60 and abs(s["mismatch_percent"]) < 0.5
    assert s["soc_drop"] >= s["bounds"]["same_stops_soc_drop"]
    # the logged baseline is close to the noise-free truth it was made from (GPS noise
    # inflates it a little); the saving is not an artefact of the noise
    t, v, _, z, _, _ = truth()
    veh = evplan.load_vehicle("nissan_leaf_30kwh")
    true_drop = evplan.simulate(
        veh, evplan.DriveCycle(name="truth", time_s=t, speed_mps=v, elevation_m=z)
    ).summary["soc_drop"]
    assert s["baseline_soc_drop"] == pytest.approx(true_drop, rel=0.05)
    assert s["soc_drop"] < 0.9 * true_drop
    # the optimum stands still at every logged stop, for its dwell
    ts = __import__("pandas").read_csv(out / "timeseries.csv")
    for x, dwell in route.stops:
        at = np.abs(ts.distance_m - x) < 0.5
        rest = ts.time_s[at & (ts.speed_mps < 1e-3)]
        assert rest.max() - rest.min() >= dwell - 1e-3
    pages = pdf_pages(out / "eco_driving.pdf")
    assert pages[0].startswith("Eco-driving: ") and "Reference: logged drive" in pages[0]
    assert f"SOC drop {s['baseline_soc_drop'] * 100:.4f} %-pt" in pages[0]
    assert "logged drive" in pages[1]  # the distance page draws the logged drive


def test_a_speed_log_without_positions_is_a_route_too(tmp_path):
    c = _trip()
    p = tmp_path / "speeds.csv"
    rows = ["time_s,speed_mps,elevation_m"]
    cols = zip(c.time_s, c.speed_mps, c.elevation_m, strict=True)
    rows += [f"{float(t)!r},{float(v)!r},{float(z)!r}" for t, v, z in cols]
    p.write_text("\n".join(rows))
    r = load_logged_route(p)
    ref = route_from_log(evplan.load_cycle(str(p)), source=str(p))
    assert r == ref and len(r.stops) == 2
    assert r.logged.duration_s == pytest.approx(ref.logged.duration_s)
