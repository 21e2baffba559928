"""Logged trips: GPX or CSV position logs as a :class:`DriveCycle` with grade.

A log is a sequence of fixes (time, latitude, longitude, optional elevation and speed).
The trip is built as follows:

* distance between fixes by the haversine formula on a sphere of the mean Earth radius
  (error below 0.5 % against the ellipsoid, far below GPS noise);
* speed: the logged speed where there is one, else from positions smoothed with a
  centred 5-s moving average (raw 1-Hz fixes with metre-level noise would read as
  metres per second of motion and lengthen the path), each interval's distance over its
  duration averaged onto the fixes, scaled so that the trip's distance is the smoothed
  path's; below ``stop_speed_mps`` the vehicle is at rest;
* elevation smoothed over distance exactly as for CSV traces
  (:func:`evplan.cycles.road.clean_elevation`: changes at rest removed, a centred moving
  average, the net climb kept), so ``simulate`` sees a road grade.

Bad fixes get located errors (file, point or line): times that do not increase,
coordinates off the globe, missing values.
"""

from __future__ import annotations

import datetime as dt
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evplan.cycles.cycle import MAX_SPEED_MPS, DriveCycle, validate_elevation
from evplan.cycles.road import DEFAULT_ELEVATION_WINDOW_M, clean_elevation
from evplan.errors import EvplanWarning, InputError
from evplan.io import read_text_file
from evplan.units import kmh_to_mps, m_to_km, mps_to_kmh
from evplan.validate import read_table

#: Mean Earth radius (IUGG) [m].
EARTH_RADIUS_M = 6_371_008.8
#: Below this speed a fix is at rest [m/s] (GPS noise at standstill reads as ~0.5 m/s).
STOP_SPEED_MPS = 1.0


def haversine_m(lat1, lon1, lat2, lon2) -> np.ndarray:
    """Great-circle distance between points given in degrees [m]."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dp, dl = p2 - p1, np.radians(np.asarray(lon2) - np.asarray(lon1))
    a = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))


@dataclass(frozen=True)
class GpsLog:
    """A logged trip: the drive cycle, and the posted limit per fix where the log has one.

    Attributes
    ----------
    cycle : DriveCycle
        See :func:`read_gps`.
    speed_limit_mps : numpy.ndarray or None
        Posted speed limit at each fix (CSV column ``speed_limit_kmh`` or
        ``speed_limit_mps``) [m/s].
    """

    cycle: DriveCycle
    speed_limit_mps: np.ndarray | None = None


def read_gps(
    path: str | Path,
    *,
    name: str | None = None,
    elevation_window_m: float | None = None,
    stop_speed_mps: float = STOP_SPEED_MPS,
) -> DriveCycle:
    """Read a GPX or CSV position log as a :class:`DriveCycle` (see the module docstring).

    CSV columns: ``time_s`` (seconds) or ``timestamp`` (ISO 8601), ``latitude``/``lat``,
    ``longitude``/``lon``, optional ``elevation_m``, ``speed_mps``/``speed_kmh`` and
    ``speed_limit_kmh``/``speed_limit_mps`` (see :func:`read_gps_log`).
    """
    return read_gps_log(
        path, name=name, elevation_window_m=elevation_window_m, stop_speed_mps=stop_speed_mps
    ).cycle


def read_gps_log(
    path: str | Path,
    *,
    name: str | None = None,
    elevation_window_m: float | None = None,
    stop_speed_mps: float = STOP_SPEED_MPS,
) -> GpsLog:
    """Read a GPX or CSV position log, with its speed-limit column if it has one."""
    src = str(path)
    text = read_text_file(path)
    limit = None
    if src.lower().endswith(".gpx"):
        t, lat, lon, ele, spd, where = _read_gpx(text, src)
    else:
        t, lat, lon, ele, spd, where, limit = _read_csv(text, src)
    if limit is not None:
        bad = np.flatnonzero(~(limit > 0))
        if bad.size:
            raise InputError(
                f"{where[bad[0]]}: the speed limit must be positive, got {limit[bad[0]]:g}",
                source=src,
            )
    if t.size < 2:
        raise InputError("a log needs at least two fixes", source=src)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise InputError(f"{where[bad[0] + 1]}: time does not increase", source=src)
    for arr, lim, what in ((lat, 90, "latitude"), (lon, 180, "longitude")):
        off = np.flatnonzero(~np.isfinite(arr) | (np.abs(arr) > lim))
        if off.size:
            raise InputError(
                f"{where[off[0]]}: {what} {float(arr[off[0]])!r} is off the globe", source=src
            )
    dts = np.diff(t)
    raw = haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:])
    jump = np.flatnonzero(raw / dts > MAX_SPEED_MPS)
    if jump.size:  # a fix off the road: name the two fixes and the speed it implies
        k = int(jump[0])
        raise InputError(
            f"{where[k]} to {where[k + 1]}: {raw[k]:.0f} m in {dts[k]:g} s, an implied "
            f"{mps_to_kmh(raw[k] / dts[k]):.0f} km/h (beyond {mps_to_kmh(MAX_SPEED_MPS):.0f} "
            "km/h): a bad fix; remove it from the log",
            source=src,
        )
    if spd is None:  # speed from positions, smoothed first: noise would read as motion
        lat_s, lon_s = _smooth(lat, t), _smooth(lon, t)
        seg = haversine_m(lat_s[:-1], lon_s[:-1], lat_s[1:], lon_s[1:])
        v_int = seg / dts
        v = np.zeros(t.size)
        v[1:-1] = 0.5 * (v_int[1:] + v_int[:-1])
        v[0], v[-1] = 0.0, 0.0
    else:
        seg = haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:])
        v = np.asarray(spd, float)
        v[0] = v[-1] = 0.0 if v[0] < stop_speed_mps else v[0]
    v[v < stop_speed_mps] = 0.0
    trace = DriveCycle(name=name or Path(src).stem, time_s=t - t[0], speed_mps=v)
    if trace.total_distance_m > 0:  # the path's length, not the speeds' integral
        trace = trace.replace(speed_mps=v * seg.sum() / trace.total_distance_m)
    notes = [f"{t.size} fixes, {m_to_km(seg.sum()):.3f} km by haversine"]
    if ele is None:
        return GpsLog(trace.replace(provenance=f"GPS log {src}", notes=tuple(notes)), limit)
    validate_elevation(trace.name, ele, source=src, rows=np.arange(1, t.size + 1))
    window = DEFAULT_ELEVATION_WINDOW_M if elevation_window_m is None else elevation_window_m
    z, info = clean_elevation(trace.distance_m, ele, window)
    notes += info.notes()
    if info.removed_at_rest_m > 0.5 or info.max_smoothing_change_m > 1.0:
        warnings.warn(f"{src}: " + "; ".join(info.notes()), EvplanWarning, stacklevel=2)
    trace = trace.replace(
        grade=None, elevation_m=z, provenance=f"GPS log {src}", notes=tuple(notes)
    )
    return GpsLog(trace, limit)


#: Width of the centred moving average applied to positions before speeds are derived [s].
POSITION_SMOOTHING_S = 5.0


def _smooth(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Centred moving average over :data:`POSITION_SMOOTHING_S` (fewer points at the ends)."""
    half = POSITION_SMOOTHING_S / 2
    lo = np.searchsorted(t, t - half, side="left")
    hi = np.searchsorted(t, t + half, side="right")
    c = np.concatenate([[0.0], np.cumsum(x - x[0])])
    return x[0] + (c[hi] - c[lo]) / (hi - lo)


