"""The :class:`DriveCycle`: a prescribed speed trace with optional road data.

Discretisation conventions (used by every consumer of a cycle, the simulator included):

* samples ``k = 0 … N-1`` at times ``time_s[k]``;
* interval ``k`` (``k ≥ 1``) is ``(time_s[k-1], time_s[k]]``, with duration
  ``Δt_k = time_s[k] - time_s[k-1]``;
* the **acceleration** of interval ``k`` is the *backward difference*
  ``(v_k - v_{k-1}) / Δt_k`` (piecewise-constant acceleration, ``acceleration_mps2[0] = 0``);
* the **distance** is the cumulative trapezoidal integral of speed, which is exact for
  piecewise-constant acceleration;
* the speed used for forces in interval ``k`` is the interval mean ``(v_{k-1} + v_k)/2``;
* each interval has **one** grade (:attr:`DriveCycle.interval_grade`): with an elevation
  profile, ``sin θ = Δz/Δs`` of the interval, so the grade work over a trip is exactly
  ``m g Δz``; with sampled grades, the mean of the interval's two samples.

With these conventions the kinetic-energy change over any run of intervals is exactly
``½ m (v_end² - v_start²)``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from evplan.errors import InputError
from evplan.units import kmh_to_mps, m_to_km, mps_to_kmh
from evplan.validate import number

if TYPE_CHECKING:
    import pandas as pd


#: A trace's longest step and span [s], and the most samples a resampled trace may have.
MAX_STEP_S = 86400.0
MAX_DURATION_S = 30 * 86400.0
MAX_SAMPLES = 10_000_000
#: Speeds above this are rejected as absurd [m/s] (250 km/h).
MAX_SPEED_MPS = kmh_to_mps(250.0)
#: Accelerations beyond ±this are rejected as absurd [m/s²] (about 1 g).
MAX_ABS_ACCELERATION_MPS2 = 10.0
#: Head/tail winds beyond ±this are rejected as absurd [m/s] (216 km/h).
MAX_ABS_WIND_MPS = 60.0
#: Road slopes beyond this ``|sin θ|`` are impossible for a vehicle (about 45°).
MAX_ABS_SIN_SLOPE = 0.7
#: Below this speed the vehicle counts as standing still [m/s].
STOP_SPEED_MPS = 1e-3


def _as_array(name: str, values, n: int | None = None) -> np.ndarray:
    raw = np.asarray(values)
    if raw.dtype.kind not in "biuf":
        raise InputError(
            f"must be a sequence of real numbers, got {type(values).__name__} of "
            f"{(raw.dtype.kind == 'U' and 'text') or raw.dtype}",
            source=name,
        )
    if raw.ndim != 1:
        raise InputError(f"must be one-dimensional, got shape {raw.shape}", source=name)
    arr = np.array(raw, dtype=float)
    if n is not None and arr.size != n:
        raise InputError(f"{name} has {arr.size} values but time_s has {n}", source=name)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class CycleStats:
    """Summary statistics of a drive cycle (all SI, units in the names)."""

    duration_s: float
    distance_m: float
    mean_speed_mps: float
    mean_moving_speed_mps: float
    max_speed_mps: float
    idle_fraction: float
    stops: int
    microtrips: int
    max_acceleration_mps2: float
    max_deceleration_mps2: float
    mean_positive_acceleration_mps2: float
    positive_kinetic_energy_mps2: float

    def to_dict(self) -> dict[str, float]:
        """Return the statistics as a plain dict."""
        return dataclasses.asdict(self)


def _cached_array(method: Callable[[DriveCycle], np.ndarray]) -> functools.cached_property:
    """A derived array computed once per cycle (the cycle is immutable) and read-only."""

    def get(self: DriveCycle) -> np.ndarray:
        arr = np.asarray(method(self), dtype=float)
        arr.flags.writeable = False
        return arr

    get.__doc__ = method.__doc__
    get.__name__ = method.__name__
    return functools.cached_property(get)


@dataclass(frozen=True, eq=False)
class DriveCycle:
    """A speed trace to be followed, with optional grade and wind.

    Parameters
    ----------
    name : str
        Short identifier, e.g. ``"udds"``.
    time_s : array_like
        Sample times, strictly increasing [s].
    speed_mps : array_like
        Vehicle speed at each sample, ≥ 0 [m/s].
    grade : array_like, optional
        Road grade (rise over run, ``0.05`` = 5 %) at each sample [-]; zeros if omitted.
        Use :meth:`with_grade_profile` to give grade as a function of distance.
    elevation_m : array_like, optional
        Road elevation at each sample [m], instead of ``grade``: each interval's slope is
        then ``sin θ = Δz/Δs`` (changes while standing still do not enter the physics;
        :func:`evplan.cycles.read_csv` removes them and smooths noisy profiles).
    wind_speed_mps : array_like, optional
        Head-wind speed at each sample, positive against the direction of travel [m/s];
        zeros if omitted.
    provenance : str
        Where the trace comes from.
    surrogate : bool
        True when the trace is a synthetic stand-in for a published cycle.
    notes : tuple of str
        What was done to the data on reading (e.g. elevation smoothing), one line each.

    Notes
    -----
    See the module docstring for the finite-difference and integration conventions.
    """

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    grade: np.ndarray | None = None
    wind_speed_mps: np.ndarray | None = None
    provenance: str = ""
    surrogate: bool = False
    elevation_m: np.ndarray | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise InputError(f"name must be a string, got {type(self.name).__name__}")
        t = _as_array("time_s", self.time_s)
        n = t.size
        v = _as_array("speed_mps", self.speed_mps, n)
        w = _as_array(
            "wind_speed_mps",
            np.zeros(n) if self.wind_speed_mps is None else self.wind_speed_mps,
            n,
        )
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "speed_mps", v)
        object.__setattr__(self, "wind_speed_mps", w)
        object.__setattr__(self, "notes", tuple(str(x) for x in self.notes))
        if self.elevation_m is not None:
            if self.grade is not None:
                raise InputError(f"cycle {self.name!r}: give grade or elevation_m, not both")
            z = _as_array("elevation_m", self.elevation_m, n)
            object.__setattr__(self, "elevation_m", z)
            validate_trace(self.name, t, v, np.zeros(n), w)
            validate_elevation(self.name, z, self.distance_m)
            ig = self.interval_grade
            g = np.concatenate([ig[:1], ig]) if ig.size else np.zeros(n)
            g.setflags(write=False)
            object.__setattr__(self, "grade", g)
        else:
            g = _as_array("grade", np.zeros(n) if self.grade is None else self.grade, n)
            object.__setattr__(self, "grade", g)
            validate_trace(self.name, t, v, g, w)

    # ----------------------------------------------------------------- derived
    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.time_s.size)

    @_cached_array
    def dt_s(self) -> np.ndarray:
        """Interval durations ``Δt_k``, length ``N-1`` [s]."""
        return np.diff(self.time_s)

    @property
    def duration_s(self) -> float:
        """Last minus first sample time [s]."""
        return float(self.time_s[-1] - self.time_s[0])

    @_cached_array
    def interval_speed_mps(self) -> np.ndarray:
        """Mean speed of each interval, ``(v_{k-1}+v_k)/2``, length ``N-1`` [m/s]."""
        return 0.5 * (self.speed_mps[1:] + self.speed_mps[:-1])

    @_cached_array
    def interval_grade(self) -> np.ndarray:
        """The grade (rise over run, ``tan θ``) of each interval, length ``N-1`` [-].

        From an elevation profile: ``tan θ`` of ``sin θ = Δz/Δs`` (the slope along the
        road), so that ``Σ m g sin θ Δs = m g Δz``. From sampled grades: the mean of the
        interval's two samples.
        """
        if self.elevation_m is not None:
            return elevation_grades(self.distance_m, self.elevation_m)
        return 0.5 * (self.grade[1:] + self.grade[:-1])

    @_cached_array
    def interval_wind_speed_mps(self) -> np.ndarray:
        """Mean head wind of each interval, length ``N-1`` [m/s]."""
        return 0.5 * (self.wind_speed_mps[1:] + self.wind_speed_mps[:-1])

    def road_elevation_m(self) -> np.ndarray:
        """Elevation at each sample [m]: the given profile, or the integral of the grade.

        For sampled grades, ``z_k = Σ sin θ_j Δs_j`` over the intervals up to ``k``
        (starting at 0), the profile that gives the same grade work.
        """
        if self.elevation_m is not None:
            return self.elevation_m
        g = self.interval_grade
        dz = g / np.sqrt(1 + g**2) * self.interval_speed_mps * self.dt_s
        return np.concatenate([[0.0], np.cumsum(dz)])

    @_cached_array
    def acceleration_mps2(self) -> np.ndarray:
        """Backward-difference acceleration ``(v_k - v_{k-1})/Δt_k``; 0 at ``k = 0`` [m/s²]."""
        a = np.zeros(self.n_samples)
        a[1:] = np.diff(self.speed_mps) / self.dt_s
        return a

    @_cached_array
    def distance_m(self) -> np.ndarray:
        """Cumulative distance by the trapezoidal rule, starting at 0 [m]."""
        d = np.zeros(self.n_samples)
        d[1:] = np.cumsum(self.interval_speed_mps * self.dt_s)
        return d

    @property
    def total_distance_m(self) -> float:
        """Total distance travelled [m]."""
        return float(self.distance_m[-1])

    def stats(self) -> CycleStats:
        """Compute :class:`CycleStats` for this cycle.

        Idle fraction is the time spent in intervals that start and end at standstill,
        divided by the duration. Mean positive acceleration averages the intervals
        with ``a > 0.1 m/s²``. A *stop* is a transition from moving to standstill;
        positive kinetic energy (PKE) is ``Σ max(v_k² - v_{k-1}², 0) / distance`` [m/s²].
        """
        v, dt = self.speed_mps, self.dt_s
        stopped = v <= STOP_SPEED_MPS
        idle = stopped[1:] & stopped[:-1]
        idle_time = float(np.sum(dt[idle]))
        dist = self.total_distance_m
        duration = self.duration_s
        moving_time = duration - idle_time
        a = self.acceleration_mps2[1:]
        pos = a > 0.1  # the usual threshold for 'accelerating' in cycle statistics
        stops = int(np.sum(stopped[1:] & ~stopped[:-1]))
        pke = float(np.sum(np.maximum(np.diff(v**2), 0.0)) / dist) if dist > 0 else 0.0
        return CycleStats(
            duration_s=duration,
            distance_m=dist,
            mean_speed_mps=dist / duration if duration > 0 else 0.0,
            mean_moving_speed_mps=dist / moving_time if moving_time > 0 else 0.0,
            max_speed_mps=float(v.max()),
            idle_fraction=idle_time / duration if duration > 0 else 0.0,
            stops=stops,
            microtrips=len(self.microtrip_bounds()),
            max_acceleration_mps2=float(a.max(initial=0.0)),
            max_deceleration_mps2=float(-a.min(initial=0.0)),
            mean_positive_acceleration_mps2=float(a[pos].mean()) if pos.any() else 0.0,
            positive_kinetic_energy_mps2=pke,
        )

    # -------------------------------------------------------------- operations
    def replace(self, **changes: Any) -> DriveCycle:
        """A copy with ``changes`` (keyword: field name -> new value), validated again."""
        fields = {
            "name": self.name,
            "time_s": self.time_s,
            "speed_mps": self.speed_mps,
            "grade": self.grade,
            "wind_speed_mps": self.wind_speed_mps,
            "provenance": self.provenance,
            "surrogate": self.surrogate,
            "elevation_m": self.elevation_m,
            "notes": self.notes,
        }
        if self.elevation_m is not None:
            fields["grade"] = None  # derived from the elevation
        fields.update(changes)
        return DriveCycle(**fields)

    def with_grade_profile(
        self,
        distance_m: ArrayLike | None,
        grade: ArrayLike | None = None,
        *,
        function: Callable | None = None,
    ) -> DriveCycle:
        """Return a copy whose grade is given as a function of distance.

        Parameters
        ----------
        distance_m : array_like or None
            Distances of the grade breakpoints [m] (with ``grade``), linearly interpolated
            and held constant beyond the ends.
        grade : array_like, optional
            Grade at each breakpoint [-].
        function : callable, optional
            Alternatively ``function(distance_m) -> grade``, evaluated at every sample.
        """
        d = self.distance_m
        if function is not None:
            g = np.asarray(function(d), dtype=float) * np.ones_like(d)
        else:
            dd = np.asarray(distance_m, dtype=float)
            if dd.size < 1 or np.any(np.diff(dd) <= 0):
                raise InputError("grade breakpoints must be strictly increasing in distance")
            g = np.interp(d, dd, np.asarray(grade, dtype=float))
        return self.replace(grade=g, elevation_m=None)

    def resample(self, dt_s: float) -> DriveCycle:
        """Linearly interpolate all signals onto a uniform grid of step ``dt_s`` [s].

        The last sample is kept at the original end time, so the duration is unchanged.
        """
        dt_s = number(dt_s, "dt_s", lo=0.0, lo_open=True, unit="s")
        t0, t1 = self.time_s[0], self.time_s[-1]
        if dt_s > t1 - t0:
            raise InputError(
                f"a step of {dt_s:g} s is longer than the cycle ({t1 - t0:g} s)", source="dt_s"
            )
        if (t1 - t0) / dt_s > MAX_SAMPLES:
            raise InputError(
                f"a step of {dt_s:g} s gives {(t1 - t0) / dt_s:.3g} samples, more than "
                f"{MAX_SAMPLES:.0e}; use at least {(t1 - t0) / MAX_SAMPLES:.3g} s",
                source="dt_s",
            )
        t = np.arange(t0, t1, dt_s)
        if t1 - t[-1] > 1e-9 * max(1.0, dt_s):
            t = np.append(t, t1)
        else:
            t[-1] = t1

        def interp(y):
            return np.interp(t, self.time_s, y)

        speed, wind = interp(self.speed_mps), interp(self.wind_speed_mps)
        if self.elevation_m is None:
            return self.replace(
                time_s=t, speed_mps=speed, wind_speed_mps=wind, grade=interp(self.grade)
            )
        # elevation is a property of the road: read it at the new samples' positions (in
        # time it would climb while the vehicle hardly moves, a wall)
        d, first = np.unique(self.distance_m, return_index=True)
        flat = self.replace(
            time_s=t, speed_mps=speed, wind_speed_mps=wind, elevation_m=None, grade=np.zeros(t.size)
        )
        z = np.interp(flat.distance_m, d, np.asarray(self.elevation_m)[first])
        return flat.replace(grade=None, elevation_m=z)

    def repeat(self, n: int) -> DriveCycle:
        """Return the cycle driven ``n`` times back to back (see :func:`concat`)."""
        from evplan.validate import number

        n = int(number(n, "repeat count", lo=1, hi=10_000, integer=True, source="repeat"))
        return concat([self] * n, name=f"{self.name}x{n}" if n > 1 else self.name)

    def microtrip_bounds(self) -> list[tuple[int, int]]:
        """Sample index ranges ``(start, end)`` (inclusive) of the micro-trips.

        A micro-trip is one stop-to-stop drive: it starts at the last standstill sample
        before the vehicle moves and ends at the first standstill sample after it, so
        consecutive micro-trips are separated by the dwell between them. A cycle that
        starts or ends in motion has a first/last micro-trip that starts/ends there.
        """
        stopped = self.speed_mps <= STOP_SPEED_MPS
        bounds = []
        k, n = 0, self.n_samples
        while k < n - 1:
            # find the next moving sample
            while k < n and stopped[k]:
                k += 1
            if k >= n:
                break
            start = max(k - 1, 0)
            while k < n and not stopped[k]:
                k += 1
            end = min(k, n - 1)
            bounds.append((start, end))
        return bounds

    def microtrips(self) -> list[DriveCycle]:
        """Split into stop-to-stop micro-trips (see :meth:`microtrip_bounds`).

        Each returned cycle keeps the original time stamps (it does not restart at 0).
        """
        out = []
        for i, (s, e) in enumerate(self.microtrip_bounds()):
            out.append(
                self.replace(
                    name=f"{self.name}[{i}]",
                    time_s=self.time_s[s : e + 1],
                    speed_mps=self.speed_mps[s : e + 1],
                    wind_speed_mps=self.wind_speed_mps[s : e + 1],
                    **(
                        {"elevation_m": self.elevation_m[s : e + 1]}
                        if self.elevation_m is not None
                        else {"grade": self.grade[s : e + 1]}
                    ),
                )
            )
        return out

    def to_frame(self) -> pd.DataFrame:
        """Return the trace as a DataFrame with unit-suffixed columns."""
        import pandas as pd

        cols = {
            "time_s": self.time_s,
            "speed_mps": self.speed_mps,
            "distance_m": self.distance_m,
            "acceleration_mps2": self.acceleration_mps2,
            "grade": self.grade,
            "wind_speed_mps": self.wind_speed_mps,
        }
        if self.elevation_m is not None:
            cols["elevation_m"] = self.elevation_m
        return pd.DataFrame(cols)

    def __repr__(self) -> str:
        s = self.stats()
        tag = " (surrogate)" if self.surrogate else ""
        return (
            f"DriveCycle({self.name!r}{tag}: {self.n_samples} samples, {s.duration_s:.0f} s, "
            f"{m_to_km(s.distance_m):.3f} km, max {mps_to_kmh(s.max_speed_mps):.1f} km/h)"
        )


def validate_trace(
    name: str,
    t: np.ndarray,
    v: np.ndarray,
    g: np.ndarray,
    w: np.ndarray,
    *,
    source: str | None = None,
    rows: np.ndarray | None = None,
) -> None:
    """Check a trace and raise :class:`InputError` at the first bad sample.

    Parameters
    ----------
    name : str
        Cycle name used in messages when ``source`` is not given.
    t, v, g, w : numpy.ndarray
        Time [s], speed [m/s], grade [-] and wind speed [m/s].
    source : str, optional
        File the data came from (used in messages).
    rows : array_like of int, optional
        File line number of each sample (used in messages).
    """
    src = source or f"cycle {name!r}"

    def where(k):
        return int(rows[k]) if rows is not None else None

    def label(k):
        return "" if rows is not None else f"sample {k} (t = {t[k]:g} s): "

    if t.size < 2:
        raise InputError(
            f"a drive cycle needs at least 2 samples, got {t.size}", source=src, row=None
        )
    for arr, what in ((t, "time"), (v, "speed"), (g, "grade"), (w, "wind speed")):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            k = bad[0]
            raise InputError(
                f"{label(k)}{what} is not a finite number ({arr[k]})", source=src, row=where(k)
            )
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = bad[0] + 1
        kind = "duplicate time stamp" if dt[bad[0]] == 0 else "time goes backwards"
        raise InputError(
            f"{label(k)}{kind}: t = {t[k]:g} s after t = {t[k - 1]:g} s; "
            "time must be strictly increasing",
            source=src,
            row=where(k),
        )
    bad = np.flatnonzero(dt > MAX_STEP_S)
    if bad.size:
        k = bad[0] + 1
        raise InputError(
            f"{label(k)}a step of {dt[bad[0]]:.3g} s (more than a day) from t = {t[k - 1]:g} s; "
            "check the time column and its unit",
            source=src,
            row=where(k),
        )
    if t[-1] - t[0] > MAX_DURATION_S:
        raise InputError(
            f"the trace spans {t[-1] - t[0]:.3g} s, more than 30 days; check the time column",
            source=src,
        )
    bad = np.flatnonzero(v < 0)
    if bad.size:
        k = bad[0]
        raise InputError(f"{label(k)}negative speed {v[k]:g} m/s", source=src, row=where(k))
    bad = np.flatnonzero(v > MAX_SPEED_MPS)
    if bad.size:
        k = bad[0]
        raise InputError(
            f"{label(k)}speed {mps_to_kmh(v[k]):.1f} km/h exceeds 250 km/h; check the speed unit "
            "of the column",
            source=src,
            row=where(k),
        )
    a = np.diff(v) / dt
    bad = np.flatnonzero(np.abs(a) > MAX_ABS_ACCELERATION_MPS2)
    if bad.size:
        k = bad[0] + 1
        raise InputError(
            f"{label(k)}acceleration {a[bad[0]]:.2f} m/s² is beyond ±{MAX_ABS_ACCELERATION_MPS2:g}"
            " m/s² (about 1 g); check the time and speed units",
            source=src,
            row=where(k),
        )
    bad = np.flatnonzero(np.abs(g) > 1.0)
    if bad.size:
        k = bad[0]
        raise InputError(
            f"{label(k)}grade {g[k]:g} is beyond ±1 (45°); grade is rise over run "
            "(0.05 = 5 %): give percent in a grade_percent column",
            source=src,
            row=where(k),
        )
    bad = np.flatnonzero(np.abs(w) > MAX_ABS_WIND_MPS)
    if bad.size:
        k = bad[0]
        raise InputError(
            f"{label(k)}wind speed {w[k]:g} m/s is beyond ±{MAX_ABS_WIND_MPS:g} m/s "
            f"({mps_to_kmh(MAX_ABS_WIND_MPS):.0f} km/h); check the wind column and its unit",
            source=src,
            row=where(k),
        )


def slope_sin(distance_m: np.ndarray, elevation_m: np.ndarray) -> np.ndarray:
    """``sin θ = Δz/Δs`` of each interval along the road (0 where ``Δs = 0``) [-]."""
    ds, dz = np.diff(distance_m), np.diff(elevation_m)
    return np.divide(dz, ds, out=np.zeros(ds.size), where=ds > 0)


def tan_of_sin(sin):
    """``tan θ`` of ``sin θ`` [-], for NumPy or CasADi (the optimiser's stage gives a
    route interval's rise over its run the same way)."""
    return sin / (1 - sin**2) ** 0.5


def elevation_grades(distance_m: np.ndarray, elevation_m: np.ndarray) -> np.ndarray:
    """The grade (``tan θ``) of each interval of an elevation profile along the road,
    ``sin θ = Δz/Δs`` within :data:`MAX_ABS_SIN_SLOPE` (0 where ``Δs = 0``) [-]."""
    s = np.clip(slope_sin(distance_m, elevation_m), -MAX_ABS_SIN_SLOPE, MAX_ABS_SIN_SLOPE)
    return tan_of_sin(s)


def validate_elevation(
    name: str,
    z: ArrayLike,
    distance_m: ArrayLike | None = None,
    *,
    source: str | None = None,
    rows: np.ndarray | None = None,
    column: str = "elevation_m",
) -> None:
    """Reject elevation profiles that no road has: non-finite, absurd, or too steep.

    Parameters
    ----------
    name : str
        Cycle name used in messages when ``source`` is not given.
    z : numpy.ndarray
        Elevation at each sample [m].
    distance_m : numpy.ndarray, optional
        Distance at each sample [m]; with it, slopes steeper than
        :data:`MAX_ABS_SIN_SLOPE` are refused too.
    source, rows, column
        File, file line of each sample, and column name for the messages.
    """
    src = source or f"cycle {name!r}"
    bad = np.flatnonzero(~np.isfinite(z) | (np.abs(z) > 12000))
    if bad.size:
        k = bad[0]
        raise InputError(
            f"column {column!r}: elevation {z[k]:g} m is not a plausible road elevation "
            "(|z| ≤ 12 000 m)",
            source=src,
            row=int(rows[k]) if rows is not None else None,
        )
    if distance_m is None:
        return
    sin_slope = slope_sin(distance_m, z)
    bad = np.flatnonzero(np.abs(sin_slope) > MAX_ABS_SIN_SLOPE)
    if bad.size:
        k = bad[0] + 1
        raise InputError(
            f"column {column!r}: the elevation changes by {z[k] - z[k - 1]:+.2f} m while the "
            f"vehicle moves {distance_m[k] - distance_m[k - 1]:.2f} m, a slope of "
            f"{np.degrees(np.arcsin(np.clip(sin_slope[k - 1], -1, 1))):.0f}°; no road is that "
            "steep: check the elevation unit and the speed column (or smooth over a longer "
            "window)",
            source=src,
            row=int(rows[k]) if rows is not None else None,
        )


def concat(cycles: list[DriveCycle], name: str | None = None) -> DriveCycle:
    """Join cycles end to end.

    Each following cycle is shifted in time so that its first sample coincides with the
    last sample of the one before; the shared sample appears once, so durations add up.
    The speeds at each joint must agree (e.g. both at rest).

    Parameters
    ----------
    cycles : list of DriveCycle
        At least one cycle.
    name : str, optional
        Name of the result (default: names joined with ``+``).
    """
    if not cycles:
        raise InputError("concat needs at least one cycle")
    with_elevation = any(c.elevation_m is not None for c in cycles)
    z0 = cycles[0].road_elevation_m()
    z = [z0]
    t, v, g, w = (
        [cycles[0].time_s],
        [cycles[0].speed_mps],
        [cycles[0].grade],
        [cycles[0].wind_speed_mps],
    )
    end = cycles[0].time_s[-1]
    prev = cycles[0]
    for c in cycles[1:]:
        if abs(c.speed_mps[0] - prev.speed_mps[-1]) > 1e-9:
            raise InputError(
                f"cannot join {prev.name!r} (ends at {prev.speed_mps[-1]:.3f} m/s) to "
                f"{c.name!r} (starts at {c.speed_mps[0]:.3f} m/s): speeds must agree at the joint"
            )
        t.append(c.time_s[1:] - c.time_s[0] + end)
        v.append(c.speed_mps[1:])
        zc = c.road_elevation_m()
        z.append(zc[1:] - zc[0] + z[-1][-1])
        g.append(c.grade[1:])
        w.append(c.wind_speed_mps[1:])
        end = t[-1][-1]
        prev = c
    return DriveCycle(
        name=name or "+".join(c.name for c in cycles),
        time_s=np.concatenate(t),
        speed_mps=np.concatenate(v),
        grade=None if with_elevation else np.concatenate(g),
        elevation_m=np.concatenate(z) if with_elevation else None,
        wind_speed_mps=np.concatenate(w),
        provenance="; ".join(dict.fromkeys(c.provenance for c in cycles if c.provenance)),
        surrogate=any(c.surrogate for c in cycles),
        notes=tuple(dict.fromkeys(n for c in cycles for n in c.notes)),
    )
