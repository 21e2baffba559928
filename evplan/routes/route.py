"""Routes: speed limits, elevation and stop signs along a distance, read from TOML.

Format (all keys optional except ``[route] length_m``)::

    [route]
    name = "hilly_commute"
    length_m = 6500.0
    default_speed_limit_kmh = 50.0   # where no [[speed_limit]] segment applies
    smoothing_m = 15.0               # width of the smooth transitions in the NLP

    [[speed_limit]]                  # sorted, non-overlapping segments
    start_m = 0.0
    end_m = 2200.0
    limit_kmh = 50.0

    [[stop]]                         # stop sign: come to rest, stand at least dwell_s
    position_m = 2200.0
    dwell_s = 10.0

    [[light]]                        # fixed-time traffic light, sorted by position
    position_m = 1200.0
    green_s = 30.0                   # green, then amber, then red, repeating
    amber_s = 3.0                    # (amber counts as red: no plan passes on amber)
    red_s = 27.0
    offset_s = 10.0                  # the light turns green at offset_s + k·cycle [s]
    cycle_s = 60.0                   # optional: must equal green + amber + red

    [[charger]]                      # a DC charger beside the road (for `evplan trip`)
    position_m = 120000.0            # sorted by position, inside the route
    max_power_kw = 150.0             # what the charger delivers at most
    name = "Services North"          # optional
    overhead_s = 300.0               # optional: detour, parking, plugging in (default 300)

    [elevation]                      # piecewise-linear profile
    distance_m = [0.0, 1500.0, 3000.0]
    elevation_m = [120.0, 160.0, 135.0]

In the NLP, limits and grade become smooth functions of position (tanh steps of width
``smoothing_m``); a speed-limit *drop* is shifted ahead by six widths so the smooth
limit never exceeds the posted one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from evplan.cycles import DriveCycle
from evplan.errors import InputError
from evplan.io import packaged_files, parse_toml, read_text_file, resolve
from evplan.units import kmh_to_mps, kw_to_w, m_to_km, mps_to_kmh, w_to_kw
from evplan.validate import did_you_mean, is_finite, number

#: The highest speed limit a route may post [km/h] and the longest route [m].
MAX_KMH = 250.0
MAX_LENGTH_M = 5_000_000.0
#: Time a charging stop costs beyond the charging (detour, parking, plugging in) [s].
DEFAULT_CHARGER_OVERHEAD_S = 300.0
#: The most a charger may deliver [kW].
MAX_CHARGER_KW = 1000.0

_KEYS = {
    "route": {
        "name",
        "length_m",
        "default_speed_limit_kmh",
        "smoothing_m",
        "description",
        "synthetic",
    },
    "speed_limit": {"start_m", "end_m", "limit_kmh"},
    "stop": {"position_m", "dwell_s"},
    "charger": {"position_m", "max_power_kw", "name", "overhead_s"},
    "light": {"position_m", "green_s", "amber_s", "red_s", "offset_s", "cycle_s", "name"},
    "elevation": {"distance_m", "elevation_m"},
}


@dataclass(frozen=True)
class TrafficLight:
    """A fixed-time traffic light: green, amber, red, repeating from ``offset_s``.

    The light turns green at ``offset_s + k·cycle_s`` (k any integer), stays green for
    ``green_s``, amber for ``amber_s``, red for ``red_s``. Amber counts as red: a plan
    passes only while green (with a margin, see :meth:`green_windows`).
    """

    position_m: float
    green_s: float
    amber_s: float
    red_s: float
    offset_s: float = 0.0
    name: str = ""

    @property
    def cycle_s(self) -> float:
        """Length of one signal cycle [s]."""
        return self.green_s + self.amber_s + self.red_s

    def is_green(self, t_s: ArrayLike) -> np.ndarray:
        """True where the light is green at times ``t_s`` [s]."""
        tau = np.mod(np.asarray(t_s, dtype=float) - self.offset_s, self.cycle_s)
        return tau < self.green_s

    def next_green_s(self, t_s: float) -> float:
        """The earliest time ≥ ``t_s`` at which the light is green [s]."""
        if self.is_green(t_s):
            return float(t_s)
        k = np.floor((t_s - self.offset_s) / self.cycle_s) + 1
        return float(self.offset_s + k * self.cycle_s)

    def green_at(self, t_s: float) -> tuple[float, float]:
        """The green phase (onset, end) of the signal cycle that contains ``t_s`` [s]."""
        k = np.floor((t_s - self.offset_s) / self.cycle_s)
        start = float(self.offset_s + k * self.cycle_s)
        return start, start + self.green_s

    def green_windows(
        self, t_from_s: float, t_to_s: float, margin_s: float = 0.0
    ) -> list[tuple[float, float]]:
        """Green windows ``(opens + margin, closes − margin)`` that overlap
        ``[t_from_s, t_to_s]``, clipped to it, in order [s]."""
        c = self.cycle_s
        k0 = int(np.floor((t_from_s - self.offset_s) / c)) - 1
        out = []
        k = k0
        while self.offset_s + k * c <= t_to_s:
            lo = self.offset_s + k * c + margin_s
            hi = self.offset_s + k * c + self.green_s - margin_s
            lo, hi = max(lo, t_from_s), min(hi, t_to_s)
            if hi > lo:
                out.append((float(lo), float(hi)))
            k += 1
        return out

    def label(self) -> str:
        return self.name or f"light at {self.position_m:.0f} m"


@dataclass(frozen=True)
class Charger:
    """A DC charger along a route: position [m], the most it delivers [W], a name, and
    the time a stop there costs beyond the charging itself (detour, parking, plugging
    in) [s]."""

    position_m: float
    max_power_w: float
    name: str = ""
    overhead_s: float = DEFAULT_CHARGER_OVERHEAD_S

    def label(self) -> str:
        return self.name or f"charger at {m_to_km(self.position_m):.1f} km"


#: The shortest route the planners take [m] (a leg shorter than this has no interval
#: of drivable length).
MIN_ROUTE_LENGTH_M = 5.0


@dataclass(frozen=True)
class Route:
    """A route: length, speed-limit segments, stops, elevation profile (SI units)."""

    name: str
    length_m: float
    limits: tuple[tuple[float, float, float], ...]  # (start_m, end_m, limit_mps)
    default_limit_mps: float
    stops: tuple[tuple[float, float], ...]  # (position_m, dwell_s)
    elevation_distance_m: tuple[float, ...]
    elevation_m: tuple[float, ...]
    smoothing_m: float = 15.0
    source: str = ""
    description: str = ""
    #: an invented route (examples, tests), not a surveyed road; reports say so
    synthetic: bool = False
    #: fixed-time traffic lights, sorted by position
    lights: tuple[TrafficLight, ...] = ()
    #: DC chargers, sorted by position (``evplan trip``)
    chargers: tuple[Charger, ...] = ()
    #: the logged drive a route was derived from (:mod:`evplan.ocp.logged`), or None
    logged: DriveCycle | None = field(default=None, compare=False, repr=False)
    #: the route file text, when the route was derived rather than read
    toml: str = field(default="", compare=False, repr=False)
    #: how a derived route was made (where its limits come from, the log's cleaning, a
    #: logged drive above the posted limits), one line each; reports print them
    notes: tuple[str, ...] = field(default=(), compare=False)
    #: the limits are not posted ones but inferred from the logged speeds
    limits_inferred: bool = field(default=False, compare=False)

    def __post_init__(self) -> None:
        """A route built in code gets the file's checks: a located error, not a plan that
        drives past the end or a solver failure."""
        where = f"route {self.name}"
        length = number(self.length_m, "length_m", lo=MIN_ROUTE_LENGTH_M, unit="m", source=where)
        number(self.default_limit_mps, "default_limit_mps", lo=0.0, lo_open=True, source=where)
        for i, seg in enumerate(self.limits):
            if len(seg) != 3:
                raise InputError(
                    "must be (start_m, end_m, limit_mps)", source=f"{where}: limits[{i}]"
                )
            a, b, v = (
                number(x, n, source=f"{where}: limits[{i}]")
                for x, n in zip(seg, ("start_m", "end_m", "limit_mps"), strict=True)
            )
            if not (0.0 <= a < b) or v <= 0.0:
                raise InputError(
                    f"needs 0 <= start_m < end_m and a positive limit, got ({a:g}, {b:g}, {v:g})",
                    source=f"{where}: limits[{i}]",
                )
        for i, stop in enumerate(self.stops):
            if len(stop) != 2:
                raise InputError("must be (position_m, dwell_s)", source=f"{where}: stops[{i}]")
            number(
                stop[0],
                "position_m",
                lo=0.0,
                hi=length,
                lo_open=True,
                hi_open=True,
                unit="m",
                source=f"{where}: stops[{i}]",
            )
            number(stop[1], "dwell_s", lo=0.0, unit="s", source=f"{where}: stops[{i}]")
        d, e = self.elevation_distance_m, self.elevation_m
        if len(d) != len(e):
            raise InputError(
                f"{len(d)} elevation distances but {len(e)} elevations",
                source=f"{where}: elevation",
            )
        try:  # (vectorised: a logged route has thousands of points)
            profile = np.asarray([d, e], dtype=float)
        except (TypeError, ValueError):
            raise InputError("must be numbers", source=f"{where}: elevation") from None
        bad = np.flatnonzero(~np.isfinite(profile).all(axis=0))
        if bad.size:
            i = int(bad[0])
            raise InputError(
                f"point {i} ({d[i]!r}, {e[i]!r}) is not finite", source=f"{where}: elevation"
            )
        if len(d) > 1 and not np.all(np.diff(profile[0]) > 0):
            raise InputError("distances must increase", source=f"{where}: elevation")

    @property
    def limit_label(self) -> str:
        """What the route's limit line is, for a plot legend."""
        return "speed limit (inferred from the log)" if self.limits_inferred else "speed limit"

    def limit_at(self, s: ArrayLike) -> np.ndarray:
        """Posted speed limit at positions ``s`` [m/s] (piecewise constant, numpy)."""
        s = np.asarray(s, dtype=float)
        out = np.full(s.shape, self.default_limit_mps)
        for a, b, v in self.limits:
            out = np.where((s >= a) & (s <= b), v, out)
        return out

    def grade_at(self, s: ArrayLike) -> np.ndarray:
        """Grade of the piecewise-linear elevation profile at positions ``s`` [-] (numpy)."""
        d, e = np.asarray(self.elevation_distance_m), np.asarray(self.elevation_m)
        if d.size < 2:
            return np.zeros_like(np.asarray(s, dtype=float))
        g = np.diff(e) / np.diff(d)
        idx = np.clip(np.searchsorted(d, s, side="right") - 1, 0, g.size - 1)
        return g[idx]

    @property
    def net_elevation_change_m(self) -> float:
        """Elevation at the end minus at the start [m] (negative: net descent)."""
        return float(self.elevation_m[-1] - self.elevation_m[0]) if self.elevation_m else 0.0

    @property
    def max_abs_grade(self) -> float:
        """Steepest |grade| of the elevation profile [-]."""
        d, e = np.asarray(self.elevation_distance_m), np.asarray(self.elevation_m)
        return float(np.max(np.abs(np.diff(e) / np.diff(d)))) if d.size > 1 else 0.0

    def describe(self) -> str:
        """A few lines: length, limits, stops, elevation (for ``evplan routes show``)."""
        lines = [
            f"route {self.name}: {m_to_km(self.length_m):.3f} km"
            + (f" — {self.description}" if self.description else "")
        ]
        lines.append(f"  default speed limit {mps_to_kmh(self.default_limit_mps):.0f} km/h")
        for a, b, v in self.limits:
            lines.append(f"  speed limit {mps_to_kmh(v):.0f} km/h from {a:.0f} m to {b:.0f} m")
        for x, dw in self.stops:
            lines.append(f"  stop at {x:.0f} m for {dw:g} s")
        for lt in self.lights:
            lines.append(
                f"  {lt.label()}: at {lt.position_m:.0f} m, green {lt.green_s:g} s, amber "
                f"{lt.amber_s:g} s, red {lt.red_s:g} s (cycle {lt.cycle_s:g} s), green from "
                f"{lt.offset_s:g} s"
            )
        for ch in self.chargers:
            lines.append(
                f"  {ch.label()}: at {m_to_km(ch.position_m):.1f} km, up to "
                f"{w_to_kw(ch.max_power_w):g} kW, {ch.overhead_s:g} s per stop"
            )
        if len(self.elevation_m) > 1:
            lines.append(
                f"  elevation {min(self.elevation_m):.0f}-{max(self.elevation_m):.0f} m, net "
                f"change {self.net_elevation_change_m:+.0f} m, steepest grade "
                f"{self.max_abs_grade * 100:.1f} %"
            )
        if self.source:
            lines.append(f"  source: {self.source}")
        return "\n".join(lines)

    def limit_changes(self) -> list[tuple[float, float, float]]:
        """Positions where the posted limit changes, with the limits before and after
        ``(position_m, before_mps, after_mps)``."""
        pts = np.unique(np.r_[[a for a, _, _ in self.limits], [b for _, b, _ in self.limits]])
        pts = pts[(pts > 0) & (pts < self.length_m)]
        eps = 1e-6
        return [(x, float(self.limit_at(x - eps)), float(self.limit_at(x + eps))) for x in pts]


