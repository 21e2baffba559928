"""Where and when a drive passes a route's traffic lights: the checks every plan and
baseline goes through (numpy only).

A drive passes a light at the *last* time it is at the light's position (it leaves then),
so a drive that stands at red and leaves on green passes on green. Below
:data:`STOPPED_MPS` at the light it counts as stopped there.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from evplan.cycles import DriveCycle
from evplan.routes.route import TrafficLight

#: Below this speed at a light's position a drive counts as stopped there [m/s].
STOPPED_MPS = 0.5


def times_at(cycle: DriveCycle, positions_m) -> np.ndarray:
    """When ``cycle`` first reaches each position [s] (NaN where it never does)."""
    d, t = cycle.distance_m, cycle.time_s
    out = []
    for x in np.atleast_1d(positions_m):
        k = int(np.searchsorted(d, x - 1e-6))
        if k >= d.size:
            out.append(math.nan)
        elif k == 0 or d[k] == d[k - 1]:
            out.append(float(t[k]))
        else:
            out.append(float(t[k - 1] + (x - d[k - 1]) / (d[k] - d[k - 1]) * (t[k] - t[k - 1])))
    return np.asarray(out)


def speed_at(cycle: DriveCycle, x: float) -> float:
    """Speed of ``cycle`` when it reaches position ``x`` [m/s] (the lowest, if it stands)."""
    d, v = cycle.distance_m, cycle.speed_mps
    near = np.abs(d - x) < 0.05
    if near.any():
        return float(v[near].min())
    return float(np.interp(x, d, v))


def crossings(cycle: DriveCycle, lights: tuple[TrafficLight, ...]) -> pd.DataFrame:
    """Each light as ``cycle`` passes it: time, speed, green or not, stopped or not.

    The passing time is the *last* time the drive is at the light (it leaves then), so a
    drive that stands at a red light and leaves on green passes on green.
    """
    d, t = cycle.distance_m, cycle.time_s
    rows = []
    for lt in lights:
        at = np.flatnonzero(np.abs(d - lt.position_m) < 0.05)
        t_pass = float(t[at[-1]]) if at.size else float(times_at(cycle, lt.position_m)[0])
        v = speed_at(cycle, lt.position_m)
        rows.append(
            {
                "light": lt.label(),
                "position_m": lt.position_m,
                "passing_time_s": t_pass,
                "speed_mps": v,
                "green": passes_on_green(lt, t_pass),
                "stopped": v < STOPPED_MPS,
            }
        )
    return pd.DataFrame(rows, columns=CROSSING_COLUMNS)


#: Columns of :func:`crossings`.
CROSSING_COLUMNS = ("light", "position_m", "passing_time_s", "speed_mps", "green", "stopped")


#: A passing time this close after a green onset counts as green (round-off of the
#: solver and of the stop-and-wait drives, which leave exactly at the onset) [s].
GREEN_TOLERANCE_S = 1e-4


def passes_on_green(lt: TrafficLight, t: float) -> bool:
    return bool(math.isfinite(t) and lt.is_green(t + GREEN_TOLERANCE_S))


def red_light_stops(cycle: DriveCycle, lights) -> int:
    c = crossings(cycle, lights)
    return int(c["stopped"].sum()) if len(c) else 0