def _read_gpx(text: str, src: str):
    import gpxpy
    import gpxpy.gpx

    try:
        gpx = gpxpy.parse(text)
    except gpxpy.gpx.GPXException as exc:
        raise InputError(f"not a valid GPX file: {exc}", source=src) from None
    pts = [p for trk in gpx.tracks for s in trk.segments for p in s.points]
    if not pts:
        raise InputError("no track points", source=src)
    where = [f"track point {i + 1}" for i in range(len(pts))]
    missing = [i for i, p in enumerate(pts) if p.time is None]
    if missing:
        raise InputError(
            f"{where[missing[0]]}: no time (or one that is not an ISO 8601 time stamp)",
            source=src,
        )
    t0 = pts[0].time
    t = np.array([(p.time - t0).total_seconds() for p in pts])
    lat = np.array([p.latitude for p in pts], float)
    lon = np.array([p.longitude for p in pts], float)
    ele = None
    if all(p.elevation is not None for p in pts):
        ele = np.array([p.elevation for p in pts], float)
    spd = None
    if all(p.speed is not None for p in pts):
        spd = np.array([p.speed for p in pts], float)
    return t, lat, lon, ele, spd, where


def _timestamp(cell: str) -> float:
    """An ISO 8601 time stamp as seconds since the epoch (ValueError if it is none)."""
    return dt.datetime.fromisoformat(cell.replace("Z", "+00:00")).timestamp()


#: Role -> accepted headers (lower case) and the factor to SI (or a parser).
_COLUMNS = {
    "time": {"time_s": 1.0, "timestamp": _timestamp},
    "lat": {"latitude": 1.0, "lat": 1.0},
    "lon": {"longitude": 1.0, "lon": 1.0, "lng": 1.0},
    "ele": {"elevation_m": 1.0, "altitude_m": 1.0, "ele": 1.0},
    "spd": {"speed_mps": 1.0, "speed_kmh": kmh_to_mps(1.0)},
    "lim": {"speed_limit_kmh": kmh_to_mps(1.0), "speed_limit_mps": 1.0},
}


def _read_csv(text: str, src: str):
    table = read_table(text, src, _COLUMNS, required=("time", "lat", "lon"), strict=False)
    arr = table.values
    where = [table.where(k) for k in range(table.lines.size)]
    spd, lim = arr.get("spd"), arr.get("lim")
    return arr["time"], arr["lat"], arr["lon"], arr.get("ele"), spd, where, lim
