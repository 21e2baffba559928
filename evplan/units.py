"""Unit conversions, in one place.

Everything inside the equations is SI (m, s, kg, N, W, rad/s, A, V). Values in
other units are converted here, at the boundary (file readers, parameter packing,
report labels).
"""

from __future__ import annotations

from numpy.typing import ArrayLike

KMH_PER_MPS = 3.6
MPH_TO_MPS = 0.44704  # exact: 1609.344 m / 3600 s
FT_TO_M = 0.3048
RPM_TO_RADPS = 2.0 * 3.141592653589793 / 60.0
J_PER_WH = 3600.0
S_PER_H = 3600.0


def kmh_to_mps(x: ArrayLike) -> ArrayLike:
    """Convert km/h to m/s."""
    return x / KMH_PER_MPS


def mps_to_kmh(x: ArrayLike) -> ArrayLike:
    """Convert m/s to km/h."""
    return x * KMH_PER_MPS


def mph_to_mps(x: ArrayLike) -> ArrayLike:
    """Convert mph to m/s."""
    return x * MPH_TO_MPS


def rpm_to_radps(x: ArrayLike) -> ArrayLike:
    """Convert rev/min to rad/s."""
    return x * RPM_TO_RADPS


def radps_to_rpm(x: ArrayLike) -> ArrayLike:
    """Convert rad/s to rev/min."""
    return x / RPM_TO_RADPS


def j_to_wh(x: ArrayLike) -> ArrayLike:
    """Convert J to Wh."""
    return x / J_PER_WH


#: Suffix of a column or field name -> (quantity, unit) used for axis labels.
SUFFIX_UNITS: dict[str, str] = {
    "_s": "s",
    "_mps": "m/s",
    "_kmh": "km/h",
    "_mps2": "m/s²",
    "_m": "m",
    "_km": "km",
    "_n": "N",
    "_nm": "N·m",
    "_radps": "rad/s",
    "_rpm": "rpm",
    "_w": "W",
    "_kw": "kW",
    "_wh": "Wh",
    "_a": "A",
    "_v": "V",
    "_ah": "Ah",
    "_kg": "kg",
    "_percent": "%",
    "_m2": "m²",
    "_kgpm3": "kg/m³",
    "_kgm2": "kg·m²",
    "_mps3": "m/s³",
    "_ohm": "Ω",
    "_w_per_nm2": "W/(N·m)²",
    "_w_per_radps": "W/(rad/s)",
    "_w_per_radps3": "W/(rad/s)³",
}


def label(name: str) -> str:
    """Turn a unit-suffixed column name into an axis label, e.g. ``speed_mps`` -> ``Speed [m/s]``.

    Parameters
    ----------
    name : str
        Column name with a unit suffix (see :data:`SUFFIX_UNITS`).

    Returns
    -------
    str
        Human-readable label with the unit in brackets; names without a known suffix
        are returned capitalised and marked ``[-]``.
    """
    for suffix in sorted(SUFFIX_UNITS, key=len, reverse=True):
        if name.endswith(suffix):
            quantity = name[: -len(suffix)].replace("_", " ")
            return f"{quantity[:1].upper()}{quantity[1:]} [{SUFFIX_UNITS[suffix]}]"
    quantity = name.replace("_", " ")
    return f"{quantity[:1].upper()}{quantity[1:]} [-]"


#: Coulombs per ampere-hour (SOC by coulomb counting: ``dSOC = −I dt / (3600 C_Ah)``).
COULOMB_PER_AH = 3600.0
#: Metres per kilometre; watts per kilowatt; milliseconds per second.
M_PER_KM = 1000.0
W_PER_KW = 1000.0
MS_PER_S = 1000.0
MOHM_PER_OHM = 1000.0


def m_to_km(x: ArrayLike) -> ArrayLike:
    """Convert m to km."""
    return x / M_PER_KM


def km_to_m(x: ArrayLike) -> ArrayLike:
    """Convert km to m."""
    return x * M_PER_KM


def w_to_kw(x: ArrayLike) -> ArrayLike:
    """Convert W to kW."""
    return x / W_PER_KW


def kw_to_w(x: ArrayLike) -> ArrayLike:
    """Convert kW to W."""
    return x * W_PER_KW


def wh_to_kwh(x: ArrayLike) -> ArrayLike:
    """Convert Wh to kWh."""
    return x / W_PER_KW


def s_to_ms(x: ArrayLike) -> ArrayLike:
    """Convert s to ms."""
    return x * MS_PER_S


def s_to_h(x: ArrayLike) -> ArrayLike:
    """Convert s to h."""
    return x / S_PER_H


def h_to_s(x: ArrayLike) -> ArrayLike:
    """Convert h to s."""
    return x * S_PER_H


def ohm_to_mohm(x: ArrayLike) -> ArrayLike:
    """Convert Ω to mΩ."""
    return x * MOHM_PER_OHM


def j_to_kwh(x: ArrayLike) -> ArrayLike:
    """Convert J to kWh."""
    return x / J_PER_WH / W_PER_KW


def c_to_k(x: ArrayLike) -> ArrayLike:
    """Convert °C to K."""
    return x + 273.15


def k_to_c(x: ArrayLike) -> ArrayLike:
    """Convert K to °C."""
    return x - 273.15