def _packaged_routes() -> dict[str, Path]:
    return packaged_files("evplan.routes", "data", ".toml")


def available_routes() -> list[str]:
    """Names of the packaged example routes."""
    return list(_packaged_routes())


def load_route(name_or_path: str | Path) -> Route:
    """Load a packaged route by name or a route TOML file by path (:func:`evplan.io.is_path`)."""
    if isinstance(name_or_path, Route):
        return name_or_path
    path, source = resolve(name_or_path, kind="route", suffix=".toml", packaged=_packaged_routes())
    return read_route_text(read_text_file(path), source=source)


class _RouteReader:
    """Route TOML being read: the checks every table's entries go through, with the file
    and the entry in every message."""

    def __init__(self, text: str, source: str):
        self.source = source
        self.data = parse_toml(text, source)
        for table in self.data:
            if table not in _KEYS:
                raise InputError(
                    f"unknown table [{table}].{did_you_mean(table, _KEYS)} Valid: "
                    + ", ".join(f"[{t}]" for t in _KEYS),
                    source=source,
                )

    def check_keys(self, table, entry, where):
        for k in entry:
            if k not in _KEYS[table]:
                hint = did_you_mean(k, sorted(_KEYS[table]))
                raise InputError(f"{where}: unknown key {k!r}.{hint}", source=self.source)

    def num(self, entry, key, where, *, positive=False, nonneg=False, hi=None):
        if key not in entry:
            raise InputError(f"{where}: missing {key}", source=self.source)
        v = entry[key]
        if not is_finite(v):
            raise InputError(f"{where}: {key} must be a number, got {v!r}", source=self.source)
        if positive and v <= 0:
            raise InputError(f"{where}: {key} must be positive, got {v}", source=self.source)
        if nonneg and v < 0:
            raise InputError(f"{where}: {key} must not be negative, got {v}", source=self.source)
        if hi is not None and v > hi:
            raise InputError(
                f"{where}: {key} must be at most {hi:g}, got {v:g}", source=self.source
            )
        return float(v)

    def after_previous(self, x, prev, where, what):
        """``x`` if it lies more than 1 m after the previous entry's position."""
        if x <= prev + 1.0:
            raise InputError(
                f"{where}: position_m ({x:g}) must be more than 1 m after the previous "
                f"{what} ({prev:g} m); {what}s must be sorted",
                source=self.source,
            )
        return x

    def entries(self, name):
        items = self.data.get(name, [])
        if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
            raise InputError(
                f"[[{name}]] must be an array of tables ([[{name}]] headers), got {items!r}"[:300],
                source=self.source,
            )
        return items

    def head(self) -> tuple[dict, float, float, float]:
        """``[route]``: the table, the length [m], the default limit [m/s], the smoothing [m]."""
        head = self.data.get("route", {})
        if not isinstance(head, dict):
            raise InputError("[route] must be a table (a [route] header)", source=self.source)
        self.check_keys("route", head, "[route]")
        length = self.num(head, "length_m", "[route]", positive=True, hi=MAX_LENGTH_M)
        default = (
            kmh_to_mps(
                self.num(head, "default_speed_limit_kmh", "[route]", positive=True, hi=MAX_KMH)
            )
            if "default_speed_limit_kmh" in head
            else kmh_to_mps(50.0)
        )
        smoothing = (
            self.num(head, "smoothing_m", "[route]", positive=True, hi=1000.0)
            if "smoothing_m" in head
            else 15.0
        )
        return head, length, default, smoothing

    def limits(self, length: float) -> list[tuple[float, float, float]]:
        """``[[speed_limit]]``: sorted, non-overlapping segments ``(start_m, end_m, mps)``."""
        limits = []
        prev_end = None
        for i, seg in enumerate(self.entries("speed_limit")):
            where = f"[[speed_limit]] #{i + 1}"
            self.check_keys("speed_limit", seg, where)
            a = self.num(seg, "start_m", where, nonneg=True)
            b = self.num(seg, "end_m", where, positive=True)
            v = self.num(seg, "limit_kmh", where, hi=MAX_KMH)
            if v <= 0:
                raise InputError(
                    f"{where}: limit_kmh must be positive, got {v}", source=self.source
                )
            if b <= a:
                raise InputError(
                    f"{where}: end_m ({b:g}) must be greater than start_m ({a:g})",
                    source=self.source,
                )
            if b > length + 1e-9:
                raise InputError(
                    f"{where}: end_m ({b:g}) is beyond the route end ({length:g} m)",
                    source=self.source,
                )
            if prev_end is not None and a < prev_end - 1e-9:
                raise InputError(
                    f"{where}: starts at {a:g} m, before the previous segment ends "
                    f"({prev_end:g} m); segments must be sorted and must not overlap",
                    source=self.source,
                )
            prev_end = b
            limits.append((a, b, kmh_to_mps(v)))
        return limits

    def stops(self, length: float) -> list[tuple[float, float]]:
        """``[[stop]]``: ``(position_m, dwell_s)``, sorted, inside the route."""
        stops = []
        prev = 0.0
        for i, st in enumerate(self.entries("stop")):
            where = f"[[stop]] #{i + 1}"
            self.check_keys("stop", st, where)
            x = self.num(st, "position_m", where, positive=True)
            dwell = self.num(st, "dwell_s", where, nonneg=True) if "dwell_s" in st else 0.0
            if x >= length - 1e-9:
                raise InputError(
                    f"{where}: position_m ({x:g}) is at or beyond the route end "
                    f"({length:g} m); the trip ends at rest anyway",
                    source=self.source,
                )
            prev = self.after_previous(x, prev, where, "stop")
            stops.append((x, dwell))
        return stops

    def lights(self, length: float, stops) -> list[TrafficLight]:
        """``[[light]]``: sorted, inside the route, not at a stop sign."""
        lights = []
        prev = 0.0
        for i, lt in enumerate(self.entries("light")):
            where = f"[[light]] #{i + 1}"
            self.check_keys("light", lt, where)
            x = self.num(lt, "position_m", where, positive=True)
            green = self.num(lt, "green_s", where, positive=True)
            amber = self.num(lt, "amber_s", where, nonneg=True) if "amber_s" in lt else 3.0
            red = self.num(lt, "red_s", where, nonneg=True)
            offset = self.num(lt, "offset_s", where) if "offset_s" in lt else 0.0
            if "cycle_s" in lt:
                c = self.num(lt, "cycle_s", where, positive=True)
                if abs(c - (green + amber + red)) > 1e-6 * c:
                    raise InputError(
                        f"{where}: cycle_s ({c:g}) must equal green_s + amber_s + red_s "
                        f"({green + amber + red:g}); fix one of them or drop cycle_s",
                        source=self.source,
                    )
            if not 1.0 < x < length - 1.0:
                raise InputError(
                    f"{where}: position_m ({x:g}) must lie inside the route, more than 1 m from "
                    f"its ends (0 and {length:g} m)",
                    source=self.source,
                )
            prev = self.after_previous(x, prev, where, "light")
            near = [p for p, _ in stops if abs(p - x) <= 1.0]
            if near:
                raise InputError(
                    f"{where}: position_m ({x:g}) is within 1 m of the stop sign at {near[0]:g} m; "
                    "a light and a stop sign cannot share a position",
                    source=self.source,
                )
            name = lt.get("name", "")
            if not isinstance(name, str):
                raise InputError(
                    f"{where}: name must be a string, got {name!r}", source=self.source
                )
            lights.append(TrafficLight(x, green, amber, red, offset, name))
        return lights

    def chargers(self, length: float) -> list[Charger]:
        """``[[charger]]``: sorted, inside the route, with a positive power."""
        out, prev = [], 0.0
        for i, ch in enumerate(self.entries("charger")):
            where = f"[[charger]] #{i + 1}"
            self.check_keys("charger", ch, where)
            x = self.num(ch, "position_m", where, positive=True)
            if not 1.0 < x < length - 1.0:
                raise InputError(
                    f"{where}: position_m ({x:g}) must lie inside the route, more than 1 m "
                    f"from its ends (0 and {length:g} m)",
                    source=self.source,
                )
            prev = self.after_previous(x, prev, where, "charger")
            kw = self.num(ch, "max_power_kw", where, positive=True, hi=MAX_CHARGER_KW)
            overhead = (
                self.num(ch, "overhead_s", where, nonneg=True, hi=86400.0)
                if "overhead_s" in ch
                else DEFAULT_CHARGER_OVERHEAD_S
            )
            name = ch.get("name", "")
            if not isinstance(name, str):
                raise InputError(
                    f"{where}: name must be a string, got {name!r}", source=self.source
                )
            out.append(Charger(x, kw_to_w(kw), name, overhead))
        return out

    def elevation(self, length: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``[elevation]``: distances and elevations covering the route, grades ≤ 30 %."""
        elev = self.data.get("elevation", {})
        if not isinstance(elev, dict):
            raise InputError(
                "[elevation] must be a table with distance_m = [...] and elevation_m = [...]",
                source=self.source,
            )
        self.check_keys("elevation", elev, "[elevation]")

        def numbers(key):
            values = elev.get(key, [])
            if not isinstance(values, list) or not all(is_finite(x) for x in values):
                raise InputError(
                    f"[elevation]: {key} must be a list of numbers, got {values!r}",
                    source=self.source,
                )
            return tuple(float(x) for x in values)

        d = numbers("distance_m")
        e = numbers("elevation_m")
        if len(d) != len(e):
            raise InputError(
                f"[elevation]: distance_m has {len(d)} values, elevation_m {len(e)}",
                source=self.source,
            )
        if d:
            if len(d) < 2 or np.any(np.diff(d) <= 0):
                raise InputError(
                    "[elevation]: distance_m must have ≥ 2 strictly increasing values",
                    source=self.source,
                )
            if d[0] > 0 or d[-1] < length:
                raise InputError(
                    f"[elevation]: distance_m must cover 0 to {length:g} m "
                    f"(got {d[0]:g} to {d[-1]:g})",
                    source=self.source,
                )
            g = np.abs(np.diff(e) / np.diff(d))
            if g.max() > 0.3:
                k = int(g.argmax())
                raise InputError(
                    f"[elevation]: grade {g[k] * 100:.0f} % between {d[k]:g} and "
                    f"{d[k + 1]:g} m is beyond 30 %; check the units",
                    source=self.source,
                )
        return d, e


def read_route_text(text: str, source: str = "<route>") -> Route:
    """Parse and validate route TOML text; errors name the table, entry and key."""
    r = _RouteReader(text, source)
    head, length, default, smoothing = r.head()
    stops = r.stops(length)
    d, e = r.elevation(length)
    return Route(
        name=str(head.get("name", Path(source).stem)),
        length_m=length,
        limits=tuple(r.limits(length)),
        default_limit_mps=default,
        stops=tuple(stops),
        elevation_distance_m=d,
        elevation_m=e,
        smoothing_m=smoothing,
        source=source,
        description=str(head.get("description", "")),
        synthetic=bool(head.get("synthetic", False)),
        lights=tuple(r.lights(length, stops)),
        chargers=tuple(r.chargers(length)),
    )
