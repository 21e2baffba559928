"""The synthetic GPS test trip packaged as ``evplan/cycles/data/gps/sample_commute.gpx``.

Made here, not downloaded: the first 505 s of UDDS driven along a path that turns every
200 m, near 48.1° N 11.5° E, over a 25-m hill, logged at 1 Hz with GPS noise (1.5 m
horizontal and 2 m vertical standard deviation, seed 7). Regenerate with
``python tests/gps_trip.py`` (it rewrites the packaged file).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import evplan

R = 6_371_008.8
LAT0, LON0 = 48.1, 11.5
OUT = Path(__file__).resolve().parents[1] / "evplan/cycles/data/gps/sample_commute.gpx"


def truth():
    """(time_s, speed_mps, distance_m, elevation_m, lat, lon) without noise."""
    u = evplan.load_cycle("udds")
    keep = u.time_s <= 505
    t, v = u.time_s[keep], u.speed_mps[keep]
    d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    heading = np.radians(30 + 50 * np.floor(d / 200) % 360)  # a turn every 200 m
    dx = np.concatenate([[0.0], np.diff(d)])
    east = np.cumsum(dx * np.sin(heading))
    north = np.cumsum(dx * np.cos(heading))
    lat = LAT0 + np.degrees(north / R)
    lon = LON0 + np.degrees(east / (R * np.cos(np.radians(LAT0))))
    z = 520 + 25 * np.sin(np.pi * d / max(d[-1], 1))  # a 25-m hill over the trip
    return t, v, d, z, lat, lon


def noisy():
    t, _, _, z, lat, lon = truth()
    rng = np.random.default_rng(7)
    n = t.size
    lat = lat + np.degrees(rng.normal(0, 1.5, n) / R)
    lon = lon + np.degrees(rng.normal(0, 1.5, n) / (R * np.cos(np.radians(LAT0))))
    return t, lat, lon, z + rng.normal(0, 2.0, n)


def write_gpx(path: Path = OUT) -> None:
    import datetime as dt

    import gpxpy.gpx

    t, lat, lon, z = noisy()
    gpx = gpxpy.gpx.GPX()
    trk = gpxpy.gpx.GPXTrack(name="evplan synthetic commute")
    seg = gpxpy.gpx.GPXTrackSegment()
    t0 = dt.datetime(2026, 5, 4, 7, 30, tzinfo=dt.UTC)
    for ti, a, b, e in zip(t, lat, lon, z, strict=True):
        seg.points.append(
            gpxpy.gpx.GPXTrackPoint(
                round(float(a), 7),
                round(float(b), 7),
                elevation=round(float(e), 1),
                time=t0 + dt.timedelta(seconds=float(ti)),
            )
        )
    trk.segments.append(seg)
    gpx.tracks.append(trk)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(gpx.to_xml(), encoding="utf-8")


if __name__ == "__main__":
    write_gpx()
    print(OUT)
