"""Elevation profiles from real data: changes at rest removed, noise smoothed over distance.

Logged elevation (GPS, barometric) is noisy — a few tenths of a metre from sample to
sample — and it changes while the vehicle stands (GPS drift, a lift, a ferry). Used as it
is, the noise becomes absurd grades at low speed and the changes at rest become climbs
that no road has. :func:`clean_elevation` makes a road profile of it in two steps:

1. **At rest.** Elevation changes over intervals in which the vehicle does not move
   (``Δs = 0``) are removed: the profile is ``z_0 + Σ Δz`` over the moving intervals only.
   How much was removed is reported.
2. **Smoothing over distance.** The profile, a function of distance, is interpolated onto a
   uniform distance grid and averaged over a centred moving window of ``window_m`` metres
   (default :data:`DEFAULT_ELEVATION_WINDOW_M`). Near the ends the profile is continued by
   point reflection (``z(−s) = 2 z(0) − z(s)``), which leaves the end elevations and any
   straight-line profile unchanged, so the net climb of the trip and its grade work
   ``m g Δz`` are kept exactly. ``window_m = 0`` switches smoothing off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evplan.errors import InputError

#: Default length of the elevation smoothing window [m].
DEFAULT_ELEVATION_WINDOW_M = 100.0


@dataclass(frozen=True)
class ElevationCleaning:
    """What :func:`clean_elevation` did (all in metres)."""

    window_m: float
    removed_at_rest_m: float  # sum of |Δz| over intervals at rest
    net_removed_at_rest_m: float  # their sum with sign
    max_smoothing_change_m: float  # largest |smoothed − unsmoothed|
    rms_smoothing_change_m: float

    def notes(self) -> list[str]:
        """One line per step that changed something."""
        out = []
        if self.removed_at_rest_m > 0:
            out.append(
                f"elevation: {self.removed_at_rest_m:.2f} m of change while standing still "
                f"removed (net {self.net_removed_at_rest_m:+.2f} m; GPS drift, a lift?)"
            )
        if self.window_m > 0 and self.max_smoothing_change_m > 0:
            out.append(
                f"elevation: smoothed over distance with a {self.window_m:g} m centred moving "
                f"average (changed by up to {self.max_smoothing_change_m:.2f} m, RMS "
                f"{self.rms_smoothing_change_m:.2f} m; net climb kept)"
            )
        return out


def clean_elevation(
    distance_m: np.ndarray, elevation_m: np.ndarray, window_m: float = DEFAULT_ELEVATION_WINDOW_M
) -> tuple[np.ndarray, ElevationCleaning]:
    """A road elevation profile from sampled elevations (see the module docstring).

    Parameters
    ----------
    distance_m : numpy.ndarray
        Cumulative distance at each sample, non-decreasing [m].
    elevation_m : numpy.ndarray
        Raw elevation at each sample [m].
    window_m : float
        Length of the centred moving-average window [m]; 0 for none.

    Returns
    -------
    (elevation_m, ElevationCleaning)
        The cleaned elevation at each sample [m] (equal at samples of equal distance) and
        a record of what was changed.
    """
    d = np.asarray(distance_m, float)
    z = np.asarray(elevation_m, float)
    try:
        window_m = float(window_m)
    except (TypeError, ValueError):
        window_m = math.nan
    if not (window_m >= 0 and math.isfinite(window_m)):
        raise InputError(f"must be a number ≥ 0, got {window_m}", source="elevation_window_m")
    dz = np.diff(z)
    rest = np.diff(d) <= 0
    removed = float(np.abs(dz[rest]).sum())
    net_removed = float(dz[rest].sum())
    moving_z = z[0] + np.concatenate([[0.0], np.cumsum(np.where(rest, 0.0, dz))])
    total = float(d[-1] - d[0]) if d.size else 0.0
    if window_m == 0 or total <= 0:
        info = ElevationCleaning(float(window_m), removed, net_removed, 0.0, 0.0)
        return moving_z, info
    # profile as a function of distance: at equal distances the moving profile is equal
    du, first = np.unique(d, return_index=True)
    zu = moving_z[first]
    step = min(1.0, window_m / 20)
    m = max(int(np.ceil(total / step)) + 1, 2)
    grid = np.linspace(du[0], du[-1], m)
    h = grid[1] - grid[0]
    zg = np.interp(grid, du, zu)
    half = max(round(0.5 * window_m / h), 0)
    half = min(half, m - 1)
    if half > 0:
        left = 2 * zg[0] - zg[1 : half + 1][::-1]
        right = 2 * zg[-1] - zg[-half - 1 : -1][::-1]
        ext = np.concatenate([left, zg, right])
        c = np.concatenate([[0.0], np.cumsum(ext)])
        w = 2 * half + 1
        zg = (c[w:] - c[:-w]) / w
    smooth = np.interp(d, grid, zg)
    change = smooth - moving_z
    info = ElevationCleaning(
        float(window_m),
        removed,
        net_removed,
        float(np.abs(change).max()),
        float(np.sqrt(np.mean(change**2))),
    )
    return smooth, info
