"""Reading drive cycles: packaged ones by name, user files by path."""

from __future__ import annotations

import hashlib
import re
import tomllib
import warnings
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from evplan.cycles.cycle import DriveCycle, validate_elevation, validate_trace
from evplan.cycles.road import DEFAULT_ELEVATION_WINDOW_M, clean_elevation
from evplan.errors import EvplanWarning, InputError
from evplan.io import is_path, read_text_file, resolve
from evplan.units import FT_TO_M, kmh_to_mps, mph_to_mps
from evplan.validate import read_table

_DATA = resources.files("evplan.cycles") / "data"


@cache
def manifest() -> dict[str, dict]:
    """The packaged-cycle manifest (``data/MANIFEST.toml``) as a dict keyed by cycle name."""
    return tomllib.loads((_DATA / "MANIFEST.toml").read_text(encoding="utf-8"))


def available_cycles() -> list[str]:
    """Names of the packaged cycles."""
    return list(manifest())


def packaged_path(name: str) -> Path:
    """Filesystem path of a packaged cycle's CSV file."""
    return _packaged_cycles()[_known(name)]


def _packaged_cycles() -> dict[str, Path]:
    return {name: Path(str(_DATA / e["file"])) for name, e in manifest().items()}


def _known(name: str) -> str:
    resolve(name, kind="cycle", suffix=".csv", packaged=_packaged_cycles())  # raises if unknown
    return name


