"""Traffic lights: the route format, the signal arithmetic, the window choice, baselines."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from conftest import pdf_pages

import evplan
from evplan.cli import main
from evplan.driving.rules import reference_drive, stop_at_red_drive
from evplan.errors import InputError
from evplan.ocp.lights import (
    _reachable,
    candidate_windows,
    optimize_lights,
    window_sequences,
)
from evplan.routes import Route, TrafficLight, crossings, load_route, read_route_text
from evplan.units import kmh_to_mps

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")
HEAD = """
[route]
name = "t"
length_m = 2000.0
[[stop]]
position_m = 1000.0
dwell_s = 5.0
"""


def _light(**kw) -> str:
    entry = {"position_m": 500.0, "green_s": 20.0, "amber_s": 3.0, "red_s": 17.0} | kw
    return HEAD + "[[light]]\n" + "\n".join(f"{k} = {v!r}" for k, v in entry.items())


# ------------------------------------------------------------------ format
def test_three_light_example_is_packaged():
    r = load_route("three_lights")
    assert len(r.lights) == 3 and r.synthetic
    assert [lt.position_m for lt in r.lights] == sorted(lt.position_m for lt in r.lights)
    assert "green 30 s" in r.describe()


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"cycle_s": 45.0}, "cycle_s (45) must equal green_s + amber_s + red_s (40)"),
        ({"position_m": 1000.5}, "within 1 m of the stop sign at 1000 m"),
        ({"position_m": 2000.0}, "must lie inside the route"),
        ({"green_s": 0.0}, "green_s must be positive"),
        ({"red_s": -1.0}, "red_s must not be negative"),
        ({"grene_s": 3.0}, "Did you mean 'green_s'"),
    ],
)
def test_bad_lights_are_located(kw, message):
    with pytest.raises(InputError) as err:
        read_route_text(_light(**kw), "r.toml")
    assert message in str(err.value) and "[[light]] #1" in str(err.value)
    assert "r.toml" in str(err.value)


def test_unsorted_lights_are_refused():
    text = _light() + "\n[[light]]\nposition_m = 300.0\ngreen_s = 10.0\nred_s = 10.0\n"
    with pytest.raises(InputError, match=r"\[\[light\]\] #2.*must be sorted"):
        read_route_text(text, "r.toml")


# ------------------------------------------------------------------ signal arithmetic
def test_signal_phases_windows_and_next_green():
    lt = TrafficLight(position_m=100.0, green_s=20.0, amber_s=3.0, red_s=17.0, offset_s=7.0)
    assert lt.cycle_s == 40.0
    assert list(lt.is_green([6.9, 7.0, 26.9, 27.0, 46.9, 47.0])) == [
        False,
        True,
        True,
        False,
        False,
        True,
    ]
    assert lt.next_green_s(30.0) == 47.0 and lt.next_green_s(10.0) == 10.0
    assert lt.green_at(50.0) == (47.0, 67.0)
    # windows with a 1-s margin that overlap [0, 100], clipped
    assert lt.green_windows(0.0, 100.0, 1.0) == [(8.0, 26.0), (48.0, 66.0), (88.0, 100.0)]
    assert lt.green_windows(27.0, 47.5, 1.0) == []


def test_window_sequences_drop_unreachable_combinations():
    windows = [[(10.0, 20.0), (50.0, 60.0)], [(15.0, 25.0), (40.0, 45.0), (70.0, 80.0)]]
    # 30 s at least from light 1 to light 2
    seqs, cut = window_sequences(windows, np.array([5.0, 35.0]))
    assert seqs == [(0, 1), (0, 2), (1, 2)] and not cut
    # carrying only the 1 partial sequence nearest t* = (55, 72) per light: window 2 at
    # light 1, then of its reachable windows the one holding 72 s
    seqs, cut = window_sequences(windows, np.array([5.0, 35.0]), np.array([55.0, 72.0]), keep=1)
    assert seqs == [(1, 2)] and cut


def test_many_lights_do_not_blow_up_the_window_search():
    windows = [[(60.0 * j + 1, 60.0 * j + 29) for j in range(40)] for _ in range(12)]
    t_fast = np.arange(12) * 20.0
    seqs, cut = window_sequences(windows, t_fast, t_fast + 100.0, keep=50)
    assert cut and 0 < len(seqs) <= 50  # 40**12 combinations without the cut


def test_candidate_windows_cover_the_drive_at_the_limit():
    r = load_route("three_lights")
    windows, t_fast = candidate_windows(r, 300.0)
    limit_drive = reference_drive(r)
    t_ref = crossings(limit_drive, r.lights)["passing_time_s"].to_numpy()
    assert np.all(t_fast <= t_ref + 1e-9)  # comfort accelerations are above the driver's
    for w, t0 in zip(windows, t_fast, strict=True):
        assert all(lo >= t0 - 1e-9 and hi <= 300.0 for lo, hi in w)


def test_always_green_light_is_never_a_stop():
    r = read_route_text(
        HEAD + "[[light]]\nposition_m = 500.0\ngreen_s = 60.0\namber_s = 0.0\nred_s = 0.0\n",
        "r.toml",
    )
    cyc, stops = stop_at_red_drive(r)
    assert stops == 0
    np.testing.assert_allclose(cyc.speed_mps, reference_drive(r).speed_mps)


def test_stop_at_red_driver_waits_for_green():
    r = load_route("three_lights")
    cyc, stops = stop_at_red_drive(r)
    c = crossings(cyc, r.lights)
    assert stops == int(c["stopped"].sum()) >= 1
    assert c["green"].all()  # it leaves each light on green
    for lt, t in zip(r.lights, c["passing_time_s"], strict=True):
        if c.set_index("light").loc[lt.label(), "stopped"]:
            assert t == pytest.approx(lt.green_at(t)[0], abs=1e-6)  # left at the onset


# ------------------------------------------------------------------ the optimum
@pytest.fixture(scope="module")
def three_lights_300():
    return optimize_lights(LEAF, load_route("three_lights"), 300.0)


def test_optimum_passes_every_light_on_green_within_the_margins(three_lights_300):
    res = three_lights_300
    assert res.success
    sim = res.optimum.simulation
    assert sim.summary["duration_s"] <= 300.0 + 1e-6
    c = crossings(sim.cycle, res.route.lights)
    assert c["green"].all() and not c["stopped"].any()
    for lt, t in zip(res.route.lights, c["passing_time_s"], strict=True):
        lo, hi = lt.green_at(t)
        assert lo + res.margin_s - 1e-6 <= t <= hi - res.margin_s + 1e-6
    assert abs(res.optimum.mismatch_percent) < 0.5
    assert 0 <= sim.summary["min_soc"] <= sim.summary["max_soc"] <= 1


def test_optimum_beats_both_baselines_which_must_stop(three_lights_300):
    s = three_lights_300.summary()
    assert s["stop_at_red_stops"] >= 1 and s["lights_blind_stops"] >= 1
    assert s["optimal_red_light_stops"] == 0
    assert s["saving_vs_stop_at_red_percent"] > 5
    assert s["saving_vs_lights_blind_percent"] > 1
    # the lights-blind drive is the eco optimum of a route with stops, so its stops are
    # at lights and it leaves each on green
    blind = three_lights_300.blind.as_cycle()
    c = crossings(blind, three_lights_300.route.lights)
    assert int(c["stopped"].sum()) == s["lights_blind_stops"]


def test_lights_blind_and_lights_optima_agree_where_the_blind_plan_meets_green():
    """Two independent computations: at 400 s the lights-blind optimum happens to pass
    every light on green, so the windowed NLP must find the same drop."""
    r = load_route("three_lights")
    res = optimize_lights(LEAF, r, 400.0)
    assert res.blind_stops == 0
    assert res.optimum.resimulated_soc_drop == pytest.approx(
        res.blind.resimulated_soc_drop, rel=1e-3
    )


def test_impossible_trip_time_is_reported_infeasible(tmp_path, capsys):
    out = tmp_path / "lights"
    code = main(
        [
            "optimize",
            "--vehicle",
            "nissan_leaf_30kwh",
            "--route",
            "three_lights",
            "--trip-time-s",
            "250",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 1
    assert "no green window sequence fits" in capsys.readouterr().err
    doc = json.loads((out / "summary.json").read_text())
    assert doc["success"] is False and doc["soc_drop"] is None
    assert not (out / "profile.csv").exists()


def test_cli_writes_the_lights_report(tmp_path, capsys):
    out = tmp_path / "lights"
    assert (
        main(
            [
                "optimize",
                "--vehicle",
                "nissan_leaf_30kwh",
                "--route",
                "three_lights",
                "--trip-time-s",
                "300",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "passed at" in text and "saves" in text
    doc = json.loads((out / "summary.json").read_text())
    assert 1 <= doc["window_sequences_solved"] <= doc["window_sequences_feasible"]
    rows = (out / "windows.csv").read_text().strip().splitlines()[1:]
    assert doc["window_search_nlp_solves"] == len(rows) >= doc["window_sequences_solved"]
    pages = pdf_pages(out / "traffic_lights.pdf")
    assert len(pages) == 5
    assert pages[0].startswith("Eco-driving through traffic lights: three_lights")
    saving = f"{doc['saving_vs_stop_at_red_percent']:.1f} % against the rule driver"
    assert saving in pages[0]
    assert all(name in pages[1] for name in ("Main St", "Station Rd", "Park Ave"))


@pytest.mark.slow
@pytest.mark.parametrize("trip_time_s", [400.0, 520.0])
def test_nearest_windows_choice_equals_full_enumeration(trip_time_s):
    """The cut to the sequences nearest the lights-blind optimum loses nothing here: the
    best of the nearest 3 is the best of all (11 and 32 feasible sequences)."""
    r = load_route("three_lights")
    few = optimize_lights(
        LEAF, r, trip_time_s, max_sequences=3, baselines=False, window_search="nearest"
    )
    every = optimize_lights(
        LEAF, r, trip_time_s, max_sequences=200, baselines=False, window_search="nearest"
    )
    assert len(every.candidates) == every.n_sequences > 3
    assert few.windows == every.windows
    drops = every.candidates["soc_drop"].dropna()
    assert few.optimum.resimulated_soc_drop == pytest.approx(drops.min(), rel=1e-9)


def red_wave(n_lights: int, spacing_m: float = 500.0) -> Route:
    """Lights every ``spacing_m`` whose green ends 2 s before a driver at the 50 km/h
    limit arrives: the lights-blind optimum meets red nearly everywhere."""
    v = kmh_to_mps(50.0)
    text = [
        "[route]",
        'name = "red_wave"',
        f"length_m = {spacing_m * (n_lights + 1)}",
        "default_speed_limit_kmh = 50.0",
    ]
    for i in range(1, n_lights + 1):
        t_arrive = spacing_m * i / v + v / 4  # at the limit after 2 m/s² from rest
        text += [
            "[[light]]",
            f"position_m = {spacing_m * i}",
            "green_s = 30.0",
            "amber_s = 3.0",
            "red_s = 37.0",
            f"offset_s = {t_arrive - 32.0:.1f}",
        ]
    return read_route_text("\n".join(text), "red_wave")


def test_a_lights_blind_replan_of_the_dwells_only_is_warm_started_to_the_same_drive(
    monkeypatch,
):
    """Two computations agree: the lights-blind drive re-plans with the same stops and
    new dwells warm-started from the last plan (the drive's time budget is the same), and
    its last plan equals a cold solve of the same stops and dwells."""
    import evplan.ocp.lights as lights_mod
    from evplan.ocp.road import optimize_route

    calls = []
    real = lights_mod._route_optimum

    def spy(vehicle, route, trip_time_s, *args):
        res, sol = real(vehicle, route, trip_time_s, *args)
        calls.append((route, trip_time_s, args[-1] is not None, res))
        return res, sol

    monkeypatch.setattr(lights_mod, "_route_optimum", spy)
    res, n_stops = lights_mod.lights_blind_drive(LEAF, red_wave(3), 330.0)
    assert res.success and n_stops >= 1
    assert any(warm for _, _, warm, _ in calls)  # a dwell-only re-plan was warm-started
    for (r0, _, _, _), (r1, _, warm, _) in itertools.pairwise(calls):
        same_stops = [x for x, _ in r0.stops] == [x for x, _ in r1.stops]
        assert warm == same_stops
    route, limit, _, last = calls[-1]
    cold = optimize_route(LEAF, route, limit, baseline=False)
    assert last is res
    assert res.resimulated_soc_drop == pytest.approx(cold.resimulated_soc_drop, rel=1e-6)
    assert res.duration_s == pytest.approx(cold.duration_s, rel=1e-6)


def test_reachability_of_fixed_windows_is_exact():
    """Passing times with t_{i+1} - t_i >= travel_i fit windows iff the forward pass of
    earliest times stays inside them (free lights only carry the travel time)."""
    windows = [[(0.0, 10.0), (50.0, 60.0)], [(20.0, 30.0), (70.0, 80.0)], [(40.0, 45.0)]]
    travel = np.array([15.0, 15.0])
    assert _reachable((0, 0, 0), windows, travel)  # 0 -> 15..30 -> 40
    assert not _reachable((1, 0, None), windows, travel)  # 50 + 15 > 30
    assert _reachable((1, 1, None), windows, travel)
    assert not _reachable((None, 1, 0), windows, travel)  # 70 + 15 > 45
    assert _reachable((0, None, 0), windows, np.array([20.0, 25.0]))  # 0 + 45 = 45
    assert not _reachable((0, None, 0), windows, np.array([20.0, 25.0 + 1e-9]))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("route", "trip_time_s"),
    [("three_lights", 520.0), ("three_lights", 600.0), ("red_wave", 460.0)],
)
def test_branch_and_bound_finds_the_best_of_all_window_sequences(route, trip_time_s):
    """The best-first search's plan is the best of every feasible sequence solved one by
    one (32, 54 and 35 sequences), with fewer NLP solves than sequences."""
    r = red_wave(4) if route == "red_wave" else load_route(route)
    bound = optimize_lights(LEAF, r, trip_time_s, baselines=False)
    every = optimize_lights(
        LEAF, r, trip_time_s, max_sequences=200, baselines=False, window_search="nearest"
    )
    assert len(every.candidates) == every.n_sequences == bound.n_sequences
    assert bound.success and "proved" in bound.method
    assert len(bound.candidates) < every.n_sequences
    best_of_all = every.candidates["soc_drop"].min()
    assert bound.optimum.resimulated_soc_drop <= best_of_all * (1 + 1e-6)
    assert all(crossings(bound.as_cycle(), r.lights)["green"])


@pytest.mark.parametrize("route", ["three_lights", "red_wave"])
def test_the_fastest_drive_on_green_bounds_the_limits_with_a_window_sequence(route):
    """The bound an infeasible limit is told (it said only "no green window sequence
    fits"): just below it no window sequence is reachable, just above it one is, by the
    same reachability the window search uses (two computations agreeing)."""
    from evplan.ocp.lights import fastest_on_green_s

    r = red_wave(4) if route == "red_wave" else load_route(route)
    t = fastest_on_green_s(r)
    assert np.isfinite(t)
    for limit, fits in ((t - 0.5, False), (t + 0.5, True)):
        windows, t_fast = candidate_windows(r, limit)
        seqs, _ = window_sequences([list(w) for w in windows], t_fast)
        assert bool(seqs) == fits, (limit, len(seqs))
    res = optimize_lights(LEAF, r, t - 1.0, baselines=False)
    assert not res.success and f"at least {np.ceil(t):.0f} s" in res.optimum.message
