"""GPS logs: the synthetic packaged trip is recovered from its noisy fixes, CSV logs with
timestamps work, bad fixes get located errors."""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import evplan
from evplan.cycles.gps import haversine_m, read_gps
from evplan.errors import InputError

sys.path.insert(0, str(Path(__file__).parent))
from gps_trip import OUT, truth

pytestmark = pytest.mark.filterwarnings("ignore::evplan.errors.EvplanWarning")


def test_haversine_against_a_known_distance():
    # one degree of latitude on the mean sphere, and a quarter of the equator
    assert haversine_m(0.0, 0.0, 1.0, 0.0) == pytest.approx(111_195.1, rel=1e-5)
    assert haversine_m(0.0, 0.0, 0.0, 90.0) == pytest.approx(np.pi / 2 * 6_371_008.8, rel=1e-12)


def test_the_noisy_trip_is_recovered():
    t, v, d, z, _, _ = truth()
    c = evplan.load_cycle(str(OUT))  # the GPX goes through the ordinary loader
    assert c.duration_s == pytest.approx(t[-1])
    assert c.total_distance_m == pytest.approx(d[-1], rel=0.03)  # noise neither adds length
    assert np.sqrt(np.mean((c.speed_mps - v) ** 2)) < 1.0  # nor reads as motion
    true_stops = evplan.DriveCycle(name="t", time_s=t, speed_mps=v).stats().stops
    assert abs(c.stats().stops - true_stops) <= 1
    assert c.elevation_m[-1] - c.elevation_m[0] == pytest.approx(z[-1] - z[0], abs=3.0)
    veh = evplan.load_vehicle("nissan_leaf_30kwh")
    ours = evplan.simulate(veh, c).summary["battery_energy_wh"]
    road = evplan.DriveCycle(name="t", time_s=t, speed_mps=v, elevation_m=z)
    exact = evplan.simulate(veh, road).summary["battery_energy_wh"]
    assert ours == pytest.approx(exact, rel=0.03)


def test_a_csv_log_with_timestamps_and_speeds(tmp_path):
    t, v, d, z, lat, lon = truth()
    lines = ["timestamp,lat,lon,elevation_m,speed_kmh"]
    for ti, a, b, e, s in zip(t, lat, lon, z, v, strict=True):
        stamp = f"2026-05-04T07:{30 + int(ti) // 60:02d}:{int(ti) % 60:02d}Z"
        lines.append(f"{stamp},{a:.7f},{b:.7f},{e:.1f},{s * 3.6:.2f}")
    p = tmp_path / "log.csv"
    p.write_text("\n".join(lines), encoding="utf-8")
    c = read_gps(p)
    assert c.total_distance_m == pytest.approx(d[-1], rel=0.01)
    np.testing.assert_allclose(c.speed_mps[v > 1.0], v[v > 1.0], rtol=0.02)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("time_s,lat,lon\n0,48.1,11.5\n0,48.1,11.5001\n", "line 3: time does not increase"),
        ("time_s,lat,lon\n0,48.1,11.5\n1,98.1,11.5\n", "line 3: latitude 98.1 is off the globe"),
        (
            "time_s,lat,lon\n0,48.1,11.5\n1,abc,11.5\n",
            "line 3: value 'abc' in column 'lat' is not a number",
        ),
        ("time_s,lon\n0,11.5\n", "missing lat column"),
    ],
)
def test_bad_logs_get_located_errors(tmp_path, text, message):
    p = tmp_path / "bad.csv"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=message):
        read_gps(p)
    g = tmp_path / "bad.gpx"
    g.write_text("<gpx><trk><trkseg><trkpt lat='1' lon='2'></trkpt></trkseg></trk></gpx>")
    with pytest.raises(InputError, match=r"track point 1: no time|not a valid GPX"):
        read_gps(g)


@pytest.mark.slow
def test_how_much_could_i_have_saved_on_my_commute():
    """A logged trip optimised at its own trip time and stops (grade from its elevation)."""
    from evplan.ocp import optimize

    c = evplan.load_cycle(str(OUT))
    res = optimize(evplan.load_vehicle("nissan_leaf_30kwh"), cycle=c, mode="same-stops")
    assert res.success, res.message
    assert res.duration_s <= c.duration_s + 1e-6
    assert 0 < res.saving_percent < 60 and abs(res.mismatch_percent) < 0.5
    prof = res.as_cycle()
    np.testing.assert_allclose(  # the same stops at the same places
        [prof.distance_m[s] for s, _ in prof.microtrip_bounds()],
        [c.distance_m[s] for s, _ in c.microtrip_bounds()],
        atol=0.5,
    )


def test_a_jump_between_two_fixes_names_them_and_the_implied_speed(tmp_path):
    """Was: reported at the smoothed sample 97 with advice about a speed column's unit."""
    src = (resources.files("evplan.cycles") / "data" / "gps" / "sample_commute.gpx").read_text()
    bad = src.replace('<trkpt lat="48.100004"', '<trkpt lat="48.150004"', 1)
    p = tmp_path / "jump.gpx"
    p.write_text(bad, encoding="utf-8")
    with pytest.raises(InputError, match=r"track point 1 to track point 2: 5\d\d\d m in 1 s"):
        read_gps(p)
