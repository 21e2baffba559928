"""A logged trip as an eco-driving route: "how much could I have saved on my commute?"

:func:`route_from_log` turns a position log (GPX or CSV, read by
:func:`evplan.cycles.gps.read_gps_log`) into a :class:`~evplan.ocp.route.Route`:

* **the trip** runs from the first departure to the last arrival (standing before and
  after is not part of the drive); the logged drive over that window is kept as
  ``Route.logged``, the baseline the optimum is compared with, at the same trip time;
* **stops**: every time the log comes to rest between departure and arrival is a stop
  at that distance, with the logged standing time as its dwell (rests closer than
  ``merge_m``, creeping in a queue, are one stop with their dwells added);
* **grade** from the log's cleaned elevation (:func:`evplan.cycles.road.clean_elevation`),
  as a piecewise-linear profile sampled every ``elevation_spacing_m``;
* **speed limits**, in this order: a ``speed_limit_kmh`` column in a CSV log, a separate
  table (CSV with ``start_m``, ``end_m``, ``limit_kmh``), or else, for each stretch
  between stops, the highest logged speed rounded up to the next 10 km/h (a driver is
  assumed to have reached the limit somewhere on each stretch).

The route is built as route TOML text and parsed by :func:`~evplan.ocp.route.read_route_text`,
so it is validated like any route file, and can be written out (``route.toml``) to be
edited and solved again.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import warnings
from pathlib import Path

import numpy as np

from evplan.cycles import DriveCycle
from evplan.cycles.gps import GpsLog, read_gps_log
from evplan.errors import EvplanWarning, InputError
from evplan.io import read_text_file
from evplan.routes.route import MAX_KMH, Route, read_route_text
from evplan.units import mps_to_kmh
from evplan.validate import read_table

#: Suffixes that make ``--route`` a position log rather than a route file.
LOG_SUFFIXES = (".gpx", ".csv")
#: Rests closer than this are one stop (queueing) [m].
MERGE_STOPS_M = 10.0
#: Step of the default limits: the highest logged speed rounded up to a multiple [km/h].
DEFAULT_LIMIT_STEP_KMH = 10.0


def is_log(name_or_path: str | Path) -> bool:
    """Whether ``--route`` names a position log (``.gpx``/``.csv``) rather than a route."""
    return str(name_or_path).lower().endswith(LOG_SUFFIXES)


class SpeedLimits(list):
    """Rows ``(start_m, end_m, limit_kmh)`` of a speed-limit table, with the file and the
    line of each row (for errors that name them)."""

    def __init__(self, rows, lines, source: str):
        super().__init__(rows)
        self.lines, self.source = list(lines), source

    def check_length(self, length_m: float) -> None:
        """Every segment starts on the route (a table of another road is refused)."""
        for (a, b, _), line in zip(self, self.lines, strict=True):
            if a >= length_m:
                raise InputError(
                    f"the segment {a:g}-{b:g} m starts beyond the logged trip's end "
                    f"({length_m:.0f} m); is this the table of this trip?",
                    source=self.source,
                    row=int(line),
                )


def read_speed_limits(path: str | Path) -> SpeedLimits:
    """A speed-limit table: CSV with ``start_m``, ``end_m``, ``limit_kmh`` (one row each),
    sorted by position, segments not overlapping, limits positive; errors name the file
    and the line. Segments beyond the trip's end are cut there."""
    src = str(path)
    cols = {c: {c: 1.0} for c in ("start_m", "end_m", "limit_kmh")}
    t = read_table(
        read_text_file(path), src, cols, required=tuple(cols), accepted="start_m, end_m, limit_kmh"
    )
    rows = [tuple(float(x) for x in row) for row in zip(*t.values.values(), strict=True)]
    prev_end = None
    for (a, b, kmh), line in zip(rows, t.lines, strict=True):
        where = {"source": src, "row": int(line)}
        if a < 0 or not 0 < kmh <= MAX_KMH:
            raise InputError(
                f"start_m must not be negative and limit_kmh must be in (0, {MAX_KMH:g}], got "
                f"{a:g} and {kmh:g}",
                **where,
            )
        if b <= a:
            raise InputError(f"end_m ({b:g}) must be greater than start_m ({a:g})", **where)
        if prev_end is not None and a < prev_end - 1e-9:
            raise InputError(
                f"starts at {a:g} m, before the previous segment ends ({prev_end:g} m); "
                "sort the rows by position and do not overlap them",
                **where,
            )
        prev_end = b
    return SpeedLimits(rows, t.lines, src)


