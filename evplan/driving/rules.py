"""Rule drivers: how a typical driver drives a route, to quote a plan's saving against.

* :func:`reference_drive`: at the posted limit, a typical driver's accelerations, stopping
  for every stop sign and every lower limit ahead;
* :func:`stop_at_red_drive`: the same driver, who stops at each traffic light it would
  meet on amber or red and leaves when it turns green.

:func:`on_road` puts a drive on the road the optimiser sees (its grade function), so a
baseline and a plan are simulated on the same road.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from evplan.cycles import DriveCycle
from evplan.cycles.cycle import elevation_grades
from evplan.errors import InputError
from evplan.routes.route import Route
from evplan.routes.signals import times_at

#: The route reference drive: accelerations of a typical (not an eco) driver [m/s²].
REFERENCE_ACCELERATION_MPS2 = 1.2
REFERENCE_DECELERATION_MPS2 = 1.5


def reference_drive(
    route: Route,
    *,
    speed_factor: float = 1.0,
    acceleration_mps2: float = REFERENCE_ACCELERATION_MPS2,
    deceleration_mps2: float = REFERENCE_DECELERATION_MPS2,
    grade_fn: Callable | None = None,
) -> DriveCycle:
    """A typical drive of a route, to quote an eco-driving saving against.

    The driver goes at the posted limit (times ``speed_factor``), accelerates at
    ``acceleration_mps2`` and brakes at ``deceleration_mps2`` for every stop and every
    lower limit ahead, stops for each dwell time. Built on a 1-m grid (forward pass to
    the limit, backward pass for the braking), timed by the trapezoidal rule.
    ``grade_fn`` (position -> grade) is the one the optimiser used, so both drives see
    the same road.

    Returns
    -------
    DriveCycle
    """
    s = np.linspace(0.0, route.length_m, int(np.ceil(route.length_m)) + 1)
    ds = np.diff(s)
    v = speed_factor * route.limit_at(s).astype(float)
    stops = {int(np.argmin(np.abs(s - x))): dw for x, dw in route.stops}
    rest = {0, s.size - 1, *stops}
    at_rest = np.zeros(s.size, dtype=bool)
    at_rest[list(rest)] = True
    u = np.where(at_rest, 0.0, v**2)  # the speed squared: the passes are linear in it
    # accelerate to the limit: u_i = min over j <= i of (u_j + 2 a (s_i - s_j)), the
    # recurrence u_{i+1} = min(u_{i+1}, u_i + 2 a ds_i) solved at once as a running minimum
    u = 2 * acceleration_mps2 * s + np.minimum.accumulate(u - 2 * acceleration_mps2 * s)
    # brake for what lies ahead: u_i = min over j >= i of (u_j + 2 b (s_j - s_i))
    tail = (u + 2 * deceleration_mps2 * s)[::-1]
    u = np.minimum.accumulate(tail)[::-1] - 2 * deceleration_mps2 * s
    v = np.where(at_rest, 0.0, np.sqrt(np.maximum(u, 0.0)))
    dt = 2 * ds / np.maximum(v[1:] + v[:-1], 1e-9)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    times, speeds = [t], [v]
    for i, dwell in sorted(stops.items()):  # hold at the stop: shift everything after it
        if dwell > 0:
            times.append(np.array([t[i] + dwell]))
            speeds.append(np.array([0.0]))
            t = np.where(np.arange(t.size) > i, t + dwell, t)
    times[0] = t
    order = np.argsort(np.concatenate(times), kind="stable")
    tt, vv = np.concatenate(times)[order], np.concatenate(speeds)[order]
    cycle = DriveCycle(
        name=f"{route.name}_reference",
        time_s=tt,
        speed_mps=vv,
        provenance=(
            f"reference drive of route {route.name}: at "
            + (
                "the posted limit"
                if speed_factor == 1
                else f"{speed_factor:.1%} of the posted limit"
            )
            + f", accelerating at "
            f"{acceleration_mps2:g} m/s² and braking at {deceleration_mps2:g} m/s², "
            "stopping for each dwell"
        ),
    )
    return cycle if grade_fn is None else on_road(cycle, grade_fn)


def reference_drive_lasting(
    route: Route, duration_s: float, *, grade_fn: Callable | None = None
) -> DriveCycle | None:
    """The reference driver of :func:`reference_drive`, at one fraction of every posted
    limit, taking ``duration_s`` [s] (to 0.1 s): the baseline at a plan's own trip time.
    None when the drive at the limit already takes that long or longer (a slower plan
    than the limit drive is the only way to compare at one time; a faster one has none).
    """

    def duration(k: float) -> float:
        try:
            return reference_drive(route, speed_factor=k).duration_s
        except InputError:  # so slow that the trace is longer than a cycle may be
            return math.inf

    if duration(1.0) >= duration_s:
        return None
    lo, hi = 1e-3, 1.0  # duration falls as the factor grows
    if duration(lo) < duration_s:
        return None
    # the cruise takes 1/k as long: k <- k d(k)/T, safeguarded by the bracket (bisection
    # where that leaves it); 4-6 drives where bisection took 22 (1.5 s on long_highway)
    k = hi * duration(hi) / duration_s
    while hi - lo > 1e-6:
        if not lo < k < hi:
            k = 0.5 * (lo + hi)
        d = duration(k)
        if abs(d - duration_s) < 0.1:
            break
        lo, hi = (k, hi) if d > duration_s else (lo, k)
        k = k * d / duration_s if math.isfinite(d) else 0.5 * (lo + hi)
    return reference_drive(route, speed_factor=k, grade_fn=grade_fn)


@dataclasses.dataclass(frozen=True)
class GradedRoad:
    """A road's grade [-] and elevation [m] as functions of the position [m] (the
    elevation's slope is the grade): called, the grade. :func:`on_road` and
    :func:`interval_grade` give an interval its rise over its run, as the optimiser's
    stage does, so that an interval of any length climbs what the road climbs."""

    grade: Callable
    elevation_m: Callable

    def __call__(self, s):
        return self.grade(s)


def _at(fn: Callable, d: np.ndarray) -> np.ndarray:
    if hasattr(fn, "map"):  # a casadi.Function: one mapped call
        return np.asarray(fn.map(d.size)(d.reshape(1, -1)), dtype=float).ravel()
    return np.asarray(fn(d), dtype=float).ravel()


def on_road(cycle: DriveCycle, grade_fn: Callable) -> DriveCycle:
    """``cycle`` on the road the optimiser sees (elevation data of the cycle replaced):
    ``grade_fn`` (position -> grade) at its distances, or a :class:`GradedRoad`'s
    elevation there (each interval's grade its rise over its run)."""
    d = np.asarray(cycle.distance_m, dtype=float)
    if isinstance(grade_fn, GradedRoad):
        return cycle.replace(grade=None, elevation_m=_at(grade_fn.elevation_m, d))
    return cycle.replace(elevation_m=None, grade=_at(grade_fn, d))


def interval_grade(grade_fn: Callable, s0: float, s1: float) -> float:
    """The grade (``tan θ``) of the interval from ``s0`` to ``s1`` [m] as
    :attr:`DriveCycle.interval_grade` gives it on :func:`on_road`'s drive [-]."""
    if isinstance(grade_fn, GradedRoad):
        z = [float(grade_fn.elevation_m(s)) for s in (s0, s1)]
        return float(elevation_grades(np.array([s0, s1]), np.array(z))[0])
    return 0.5 * (float(grade_fn(s0)) + float(grade_fn(s1)))


def stop_at_red_drive(
    route: Route,
    *,
    acceleration_mps2: float | None = None,
    deceleration_mps2: float | None = None,
    grade_fn: Callable | None = None,
) -> tuple[DriveCycle, int]:
    """The rule driver: at the limit, stopping at each light it would meet on amber/red.

    The driver of :func:`reference_drive` (the posted limit, a typical
    driver's accelerations), who looks at each light in turn: when the light is not green
    at the moment it would arrive at the limit, it brakes to a stop there and leaves
    when the light turns green. Returns the drive and the number of red-light stops.
    """
    kw = {}
    if acceleration_mps2 is not None:
        kw["acceleration_mps2"] = acceleration_mps2
    if deceleration_mps2 is not None:
        kw["deceleration_mps2"] = deceleration_mps2
    extra: list[tuple[float, float]] = []
    for lt in route.lights:
        trial = dataclasses.replace(route, stops=tuple(sorted([*route.stops, *extra])))
        t_arrive = times_at(reference_drive(trial, **kw), lt.position_m)[0]
        if lt.is_green(t_arrive):
            continue
        # it stops: the arrival at rest is later than the arrival at speed
        stop_trial = dataclasses.replace(
            route, stops=tuple(sorted([*route.stops, *extra, (lt.position_m, 0.0)]))
        )
        t_rest = times_at(reference_drive(stop_trial, **kw), lt.position_m)[0]
        extra.append((lt.position_m, lt.next_green_s(t_rest) - t_rest))
    final = dataclasses.replace(route, stops=tuple(sorted([*route.stops, *extra])))
    cycle = reference_drive(final, grade_fn=grade_fn, **kw)
    cycle = cycle.replace(
        name=f"{route.name}_stop_at_red",
        provenance=cycle.provenance + "; stops at each light met on amber or red until green",
    )
    return cycle, len(extra)
