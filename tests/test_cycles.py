"""Drive cycles: packaged data against published figures, derived quantities, readers."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from conftest import make_vehicle

import evplan
from evplan.cycles import (
    NREL_CLASS3_TARGETS,
    DriveCycle,
    SynthesisTargets,
    available,
    concat,
    load,
    load_cycle,
    manifest,
    packaged_path,
    read_csv,
    synthesize,
)
from evplan.cycles.io import sha256
from evplan.errors import EvplanWarning, InputError
from evplan.units import kmh_to_mps, mph_to_mps

PACKAGED = available()


@pytest.mark.parametrize("name", PACKAGED)
def test_manifest_hash_matches_file(name):
    assert sha256(packaged_path(name)) == manifest()[name]["sha256"]


@pytest.mark.parametrize("name", PACKAGED)
def test_packaged_cycle_matches_published_figures(name):
    entry = manifest()[name]
    tol = entry["tolerance_percent"] / 100
    s = load(name).stats()
    assert s.duration_s == pytest.approx(entry["published_duration_s"], rel=tol)
    assert s.distance_m == pytest.approx(entry["published_distance_m"], rel=tol)
    if "published_max_speed_kmh" in entry:
        assert s.max_speed_mps * 3.6 == pytest.approx(entry["published_max_speed_kmh"], rel=tol)


def test_surrogate_is_labelled_and_is_the_synthesiser_output():
    c = load("nrel_class3_surrogate")
    assert c.surrogate and "SURROGATE" in manifest()["nrel_class3_surrogate"]["title"]
    fresh = synthesize(NREL_CLASS3_TARGETS)
    # file holds km/h with 4 decimals
    np.testing.assert_allclose(c.speed_mps, fresh.speed_mps, atol=kmh_to_mps(5.1e-5))
    for name in set(PACKAGED) - {"nrel_class3_surrogate"}:
        assert not load(name).surrogate


def test_udds_structure():
    s = load("udds").stats()
    assert s.stops == 17 and s.microtrips == 17
    assert s.idle_fraction == pytest.approx(0.176, abs=0.001)  # SOURCES.md: 17.6 %
    nedc = load("nedc").stats()
    assert nedc.idle_fraction == pytest.approx(280 / 1180, abs=1e-3)  # R83: 280 s idling


def test_distance_is_trapezoidal_and_acceleration_backward_difference():
    c = DriveCycle(name="t", time_s=[0, 1, 3, 4], speed_mps=[0.0, 2.0, 2.0, 0.0])
    np.testing.assert_allclose(c.distance_m, [0.0, 1.0, 5.0, 6.0])
    np.testing.assert_allclose(c.acceleration_mps2, [0.0, 2.0, 0.0, -2.0])
    np.testing.assert_allclose(c.interval_speed_mps, [1.0, 2.0, 1.0])


def test_concat_and_repeat_add_durations_and_distances():
    u = load("udds")
    uu = u.repeat(2)
    assert uu.duration_s == 2 * u.duration_s
    assert uu.total_distance_m == pytest.approx(2 * u.total_distance_m, rel=1e-12)
    mixed = concat([u, load("nedc")])
    assert mixed.duration_s == u.duration_s + 1180
    moving = DriveCycle(name="m", time_s=[0, 1], speed_mps=[0.0, 3.0])
    with pytest.raises(InputError, match="speeds must agree"):
        concat([moving, u])


def test_resample_keeps_duration_and_interpolates_linearly():
    c = DriveCycle(name="ramp", time_s=[0, 10], speed_mps=[0.0, 10.0])
    r = c.resample(0.5)
    assert r.duration_s == 10 and r.n_samples == 21
    np.testing.assert_allclose(r.speed_mps, r.time_s)
    u = load("udds").resample(0.5)
    assert u.total_distance_m == pytest.approx(load("udds").total_distance_m, rel=1e-9)


def test_microtrips_cover_all_motion():
    u = load("udds")
    trips = u.microtrips()
    assert len(trips) == 17
    assert sum(t.total_distance_m for t in trips) == pytest.approx(u.total_distance_m, rel=1e-12)
    for t in trips:
        assert t.speed_mps[0] == 0 and t.speed_mps[-1] == 0


def test_grade_profile_by_distance():
    c = DriveCycle(name="c", time_s=np.arange(11.0), speed_mps=np.full(11, 10.0))
    g = c.with_grade_profile([0, 50, 100], [0.0, 0.04, 0.04])
    np.testing.assert_allclose(g.grade[[0, 5, 10]], [0.0, 0.04, 0.04])
    assert g.grade[2] == pytest.approx(0.016)


# ------------------------------------------------------------------ readers
def _write(tmp_path, text, name="c.csv", bom=False):
    p = tmp_path / name
    p.write_bytes(("\ufeff" if bom else "").encode() + text.encode("utf-8"))
    return p


@pytest.mark.parametrize(
    ("header", "factor"),
    [
        ("time_s,speed_mps", 1.0),
        ("time_s,speed_kmh", kmh_to_mps(1.0)),
        ("time_s,speed_mph", mph_to_mps(1.0)),
        ("Time (s),Speed (mph)", mph_to_mps(1.0)),  # NREL DriveCAT export
        ("Time (seconds),Speed (mph)", mph_to_mps(1.0)),
        ("TIME_S,Speed (km/h)", kmh_to_mps(1.0)),
    ],
)
@pytest.mark.parametrize("bom", [False, True])
def test_read_csv_header_conventions(tmp_path, header, factor, bom):
    p = _write(tmp_path, f"{header}\n0,0\n1,3\n2,6\n3,0\n", bom=bom)
    c = read_csv(p)
    np.testing.assert_allclose(c.speed_mps, np.array([0, 3, 6, 0]) * factor)
    assert c.name == "c"


def test_read_csv_grade_and_elevation(tmp_path):
    c = read_csv(_write(tmp_path, "time_s,speed_mps,grade_percent\n0,10,2\n1,10,2\n2,10,-1\n"))
    np.testing.assert_allclose(c.grade, [0.02, 0.02, -0.01])
    # elevation: each interval's slope is sin θ = Δz/Δs, assigned once (no smoothing here)
    c = read_csv(
        _write(tmp_path, "time_s,speed_mps,elevation_m\n0,10,100\n1,10,100.5\n2,10,100\n"),
        elevation_window_m=0,
    )
    np.testing.assert_allclose(c.interval_grade, np.tan(np.arcsin([0.05, -0.05])), rtol=1e-12)
    np.testing.assert_allclose(c.grade[1:], c.interval_grade)  # row k shows interval k
    c = read_csv(
        _write(tmp_path, "Time (s),Speed (mph),Elevation (ft)\n0,10,0\n1,10,2\n"),
        elevation_window_m=0,
    )
    sin = 2 * 0.3048 / (10 * 0.44704)
    assert c.interval_grade[0] == pytest.approx(sin / np.sqrt(1 - sin**2), rel=1e-12)


def test_load_cycle_dispatches_name_and_path(tmp_path):
    assert load_cycle("udds").name == "udds"
    p = _write(tmp_path, "time_s,speed_mps\n0,0\n1,1\n", name="mine.csv")
    assert load_cycle(str(p)).name == "mine"
    with pytest.raises(InputError, match="Did you mean 'udds'"):
        load_cycle("udd")


BAD = [
    ("", "empty file"),
    ("time_s,speed_mps\n", "no data rows"),
    ("time_s\n0\n1\n", "missing speed column"),
    ("speed_mps\n0\n1\n", "missing time column"),
    ("time_s,speed_mps,comment\n0,0,a\n", "unknown column 'comment'"),
    ("time_s,speed_mps,speed_kmh\n0,0,0\n", "both give speed"),
    ("time_s,speed_mps\n0,0\n1,abc\n", "line 3: value 'abc' in column 'speed_mps' is not a number"),
    ("time_s,speed_mps\n0,0\n1,nan\n", "line 3: value 'nan' in column 'speed_mps' is not finite"),
    ("time_s,speed_mps\n0,0\n1,\n", "line 3: missing value"),
    ("time_s,speed_mps\n0,0\n1,-2\n", "line 3: negative speed"),
    ("time_s,speed_mps\n0,0\n2,1\n1,1\n", "line 4: time goes backwards"),
    ("time_s,speed_mps\n0,0\n1,1\n1,1\n", "line 4: duplicate time stamp"),
    ("time_s,speed_kmh\n0,0\n100,300\n", "line 3: speed 300.0 km/h exceeds 250 km/h"),
    ("time_s,speed_mps\n0,0\n1,30\n", "line 3: acceleration 30.00 m/s²"),
    ("time_s,speed_mps\n0,0\n1,1,5\n", "line 3: 3 fields"),
    ("time_s,speed_mps,grade\n0,0,0\n1,1,2\n", "line 3: grade 2 is beyond"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_read_csv_rejects_bad_input_with_file_and_line(tmp_path, text, message):
    p = _write(tmp_path, text, name="bad.csv")
    with pytest.raises(InputError) as exc:
        read_csv(p)
    msg = str(exc.value)
    assert str(p) in msg
    assert message in msg
    assert "\n" not in msg


def test_read_csv_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_csv(tmp_path / "nope.csv")


def test_drivecycle_constructor_validates():
    with pytest.raises(InputError, match="sample 1"):
        DriveCycle(name="x", time_s=[0, 0], speed_mps=[0, 0])
    with pytest.raises(InputError, match="has 3 values"):
        DriveCycle(name="x", time_s=[0, 1], speed_mps=[0, 0, 0])


# -------------------------------------------------------------- synthesiser
def test_synthesiser_is_deterministic_and_seeded():
    a, b = synthesize(NREL_CLASS3_TARGETS), synthesize(NREL_CLASS3_TARGETS)
    np.testing.assert_array_equal(a.speed_mps, b.speed_mps)
    c = synthesize(dataclasses.replace(NREL_CLASS3_TARGETS, seed=99))
    assert not np.array_equal(a.speed_mps, c.speed_mps)


@pytest.mark.parametrize(
    "targets",
    [
        NREL_CLASS3_TARGETS,
        SynthesisTargets(
            duration_s=1500,
            distance_m=9000,
            idle_fraction=0.2,
            stops=10,
            max_speed_mps=25.0,
            seed=7,
        ),
        SynthesisTargets(
            duration_s=2400,
            distance_m=5000,
            idle_fraction=0.5,
            stops=40,
            max_speed_mps=14.0,
            mean_acceleration_mps2=0.8,
            max_acceleration_mps2=1.2,
            seed=11,
        ),
    ],
)
def test_synthesiser_matches_targets_and_is_drivable(targets):
    # duration and distance are imposed by construction (scaled to the targets); checked
    # here is what is not: stops, idle share, speed and acceleration envelopes, smoothness
    c = synthesize(targets)
    s = c.stats()
    assert s.stops == targets.stops
    # whole-second rounding and the smoothing window: about 1 s per stop
    assert s.idle_fraction == pytest.approx(targets.idle_fraction, abs=0.01)
    assert 0.85 * targets.max_speed_mps <= s.max_speed_mps <= targets.max_speed_mps
    assert s.max_acceleration_mps2 <= targets.max_acceleration_mps2
    assert s.max_deceleration_mps2 <= targets.max_deceleration_mps2
    jerk = np.abs(np.diff(c.acceleration_mps2[1:]))
    assert jerk.max() < 1.0  # m/s³: smooth, physically drivable
    assert c.surrogate


def test_synthesiser_rejects_infeasible_targets():
    with pytest.raises(InputError, match="infeasible"):
        synthesize(SynthesisTargets(duration_s=600, distance_m=20_000, max_speed_mps=20))


G = 9.8066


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


@pytest.mark.parametrize(
    ("kwargs", "source", "match"),
    [
        ({"time_s": "0,1,2", "speed_mps": "0,1,0"}, "time_s", "real numbers"),
        ({"time_s": [[0, 1], [2, 3]], "speed_mps": [[0, 1], [1, 0]]}, "time_s", "one-dimensional"),
        ({"time_s": [0, 1, 2], "speed_mps": [0, 1j, 0]}, "speed_mps", "real numbers"),
        ({"time_s": [0, 1, 2], "speed_mps": ["0", "1", "0"]}, "speed_mps", "real numbers"),
        ({"time_s": [0.0, 1e308], "speed_mps": [0, 0]}, None, "more than a day"),
    ],
)
def test_drive_cycle_refuses_what_is_not_a_trace(kwargs, source, match):
    with pytest.raises(InputError, match=match) as exc:
        DriveCycle(name="c", **kwargs)
    if source is not None:
        assert exc.value.source == source


@pytest.mark.parametrize(
    ("dt", "match"),
    [
        (1e6, "longer than the cycle"),
        ("1", "finite number"),
        (1e-7, "more than 1e\\+07"),
        (0, "positive"),
        (float("nan"), "finite"),
    ],
)
def test_resample_refuses_a_step_that_makes_no_trace(dt, match):
    with pytest.raises(InputError, match=match) as exc:
        load("udds").resample(dt)
    assert exc.value.source == "dt_s"


@pytest.mark.parametrize("n", [2.5, 0, "2", True])
def test_a_repeat_count_must_be_a_whole_number(n):
    """repeat(2.5) was a TypeError from inside list multiplication."""
    from evplan.errors import InputError

    with pytest.raises(InputError, match="repeat count"):
        evplan.load_cycle("udds").repeat(n)
    assert evplan.load_cycle("udds").repeat(3).duration_s == pytest.approx(3 * 1369)