def _rests(v: np.ndarray) -> list[tuple[int, int]]:
    """Runs ``(first, last)`` of samples at rest."""
    rest = v <= 0
    edges = np.flatnonzero(np.diff(np.r_[0, rest.astype(int), 0]))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _limits_from_column(s: np.ndarray, lim_mps: np.ndarray) -> list[tuple[float, float, float]]:
    """Segments of constant posted limit along the distance."""
    kmh = np.round(mps_to_kmh(lim_mps), 6)
    out, start = [], 0
    for i in range(1, s.size + 1):
        if i == s.size or kmh[i] != kmh[start]:
            a, b = s[start], s[i] if i < s.size else s[-1]
            if b > a:
                if out and out[-1][2] == kmh[start]:
                    out[-1] = (out[-1][0], b, out[-1][2])
                else:
                    out.append((a, b, float(kmh[start])))
            start = i
    return out


def route_from_log(
    log: GpsLog | DriveCycle,
    *,
    speed_limits: list[tuple[float, float, float]] | None = None,
    name: str | None = None,
    merge_m: float = MERGE_STOPS_M,
    elevation_spacing_m: float | None = None,
    source: str = "",
) -> Route:
    """The route of a logged trip (see the module docstring).

    Parameters
    ----------
    log : GpsLog or DriveCycle
        The logged trip (a DriveCycle with distance, speed and optionally elevation).
    speed_limits : list of (start_m, end_m, limit_kmh), optional
        Posted limits; overrides a limit column of the log.
    name : str, optional
        Route name (default: the log's).
    merge_m : float
        Rests closer than this are one stop [m].
    elevation_spacing_m : float, optional
        Spacing of the elevation profile (default: 50 m, or length/200 if longer) [m].

    Returns
    -------
    Route
        With ``logged`` set to the drive from first departure to last arrival.
    """
    glog = log if isinstance(log, GpsLog) else GpsLog(log)
    cyc = glog.cycle
    src = source or cyc.provenance or cyc.name
    v = np.asarray(cyc.speed_mps, float)
    moving = np.flatnonzero(v > 0)
    if moving.size == 0:
        raise InputError("the log never moves: there is no trip to optimise", source=src)
    i0, i1 = max(int(moving[0]) - 1, 0), min(int(moving[-1]) + 1, v.size - 1)
    t = cyc.time_s[i0 : i1 + 1] - cyc.time_s[i0]
    keep = {"time_s": t, "speed_mps": v[i0 : i1 + 1].copy()}
    keep["speed_mps"][[0, -1]] = 0.0
    if cyc.elevation_m is not None:
        keep["elevation_m"] = np.asarray(cyc.elevation_m)[i0 : i1 + 1]
    elif cyc.grade is not None:
        keep["grade"] = np.asarray(cyc.grade)[i0 : i1 + 1]
    trip = DriveCycle(
        name=f"{name or cyc.name}_logged",
        provenance=f"logged drive ({src}), first departure to last arrival",
        notes=tuple(cyc.notes),
        **keep,
    )
    s = trip.distance_m
    length = float(s[-1])
    if length < 50:
        raise InputError(f"the trip is only {length:.0f} m long: nothing to optimise", source=src)

    stops: list[list[float]] = []  # [position_m, dwell_s]
    for a, b in _rests(trip.speed_mps)[1:-1]:  # not the start and the end
        x, dwell = float(s[a]), float(t[b] - t[a])
        if stops and x - stops[-1][0] < merge_m:
            stops[-1] = [x, stops[-1][1] + dwell]
        elif length - x >= merge_m and x >= merge_m:
            stops.append([x, dwell])

    if speed_limits is None and glog.speed_limit_mps is not None:
        lim = np.asarray(glog.speed_limit_mps, float)[i0 : i1 + 1]
        speed_limits = _limits_from_column(s, lim)
        limit_note = "posted limits from the log's speed-limit column"
    elif speed_limits is not None:
        if isinstance(speed_limits, SpeedLimits):
            speed_limits.check_length(length)
        limit_note = "posted limits from the speed-limit table"
    else:
        bounds = [0.0, *(x for x, _ in stops), length]
        speed_limits = []
        for a, b in itertools.pairwise(bounds):
            seg = (s >= a) & (s <= b)
            top = mps_to_kmh(float(np.max(trip.speed_mps[seg]))) if seg.any() else 0.0
            step = DEFAULT_LIMIT_STEP_KMH
            speed_limits.append((a, b, max(step, math.ceil(top / step - 1e-9) * step)))
        limit_note = (
            "no posted limits given: each stretch between stops limited to its highest "
            f"logged speed rounded up to {DEFAULT_LIMIT_STEP_KMH:g} km/h"
        )

    lines = [
        "[route]",
        f"name = {json.dumps(name or cyc.name)}",
        f"length_m = {length!r}",
        f"default_speed_limit_kmh = {float(max(x[2] for x in speed_limits))!r}",
        "description = "
        + json.dumps(f"logged trip {Path(src).name}: {len(stops)} stops; {limit_note}"),
    ]
    for a, b, kmh in speed_limits:
        lines += [
            "",
            "[[speed_limit]]",
            f"start_m = {float(a)!r}",
            f"end_m = {float(min(b, length))!r}",
            f"limit_kmh = {float(kmh)!r}",
        ]
    for x, dwell in stops:
        lines += ["", "[[stop]]", f"position_m = {float(x)!r}", f"dwell_s = {float(dwell)!r}"]
    if trip.elevation_m is not None or trip.grade is not None:
        z = (
            np.asarray(trip.elevation_m, float)
            if trip.elevation_m is not None
            else np.concatenate([[0.0], np.cumsum(np.diff(s) * np.asarray(trip.grade)[1:])])
        )
        spacing = elevation_spacing_m or max(100.0, length / 100)
        d = np.linspace(0.0, length, max(2, int(np.ceil(length / spacing)) + 1))
        su, iu = np.unique(s, return_index=True)
        ze = np.interp(d, su, z[iu])
        lines += [
            "",
            "[elevation]",
            f"distance_m = {[float(x) for x in d]}",
            f"elevation_m = {[round(float(x), 3) for x in ze]}",
        ]
    text = "\n".join(lines) + "\n"
    route = read_route_text(text, source=f"{src} (route derived from the log)")
    notes = [limit_note, *trip.notes]
    over = trip.speed_mps - route.limit_at(s)
    if over.max() > 0.5:  # the logged drive above a posted limit: say where and how much
        ds = np.r_[0.0, np.diff(s)]
        k = int(np.argmax(over))
        note = (
            f"the logged drive is above the posted limit over {float(ds[over > 0.5].sum()):.0f} m, "
            f"by up to {mps_to_kmh(float(over[k])):.0f} km/h (at {float(s[k]):.0f} m): part "
            "of a saving against it comes from keeping to the limits"
        )
        notes.append(note)
        warnings.warn(f"{src}: {note}", EvplanWarning, stacklevel=2)
    return dataclasses.replace(
        route,
        logged=trip,
        source=src,
        toml=text,
        notes=tuple(notes),
        limits_inferred=limit_note.startswith("no posted limits"),
    )


def load_logged_route(
    path: str | Path, *, speed_limits: str | Path | None = None, name: str | None = None
) -> Route:
    """:func:`route_from_log` of a log file, with an optional limit table file.

    A GPX file or a CSV with ``lat``/``latitude`` is a position log
    (:func:`evplan.cycles.gps.read_gps_log`); any other CSV is read as a speed trace
    (:func:`evplan.cycles.load_cycle`: ``time_s``, ``speed_mps``/``speed_kmh``, optional
    ``elevation_m`` or ``grade``), e.g. a logger without GPS.
    """
    log = None
    if str(path).lower().endswith(".csv"):
        first = read_text_file(path).split("\n", 1)[0].lower()
        header = {c.strip() for c in first.split(",")}
        if not header & {"lat", "latitude"}:
            from evplan.cycles import load_cycle

            log = GpsLog(load_cycle(str(path)))
    log = log or read_gps_log(path, name=name)
    table = read_speed_limits(speed_limits) if speed_limits is not None else None
    return route_from_log(log, speed_limits=table, name=name, source=str(path))