def sha256(path: str | Path) -> str:
    """SHA-256 hex digest of a file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load(name: str) -> DriveCycle:
    """Load a packaged drive cycle by name (see :func:`available_cycles`).

    Parameters
    ----------
    name : str
        Packaged cycle name, e.g. ``"udds"``, ``"nedc"``, ``"nrel_class3_surrogate"``.
    """
    entry = manifest()[_known(name)]
    cycle = read_csv(packaged_path(name), name=name)
    surrogate = bool(entry.get("surrogate", False))
    prov = f"{entry['title']}. Source: {entry['source']}"
    return cycle.replace(provenance=prov, surrogate=surrogate)


def load_cycle(name_or_path: str | Path | DriveCycle, **read_options: Any) -> DriveCycle:
    """Load a packaged cycle by name, or a CSV file by path.

    Names and paths follow :func:`evplan.io.is_path`: a separator or a ``.csv`` ending
    makes a path; other strings are packaged names (never looked up in the current
    folder). ``read_options`` go to :func:`read_csv` (e.g. ``elevation_window_m``). A
    ``.gpx`` file is a GPS log (:func:`evplan.cycles.gps.read_gps`).
    """
    if isinstance(name_or_path, DriveCycle):
        return name_or_path
    if str(name_or_path).lower().endswith(".gpx"):  # a GPS log
        from evplan.cycles.gps import read_gps

        return read_gps(name_or_path, elevation_window_m=read_options.get("elevation_window_m"))
    resolve(name_or_path, kind="cycle", suffix=".csv", packaged=_packaged_cycles())
    if is_path(name_or_path, ".csv"):
        return read_csv(name_or_path, **read_options)
    return load(str(name_or_path))


#: Former name of :func:`available_cycles`.
available = available_cycles


# --------------------------------------------------------------------- reader
def _norm(header: str) -> str:
    """Normalise a header: lower case, units in brackets/parentheses kept as a suffix."""
    h = header.strip().strip('"').lower()
    h = re.sub(r"[\[\(]\s*([^\]\)]*)\s*[\]\)]", r"_\1", h)  # "speed (mph)" -> "speed _mph"
    h = h.replace("/", "p").replace("%", "percent")
    h = re.sub(r"[^a-z0-9]+", "_", h).strip("_")
    return h


# normalised header -> (role, factor to SI)
_TIME = {
    "time_s": 1.0,
    "time": 1.0,
    "time_seconds": 1.0,
    "time_sec": 1.0,
    "seconds": 1.0,
    "t_s": 1.0,
    "test_time_secs": 1.0,
    "time_secs": 1.0,
}
_SPEED = {
    "speed_mps": 1.0,
    "speed_m_s": 1.0,
    "speed_kmh": kmh_to_mps(1.0),
    "speed_km_h": kmh_to_mps(1.0),
    "speed_kph": kmh_to_mps(1.0),
    "speed_kmph": kmh_to_mps(1.0),
    "speed_mph": mph_to_mps(1.0),
    "target_speed_mph": mph_to_mps(1.0),
    "vehicle_speed_mph": mph_to_mps(1.0),
    "speed_miles_per_hour": mph_to_mps(1.0),
}
_GRADE = {
    "grade": 1.0,
    "road_grade": 1.0,
    "grade_percent": 0.01,
    "road_grade_percent": 0.01,
    "grade_pct": 0.01,
}
_ELEV = {"elevation_m": 1.0, "elevation_ft": FT_TO_M, "altitude_m": 1.0, "elevation_feet": FT_TO_M}
_WIND = {"wind_speed_mps": 1.0, "wind_mps": 1.0, "wind_speed_kmh": kmh_to_mps(1.0)}

_ACCEPTED = (
    "time: time_s (or DriveCAT 'Time (s)'); speed: one of speed_mps, speed_kmh, speed_mph "
    "(or DriveCAT 'Speed (mph)'); optional grade (rise/run), grade_percent, elevation_m, "
    "elevation_ft, wind_speed_mps"
)


def read_csv(
    path: str | Path, *, name: str | None = None, elevation_window_m: float | None = None
) -> DriveCycle:
    """Read a drive cycle from a CSV file.

    Accepted headers (case-insensitive; a UTF-8 byte-order mark is ignored):

    * time: ``time_s``; DriveCAT-style ``Time (s)`` / ``Time (seconds)``;
    * speed, exactly one of: ``speed_mps``, ``speed_kmh``, ``speed_mph``; DriveCAT-style
      ``Speed (mph)``, ``Speed (km/h)``, ``Speed (m/s)``;
    * optional road data: ``grade`` (rise/run), ``grade_percent`` / ``Grade (%)``,
      ``elevation_m`` / ``elevation_ft`` (the interval's slope is then
      ``sin θ = Δz/Δs``, after the cleaning of :func:`evplan.cycles.road.clean_elevation`:
      changes at rest removed, smoothed over distance), ``wind_speed_mps`` (head wind
      positive).

    Parameters
    ----------
    path : str or Path
        CSV file.
    name : str, optional
        Cycle name (default: the file stem).
    elevation_window_m : float, optional
        Elevation smoothing window [m] (default
        :data:`~evplan.cycles.road.DEFAULT_ELEVATION_WINDOW_M`; 0: none).

    Warns
    -----
    EvplanWarning
        When the elevation cleaning removed more than 0.5 m at rest or moved the profile
        by more than 1 m (the sizes are in the message and in ``cycle.notes``).

    Raises
    ------
    InputError
        With file and line number for missing/unknown columns, non-numeric or missing
        values, negative or absurd speeds (> 250 km/h), time not strictly increasing,
        duplicate time stamps, absurd accelerations (> 10 m/s²) or an empty file.
    """
    path = Path(path)
    src = str(path)
    table = read_table(
        read_text_file(path),
        src,
        {"time": _TIME, "speed": _SPEED, "grade": _GRADE, "elevation": _ELEV, "wind": _WIND},
        required=("time", "speed"),
        accepted=_ACCEPTED,
        normalise=_norm,
    )
    if "grade" in table and "elevation" in table:
        raise InputError("give grade or elevation, not both", source=src, row=table.header_line)
    values, line_no, n = table.values, table.lines, table.lines.size
    t, v = values["time"], values["speed"]
    wind = values.get("wind", np.zeros(n))
    cname = name or path.stem
    if "elevation" not in values:
        grade = values.get("grade", np.zeros(n))
        validate_trace(cname, t, v, grade, wind, source=src, rows=line_no)
        return DriveCycle(
            name=cname,
            time_s=t,
            speed_mps=v,
            grade=grade,
            wind_speed_mps=wind,
            provenance=f"read from {path}",
        )
    validate_trace(cname, t, v, np.zeros(n), wind, source=src, rows=line_no)
    column = table.headers["elevation"]
    raw = values["elevation"]
    validate_elevation(cname, raw, source=src, rows=line_no, column=column)
    window = DEFAULT_ELEVATION_WINDOW_M if elevation_window_m is None else elevation_window_m
    flat = DriveCycle(name=cname, time_s=t, speed_mps=v, wind_speed_mps=wind)
    z, info = clean_elevation(flat.distance_m, raw, window)
    validate_elevation(cname, z, flat.distance_m, source=src, rows=line_no, column=column)
    notes = info.notes()
    if info.removed_at_rest_m > 0.5 or info.max_smoothing_change_m > 1.0:
        warnings.warn(f"{src}: " + "; ".join(notes), EvplanWarning, stacklevel=2)
    return flat.replace(
        grade=None, elevation_m=z, provenance=f"read from {path}", notes=tuple(notes)
    )
