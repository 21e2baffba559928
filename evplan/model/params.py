"""Vehicle parameters: frozen, keyword-only dataclasses loaded from TOML vehicle files.

A vehicle file has one table per component (``[body]``, ``[environment]``,
``[driveline]``, ``[motor]``, ``[battery]``, ``[auxiliaries]``) and a ``[meta]`` table
with ``name``, ``description`` and ``[meta.sources]``, which maps every parameter key
(``"body.mass_kg"``) to where its value came from. Keys carry their unit in the name.

Unknown keys are errors that suggest the closest valid key; values outside their
physical range are errors that state the range.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from evplan.errors import InputError
from evplan.io import packaged_files, parse_toml, read_text_file, resolve
from evplan.units import ohm_to_mohm, rpm_to_radps, w_to_kw, wh_to_kwh
from evplan.validate import is_finite, is_number, read_table, unknown


def _p(lo=None, hi=None, *, lo_open=False, doc=""):
    """Field metadata: physical range and a one-line description with unit."""
    return {"range": (lo, hi, lo_open), "doc": doc}


@dataclass(frozen=True, kw_only=True)
class Body:
    """Vehicle body and wheels."""

    mass_kg: float = field(metadata=_p(0, 60000, lo_open=True, doc="test mass incl. driver [kg]"))
    drag_coefficient: float = field(metadata=_p(0, 2, lo_open=True, doc="aerodynamic C_d [-]"))
    frontal_area_m2: float = field(metadata=_p(0, 15, lo_open=True, doc="frontal area A [m²]"))
    rolling_resistance_coefficient: float = field(
        metadata=_p(0, 0.05, doc="rolling resistance coefficient C_rr [-]")
    )
    wheel_radius_m: float = field(metadata=_p(0.1, 1.0, doc="dynamic wheel radius r [m]"))
    wheel_inertia_kgm2: float = field(
        default=0.0, metadata=_p(0, 200, doc="rotational inertia of all wheels together [kg·m²]")
    )


@dataclass(frozen=True, kw_only=True)
class Environment:
    """Ambient conditions."""

    air_density_kgpm3: float = field(
        default=1.2, metadata=_p(0.5, 1.5, doc="air density ρ [kg/m³]")
    )
    gravity_mps2: float = field(default=9.81, metadata=_p(9.7, 9.9, doc="gravity g [m/s²]"))
    ambient_temp_c: float = field(
        default=22.0,
        metadata=_p(-50, 60, doc="ambient air temperature [°C]"),
    )
    solar_load_w: float = field(
        default=0.0,
        metadata=_p(0, 5000, doc="sunlight absorbed by the cabin [W]"),
    )


@dataclass(frozen=True, kw_only=True)
class Driveline:
    """Gearbox, final drive and brake blending."""

    gear_ratio: float = field(metadata=_p(0, 30, lo_open=True, doc="gearbox ratio [-]"))
    final_drive_ratio: float = field(
        default=1.0, metadata=_p(0, 15, lo_open=True, doc="final drive ratio [-]")
    )
    transmission_efficiency: float = field(
        metadata=_p(0.5, 1.0, doc="gearbox × final drive efficiency η_t [-]")
    )
    regen_gain: float = field(
        default=1.0,
        metadata=_p(0, 1, doc="share of braking torque asked of the motor (rest: friction) [-]"),
    )


@dataclass(frozen=True, kw_only=True)
class Motor:
    """Traction motor and inverter.

    Losses follow the physics-based model ``P_loss = k_c T² + k_i ω + k_w ω³`` (copper,
    iron and windage losses), scaled by ``loss_scale``. ``map_method = "analytic"`` (the
    default) evaluates that expression; ``"bspline"`` or ``"linear"`` tabulate it on a
    ``map_torque_points × map_speed_points`` grid and use the table as a 2-D lookup (the
    paper's method; the B-spline reproduces the expression to about 1e-10 W). A table
    is baked into the model Functions, so its coefficients and grid cannot be varied in
    :func:`evplan.simulate_batch`.

    A **measured** loss map replaces the expression: ``loss_map_file = "map.csv"`` in
    the vehicle file (read relative to it; columns ``torque_nm``, ``speed_rpm`` or
    ``speed_radps``, ``loss_w``, one row per point of a rectangular grid that covers 0 to
    the peak torque and 0 to the maximum speed), or the three ``loss_map_*`` lists (loss
    torque-major). It needs ``map_method = "bspline"`` (C², what the optimiser needs;
    the optimiser always uses the B-spline) or ``"linear"``.
    """

    peak_torque_nm: float = field(metadata=_p(0, 5000, lo_open=True, doc="peak torque [N·m]"))
    peak_power_w: float = field(metadata=_p(0, 1e6, lo_open=True, doc="peak power [W]"))
    max_speed_rpm: float = field(metadata=_p(0, 30000, lo_open=True, doc="maximum speed [rpm]"))
    rotor_inertia_kgm2: float = field(default=0.0, metadata=_p(0, 5, doc="rotor inertia [kg·m²]"))
    copper_loss_coefficient_w_per_nm2: float = field(
        metadata=_p(0, 10, doc="k_c: copper loss per torque squared [W/(N·m)²]")
    )
    iron_loss_coefficient_w_per_radps: float = field(
        metadata=_p(0, 50, doc="k_i: iron loss per unit speed [W/(rad/s)]")
    )
    windage_loss_coefficient_w_per_radps3: float = field(
        metadata=_p(0, 1e-4, doc="k_w: windage loss per speed cubed [W/(rad/s)³]")
    )
    loss_scale: float = field(
        default=1.0, metadata=_p(0, 5, doc="multiplier on the motor losses [-]")
    )
    map_method: str = field(
        default="analytic", metadata={"choices": ("analytic", "bspline", "linear")}
    )
    map_torque_points: int = field(
        default=26, metadata={**_p(5, 200, doc="grid points in torque"), "integer": True}
    )
    map_speed_points: int = field(
        default=31, metadata={**_p(5, 200, doc="grid points in speed"), "integer": True}
    )
    loss_map_torque_nm: tuple[float, ...] = field(default=(), metadata={"table": True})
    loss_map_speed_radps: tuple[float, ...] = field(default=(), metadata={"table": True})
    loss_map_w: tuple[float, ...] = field(default=(), metadata={"table": True})

    @property
    def measured_map(self) -> bool:
        """Whether a measured loss table is given (``loss_map_*``, e.g. from a CSV)."""
        return bool(self.loss_map_w)


@dataclass(frozen=True, kw_only=True)
class Battery:
    """Traction battery: open-circuit voltage plus internal resistance, by cells.

    Pack OCV is ``cells_in_series × cell_ocv(SOC)``, pack resistance
    ``cells_in_series / cells_in_parallel × cell_resistance_ohm`` and pack capacity
    ``cells_in_parallel × cell_capacity_ah``.
    """

    cells_in_series: float = field(metadata=_p(1, 400, doc="cells in series [-]"))
    cells_in_parallel: float = field(metadata=_p(1, 100, doc="cells in parallel [-]"))
    cell_capacity_ah: float = field(metadata=_p(0, 500, lo_open=True, doc="cell capacity [Ah]"))
    cell_resistance_ohm: float = field(
        metadata=_p(0, 0.5, lo_open=True, doc="cell internal resistance [Ω]")
    )
    cell_ocv_soc: tuple[float, ...] = field(metadata={"table": True})
    cell_ocv_v: tuple[float, ...] = field(metadata={"table": True})
    charge_efficiency: float = field(
        default=1.0, metadata=_p(0.5, 1.0, doc="coulombic efficiency when charging [-]")
    )
    discharge_efficiency: float = field(
        default=1.0, metadata=_p(0.5, 1.0, doc="coulombic efficiency when discharging [-]")
    )
    max_discharge_power_w: float = field(
        metadata=_p(0, 2e6, lo_open=True, doc="discharge power limit [W]")
    )
    max_charge_power_w: float = field(
        metadata=_p(0, 2e6, lo_open=True, doc="charge (regen) power limit [W]")
    )
    initial_soc: float = field(default=1.0, metadata=_p(0, 1, doc="SOC at the start [-]"))
    min_soc: float = field(
        default=0.0,
        metadata=_p(0, 1, doc="lowest usable SOC: the vehicle stops when it is reached [-]"),
    )
    max_soc: float = field(
        default=1.0,
        metadata=_p(
            0, 1, lo_open=True, doc="highest SOC the BMS charges to (regen is cut back) [-]"
        ),
    )
    # dual-polarisation (2-RC) cell model, optional: one value each, or one per cell_rc_soc
    cell_rc_soc: tuple[float, ...] = field(default=(), metadata={"table": True})
    cell_r1_ohm: tuple[float, ...] = field(default=(), metadata={"table": True})
    cell_c1_f: tuple[float, ...] = field(default=(), metadata={"table": True})
    cell_r2_ohm: tuple[float, ...] = field(default=(), metadata={"table": True})
    cell_c2_f: tuple[float, ...] = field(default=(), metadata={"table": True})

    def __post_init__(self) -> None:
        for key in RC_KEYS:  # a number in the file is a constant: a one-entry table
            x = getattr(self, key)
            if isinstance(x, int | float) and not isinstance(x, bool):
                object.__setattr__(self, key, (float(x),))
            elif isinstance(x, list):
                object.__setattr__(self, key, tuple(x))

    @property
    def rc_pairs(self) -> int:
        """Number of RC (polarisation) pairs: 0 (R-int), 1 or 2 (dual polarisation)."""
        return 2 if self.cell_r2_ohm else (1 if self.cell_r1_ohm else 0)

    @property
    def capacity_ah(self) -> float:
        """Pack capacity [Ah]."""
        return self.cells_in_parallel * self.cell_capacity_ah

    @property
    def resistance_ohm(self) -> float:
        """Pack internal resistance [Ω]."""
        return self.cells_in_series / self.cells_in_parallel * self.cell_resistance_ohm

    @property
    def mean_cell_ocv_v(self) -> float:
        """The cell OCV averaged over SOC 0–1 (trapezoidal over the table) [V]."""
        soc, ocv = np.asarray(self.cell_ocv_soc), np.asarray(self.cell_ocv_v)
        return float(np.sum(0.5 * (ocv[1:] + ocv[:-1]) * np.diff(soc)) / (soc[-1] - soc[0]))

    @property
    def nominal_energy_wh(self) -> float:
        """Capacity times the mean OCV over SOC 0–1 [Wh]."""
        return float(self.capacity_ah * self.cells_in_series * self.mean_cell_ocv_v)


@dataclass(frozen=True, kw_only=True)
class Auxiliaries:
    """Auxiliary loads drawn from the traction battery."""

    power_w: float = field(default=0.0, metadata=_p(0, 20000, doc="constant auxiliary power [W]"))


@dataclass(frozen=True, kw_only=True)
class Charging:
    """How the vehicle charges (the optional ``[charging]`` table): the DC power it accepts
    against SOC, the share of the charger's output that reaches the battery, the AC limit.

    Not part of the parameter vector: charging runs through the catalogue's battery
    Function (:func:`evplan.model.charging.charge_time_s`) at the power these give.
    """

    dc_soc: tuple[float, ...] = field(metadata={"doc": "SOC breakpoints of the DC curve [-]"})
    dc_power_w: tuple[float, ...] = field(
        metadata={"doc": "DC power accepted at each breakpoint, at the charger [W]"}
    )
    charging_efficiency: float = field(
        default=0.95,
        metadata={"doc": "share of the charger's output reaching the battery terminals [-]"},
    )
    ac_power_w: float = field(default=7400.0, metadata={"doc": "AC (on-board charger) limit [W]"})

    def dc_power_at(self, soc: ArrayLike) -> np.ndarray:
        """DC power the vehicle accepts at ``soc``, at the charger [W] (linear between
        breakpoints)."""
        return np.interp(np.asarray(soc, float), self.dc_soc, self.dc_power_w)


def _validate_charging(c: Charging, source: str) -> None:
    soc, pw = np.asarray(c.dc_soc, float), np.asarray(c.dc_power_w, float)
    where = "[charging]"
    if soc.size < 2 or soc.size != pw.size:
        raise InputError(
            f"{where}: dc_soc and dc_power_w must be lists of the same length, at least 2 "
            f"(got {soc.size} and {pw.size})",
            source=source,
        )
    if not (np.isfinite(soc).all() and np.isfinite(pw).all()):
        raise InputError(f"{where}: dc_soc and dc_power_w must be finite numbers", source=source)
    if soc[0] != 0.0 or soc[-1] != 1.0 or np.any(np.diff(soc) <= 0):
        raise InputError(
            f"{where}: dc_soc must increase strictly from 0 to 1 (got {list(c.dc_soc)})",
            source=source,
        )
    if np.any(pw <= 0) or pw.max() > 1e6:
        raise InputError(
            f"{where}: dc_power_w must be positive and at most 1 MW at every breakpoint",
            source=source,
        )
    for key, lo, hi in (("charging_efficiency", 0.5, 1.0), ("ac_power_w", 0.0, 50000.0)):
        v = getattr(c, key)
        if not is_finite(v) or not lo < v <= hi:
            raise InputError(
                f"{where}: {key} must be in ({lo:g}, {hi:g}], got {v!r}", source=source
            )


# ------------------------------------------------------------------ thermal model
# Defaults: FASTSim 3.1's calibrated 2020 Chevrolet Bolt EV ("2020 Chevrolet Bolt EV
# thrml.yaml", NREL, BSD-3-Clause), rounded; see docs/thermal.md.


@dataclass(frozen=True, kw_only=True)
class Cabin:
    """Lumped cabin air and interior (the optional ``[cabin]`` table).

    ``C dT/dt = Q_hvac + h·L·W·(T_amb − T_cab) − G_cab·(T_cab − T_pack)``: the exchange
    with the ambient through the shell in series with flat-plate convection along the car
    (length ``L``) while moving, a fixed stopped coefficient below 2 mph.
    """

    heat_capacity_j_per_k: float = field(
        default=74400.0, metadata=_p(0, 1e6, lo_open=True, doc="cabin heat capacity C [J/K]")
    )
    length_m: float = field(
        default=5.70, metadata=_p(0, 20, lo_open=True, doc="flat-plate length L [m]")
    )
    width_m: float = field(
        default=1.765, metadata=_p(0, 5, lo_open=True, doc="flat-plate width W [m]")
    )
    shell_htc_w_per_m2k: float = field(
        default=15.0,
        metadata=_p(0, 1000, lo_open=True, doc="shell heat transfer coefficient [W/(m²·K)]"),
    )
    stopped_htc_w_per_m2k: float = field(
        default=234.8,
        metadata=_p(
            0, 5000, lo_open=True, doc="outside heat transfer coefficient at rest [W/(m²·K)]"
        ),
    )
    initial_temp_c: float | None = field(
        default=None,
        metadata={"doc": "cabin temperature at the start (default: the ambient, soaked) [°C]"},
    )


@dataclass(frozen=True, kw_only=True)
class Hvac:
    """Heating, ventilation and air conditioning (the optional ``[hvac]`` table).

    Cabin: heat ``Q = Q_hold + gain·(T_hold − T_cab)`` (``T_hold`` the set point less the
    deadband when the ambient is colder, plus it when warmer; ``Q_hold`` what the cabin
    loses at ``T_hold``), within the thermal and electrical limits; electrical power ``Q/COP``:
    1 for a resistance heater, ``COP = min(max_cop, cop_fraction_of_ideal·T/max(lift,
    min_lift_k))`` for a heat pump (at least 1) and for cooling; ``T`` and the lift from the
    delivered air, at least as warm as the set point (``cop_lift = "supply"``), or from
    the cabin (``"cabin"``, FASTSim's form).
    Pack: heated (same source) below ``pack_heat_below_c``, cooled above
    ``pack_cool_above_c``, proportionally up to its electrical limit (0: none).
    """

    set_point_c: float = field(default=22.0, metadata=_p(10, 30, doc="cabin set point [°C]"))
    deadband_k: float = field(
        default=0.5,
        metadata=_p(
            0,
            5,
            doc="the cabin is held this far below (heating) or above (cooling) the set point [K]",
        ),
    )
    gain_w_per_k: float = field(
        default=880.0, metadata=_p(0, 1e5, lo_open=True, doc="cabin controller gain [W/K]")
    )
    heat_source: str = field(
        default="resistance", metadata={"choices": ("resistance", "heat_pump")}
    )
    #: the lift of the COP: from the ambient to the delivered air, at least the set point
    #: ("supply"), or to the cabin's temperature ("cabin", FASTSim 3.1's form)
    cop_lift: str = field(default="supply", metadata={"choices": ("supply", "cabin")})
    max_thermal_power_w: float = field(
        default=15000.0, metadata=_p(0, 1e5, doc="most heat the HVAC moves [W]")
    )
    max_electrical_power_w: float = field(
        default=5000.0, metadata=_p(0, 5e4, doc="most electrical power for the cabin [W]")
    )
    cop_fraction_of_ideal: float = field(
        default=0.167, metadata=_p(0, 1, lo_open=True, doc="COP as a share of Carnot's [-]")
    )
    min_lift_k: float = field(
        default=5.0, metadata=_p(0.5, 50, doc="smallest lift in the COP formula [K]")
    )
    max_cop: float = field(default=10.0, metadata=_p(1, 20, doc="COP cap [-]"))
    pack_heat_below_c: float = field(
        default=7.0, metadata=_p(-40, 40, doc="pack heated below [°C]")
    )
    pack_cool_above_c: float = field(default=37.0, metadata=_p(0, 70, doc="pack cooled above [°C]"))
    pack_gain_w_per_k: float = field(
        default=1000.0, metadata=_p(0, 1e5, lo_open=True, doc="pack controller gain [W/K]")
    )
    pack_max_electrical_power_w: float = field(
        default=5000.0,
        metadata=_p(0, 5e4, doc="most electrical power for the pack (0: none) [W]"),
    )


@dataclass(frozen=True, kw_only=True)
class BatteryThermal:
    """Lumped pack temperature (the optional ``[battery_thermal]`` table).

    ``C dT/dt = Q_hvac + Q_loss + G_cab·(T_cab − T) + G_amb·(T_amb − T)`` with ``Q_loss``
    the battery's own loss (``R0 I²`` and the polarisation); the internal resistance is
    ``cell_resistance_ohm × resistance_factor(T)`` (linear in the table, held beyond it).
    """

    heat_capacity_j_per_k: float = field(
        default=193500.0, metadata=_p(0, 1e7, lo_open=True, doc="pack heat capacity C [J/K]")
    )
    conductance_to_ambient_w_per_k: float = field(
        default=58.3, metadata=_p(0, 5000, doc="pack–ambient conductance G_amb [W/K]")
    )
    conductance_to_cabin_w_per_k: float = field(
        default=1.21, metadata=_p(0, 5000, doc="pack–cabin conductance G_cab [W/K]")
    )
    min_temp_c: float = field(
        default=-30.0, metadata=_p(-60, 20, doc="lowest pack temperature a plan may reach [°C]")
    )
    max_temp_c: float = field(
        default=55.0, metadata=_p(20, 90, doc="highest pack temperature a plan may reach [°C]")
    )
    initial_temp_c: float | None = field(
        default=None,
        metadata={"doc": "pack temperature at the start (default: the ambient, soaked) [°C]"},
    )
    resistance_temp_c: tuple[float, ...] = field(default=(22.0,), metadata={"table": True})
    resistance_factor: tuple[float, ...] = field(default=(1.0,), metadata={"table": True})

    def __post_init__(self) -> None:
        for key in ("resistance_temp_c", "resistance_factor"):
            x = getattr(self, key)
            if isinstance(x, int | float) and not isinstance(x, bool):
                object.__setattr__(self, key, (float(x),))
            elif isinstance(x, list):
                object.__setattr__(self, key, tuple(x))


#: The thermal tables: all three or none (a vehicle without them has no thermal states).
THERMAL_SECTIONS: tuple[str, ...] = ("cabin", "hvac", "battery_thermal")


def thermal_name(name: str) -> bool:
    """Whether a dotted parameter acts only with a thermal model (the thermal tables and
    the ambient temperature)."""
    return name.split(".")[0] in THERMAL_SECTIONS or name in (
        "environment.ambient_temp_c",
        "environment.solar_load_w",
    )


#: The start temperatures: run settings, like the start SOC (not in ``p``, not structural).
START_TEMPERATURES: tuple[str, ...] = ("cabin.initial_temp_c", "battery_thermal.initial_temp_c")


def thermal_start(vehicle: Vehicle) -> tuple[float, float]:
    """Cabin and pack temperatures at the start [°C]: as set, else the ambient."""
    amb = vehicle.environment.ambient_temp_c
    cab, pack = vehicle.cabin.initial_temp_c, vehicle.battery_thermal.initial_temp_c
    return (amb if cab is None else float(cab), amb if pack is None else float(pack))


def _validate_thermal(bt: BatteryThermal, hv: Hvac, source: str) -> None:
    val = bt.initial_temp_c
    if val is not None and not (is_number(val) and -50 <= val <= 60):
        raise InputError(
            f"initial_temp_c must be a temperature in [-50, 60] °C, got {val!r}",
            source=f"{source}: [battery_thermal]",
        )
    t, f = np.asarray(bt.resistance_temp_c, float), np.asarray(bt.resistance_factor, float)
    where = f"{source}: [battery_thermal]"
    if t.size < 1 or t.size != f.size:
        raise InputError(
            f"resistance_temp_c and resistance_factor must have the same length, at least 1 "
            f"(got {t.size} and {f.size})",
            source=where,
        )
    if not (np.isfinite(t).all() and np.isfinite(f).all()):
        raise InputError("resistance_temp_c and resistance_factor must be finite", source=where)
    if np.any(np.diff(t) <= 0):
        raise InputError(
            f"resistance_temp_c must increase strictly (got {list(bt.resistance_temp_c)})",
            source=where,
        )
    if np.any(f <= 0) or np.any(f > 50):
        raise InputError("resistance_factor must be in (0, 50] at every temperature", source=where)
    if bt.min_temp_c >= bt.max_temp_c:
        raise InputError(
            f"min_temp_c ({bt.min_temp_c:g}) must be below max_temp_c ({bt.max_temp_c:g})",
            source=where,
        )
    if hv.pack_heat_below_c >= hv.pack_cool_above_c:
        raise InputError(
            f"pack_heat_below_c ({hv.pack_heat_below_c:g}) must be below pack_cool_above_c "
            f"({hv.pack_cool_above_c:g})",
            source=f"{source}: [hvac]",
        )


#: The optional polarisation (RC) tables of [battery].
RC_KEYS = ("cell_rc_soc", "cell_r1_ohm", "cell_c1_f", "cell_r2_ohm", "cell_c2_f")

_SECTIONS: dict[str, type] = {
    "body": Body,
    "environment": Environment,
    "driveline": Driveline,
    "motor": Motor,
    "battery": Battery,
    "auxiliaries": Auxiliaries,
    "cabin": Cabin,
    "hvac": Hvac,
    "battery_thermal": BatteryThermal,
}

#: Ordered names of the scalar parameters that enter the CasADi Functions as the vector ``p``.
PARAMETER_NAMES: tuple[str, ...] = tuple(
    f"{sec}.{f.name}"
    for sec, cls in _SECTIONS.items()
    for f in dataclasses.fields(cls)
    if "range" in f.metadata
    and f.name not in ("map_torque_points", "map_speed_points", "initial_soc", "min_soc")
    and f"{sec}.{f.name}" not in ("battery_thermal.min_temp_c", "battery_thermal.max_temp_c")
)

#: Limits a plan keeps that no model Function reads (not in ``p``, not structural).
PLAN_LIMITS: tuple[str, ...] = ("battery_thermal.min_temp_c", "battery_thermal.max_temp_c")

#: Parameters that are per-run settings rather than entries of ``p`` (they still vary in
#: :func:`evplan.simulate_batch`): the start SOC and the depletion limit.
RUN_PARAMETERS: tuple[str, ...] = ("battery.initial_soc", "battery.min_soc")

#: What a tabulated motor map bakes into the model Functions.
TABLE_PARAMETERS: tuple[str, ...] = (
    "motor.peak_torque_nm",
    "motor.max_speed_rpm",
    "motor.copper_loss_coefficient_w_per_nm2",
    "motor.iron_loss_coefficient_w_per_radps",
    "motor.windage_loss_coefficient_w_per_radps3",
)

#: Parameters stored in non-SI units, converted when the vector ``p`` is packed:
#: file/dataclass name -> (name inside the equations, conversion to SI).
SI_CONVERSIONS = {"motor.max_speed_rpm": ("motor.max_speed_radps", rpm_to_radps)}

#: Names of the entries of ``p`` as the equations see them (all SI).
SI_PARAMETER_NAMES: tuple[str, ...] = tuple(
    SI_CONVERSIONS[n][0] if n in SI_CONVERSIONS else n for n in PARAMETER_NAMES
)


@dataclass(frozen=True, kw_only=True)
class Vehicle:
    """A complete vehicle: components plus provenance.

    Use :func:`load_vehicle` to read one; :meth:`replace` for variants;
    :meth:`parameter_vector` for the numeric vector the model Functions take.
    """

    name: str
    body: Body
    driveline: Driveline
    motor: Motor
    battery: Battery
    environment: Environment = field(default_factory=Environment)
    auxiliaries: Auxiliaries = field(default_factory=Auxiliaries)
    #: how it charges (the optional [charging] table; None: not given)
    charging: Charging | None = None
    #: the thermal model (the optional [cabin], [hvac] and [battery_thermal] tables: all
    #: three or none; None: the vehicle has no temperatures)
    cabin: Cabin | None = None
    hvac: Hvac | None = None
    battery_thermal: BatteryThermal | None = None
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        given = [sec for sec in THERMAL_SECTIONS if getattr(self, sec) is not None]
        if given and len(given) < len(THERMAL_SECTIONS):
            missing = ", ".join(f"[{s}]" for s in THERMAL_SECTIONS if s not in given)
            raise InputError(
                f"a thermal model needs [cabin], [hvac] and [battery_thermal]; {missing} "
                "missing (an empty table takes every default)",
                source=self.name,
            )
        for sec in _SECTIONS:
            if getattr(self, sec) is not None:
                _validate_section(sec, getattr(self, sec), source=self.name)
        if self.thermal:
            _validate_thermal(self.battery_thermal, self.hvac, source=self.name)
            val = self.cabin.initial_temp_c
            if val is not None and not (is_number(val) and -50 <= val <= 60):
                raise InputError(
                    f"initial_temp_c must be a temperature in [-50, 60] °C, got {val!r}",
                    source=f"{self.name}: [cabin]",
                )
        _validate_tables(self.battery, source=self.name)
        _validate_rc(self.battery, source=self.name)
        _validate_soc_limits(self.battery, source=self.name)
        _validate_loss_map(self.motor, source=self.name)
        if self.charging is not None:
            _validate_charging(self.charging, source=self.name)

    # ----------------------------------------------------------------- vector
    def parameter_vector(self) -> np.ndarray:
        """Values of :data:`PARAMETER_NAMES` in SI units (see :data:`SI_CONVERSIONS`)."""
        return self._parameter_vector.copy()

    @functools.cached_property
    def _parameter_vector(self) -> np.ndarray:
        return np.array(
            [
                SI_CONVERSIONS[n][1](self.get(n)) if n in SI_CONVERSIONS else self.get(n)
                for n in PARAMETER_NAMES
            ],
            dtype=float,
        )

    @property
    def thermal(self) -> bool:
        """Whether the vehicle has a thermal model (cabin and pack temperatures)."""
        return self.cabin is not None

    def section(self, sec: str):
        """The component table ``sec``; an absent thermal table as its defaults."""
        obj = getattr(self, sec)
        return _SECTIONS[sec]() if obj is None else obj

    def get(self, name: str) -> float:
        """Value of a dotted parameter, e.g. ``vehicle.get("body.mass_kg")``."""
        sec, key = _split(name)
        return getattr(self.section(sec), key)

    def replace(self, **changes: float) -> Vehicle:
        """Copy with dotted parameters changed: ``v.replace(**{"body.mass_kg": 1500})``."""
        per_sec: dict[str, dict] = {}
        for name, value in changes.items():
            sec, key = _split(name)
            if sec in THERMAL_SECTIONS and not self.thermal:
                raise InputError(
                    f"{self.name} has no thermal model: add [cabin], [hvac] and "
                    "[battery_thermal] to its file to set thermal parameters",
                    source=name,
                )
            per_sec.setdefault(sec, {})[key] = value
        kw = {sec: dataclasses.replace(self.section(sec), **d) for sec, d in per_sec.items()}
        return dataclasses.replace(self, **kw)

    @functools.cached_property
    def _structure_key(self) -> tuple:
        return self._derive_structure_key()

    def structure_key(self) -> tuple:
        """Everything baked into the model Functions, for caching them (computed once;
        see :meth:`_derive_structure_key`)."""
        return self._structure_key

    def _derive_structure_key(self) -> tuple:
        """Everything baked into the model Functions, for caching them.

        Derived, not listed: every field that is neither an entry of the parameter
        vector ``p`` nor a run setting (:data:`RUN_PARAMETERS`) — the OCV curve whole,
        the motor-map method and grid, any field added later — plus, for a tabulated
        motor map, the parameters the table bakes in (:data:`TABLE_PARAMETERS`).
        """
        in_p = set(self.variable_parameters())
        key: list = [("thermal", self.thermal)]
        for sec, cls in _SECTIONS.items():
            if sec in THERMAL_SECTIONS and not self.thermal:
                continue
            for f in dataclasses.fields(cls):
                name = f"{sec}.{f.name}"
                if name not in in_p and name not in PLAN_LIMITS + START_TEMPERATURES:
                    v = getattr(getattr(self, sec), f.name)
                    key.append((name, tuple(v) if isinstance(v, list | tuple) else v))
        return tuple(key)

    def variable_parameters(self) -> tuple[str, ...]:
        """Dotted names that :func:`evplan.simulate_batch` can vary for this vehicle.

        Every entry of the parameter vector the model Functions read, plus the run
        settings :data:`RUN_PARAMETERS`; not what a tabulated motor map bakes in.
        """
        if self.motor.measured_map:  # the coefficients are not used
            baked = tuple(n for n in TABLE_PARAMETERS if "loss_coefficient" in n)
        else:
            baked = TABLE_PARAMETERS if self.motor.map_method != "analytic" else ()
        if not self.thermal:  # nothing reads them (the ambient temperature neither)
            baked += tuple(n for n in PARAMETER_NAMES if n.split(".")[0] in THERMAL_SECTIONS)
            baked += ("environment.ambient_temp_c", "environment.solar_load_w")
        return tuple(n for n in PARAMETER_NAMES if n not in baked) + RUN_PARAMETERS

    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict of all parameters (and ``meta``), TOML-compatible."""
        out: dict[str, Any] = {"meta": dict(self.meta)}
        for sec in _SECTIONS:
            if getattr(self, sec) is None:
                continue
            d = dataclasses.asdict(getattr(self, sec))
            out[sec] = {
                k: (list(v) if isinstance(v, tuple) else v)
                for k, v in d.items()
                if v != ()  # an optional table not given
                and v is not None  # a start temperature not set (the ambient)
                and (self.thermal or not thermal_name(f"{sec}.{k}"))
            }
        if self.charging is not None:
            out["charging"] = {
                k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self.charging).items()
            }
        return out

    def describe(self) -> str:
        """Multi-line human-readable summary."""
        b, body, m = self.battery, self.body, self.motor
        ratio = self.driveline.gear_ratio * self.driveline.final_drive_ratio
        cda = body.drag_coefficient * body.frontal_area_m2
        ocv_lo, ocv_hi = b.cells_in_series * b.cell_ocv_v[0], b.cells_in_series * b.cell_ocv_v[-1]
        lines = [
            f"{self.name}: {self.meta.get('description', '')}".rstrip(": "),
            f"  mass {body.mass_kg:.0f} kg, CdA {cda:.3f} m², "
            f"Crr {body.rolling_resistance_coefficient:.4f}",
            f"  motor {w_to_kw(m.peak_power_w):.0f} kW / {m.peak_torque_nm:.0f} N·m, "
            f"ratio {ratio:.2f}",
            f"  battery {b.capacity_ah:.1f} Ah, {ohm_to_mohm(b.resistance_ohm):.0f} mΩ, "
            f"{wh_to_kwh(b.nominal_energy_wh):.1f} kWh nominal, OCV {ocv_lo:.0f}–{ocv_hi:.0f} V",
            f"  auxiliaries {self.auxiliaries.power_w:.0f} W",
        ]
        pairs = [("cell_r1_ohm", "cell_c1_f"), ("cell_r2_ohm", "cell_c2_f")][: b.rc_pairs]
        if pairs:
            parts = []
            for j, (r, c) in enumerate(pairs):
                rr, cc = np.asarray(getattr(b, r)), np.asarray(getattr(b, c))
                tau = rr * cc  # per SOC breakpoint (a constant broadcasts)
                parts.append(
                    f"R{j + 1} {ohm_to_mohm(rr.min()):.2g}–{ohm_to_mohm(rr.max()):.2g} mΩ, "
                    f"τ{j + 1} {tau.min():.3g}–{tau.max():.3g} s"
                )
            lines.insert(4, f"  polarisation ({b.rc_pairs} RC per cell): " + "; ".join(parts))
        if self.thermal:
            c, h, t = self.cabin, self.hvac, self.battery_thermal
            lines.append(
                f"  thermal: cabin {c.heat_capacity_j_per_k / 1000:.1f} kJ/K, pack "
                f"{t.heat_capacity_j_per_k / 1000:.1f} kJ/K, "
                f"{h.heat_source.replace('_', ' ')} heating to {h.set_point_c:g} °C "
                f"(≤ {w_to_kw(h.max_electrical_power_w):.1f} kW)"
            )
        return "\n".join(lines)


def _split(name: str) -> tuple[str, str]:
    sec, _, key = name.partition(".")
    if sec not in _SECTIONS:
        raise InputError(unknown(sec, list(_SECTIONS), "section"), source=name)
    names = [f.name for f in dataclasses.fields(_SECTIONS[sec])]
    if key not in names:
        raise InputError(unknown(key, names, f"key in [{sec}]"), source=name)
    return sec, key


def _validate_section(sec: str, obj, source: str) -> None:
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        where = f"{source}: [{sec}] {f.name}"
        if "choices" in f.metadata:
            if value not in f.metadata["choices"]:
                raise InputError(
                    f"must be one of {f.metadata['choices']}, got {value!r}", source=where
                )
            continue
        if "range" not in f.metadata:
            continue
        if not is_number(value):
            raise InputError(f"must be a number, got {value!r}", source=where)
        if f.metadata.get("integer") and not isinstance(value, int):
            raise InputError(f"must be a whole number, got {value!r}", source=where)
        lo, hi, lo_open = f.metadata["range"]
        bad = not math.isfinite(value)
        bad |= lo is not None and (value <= lo if lo_open else value < lo)
        bad |= hi is not None and value > hi
        if bad:
            lo_s = "-inf" if lo is None else f"{lo:g}"
            hi_s = "inf" if hi is None else f"{hi:g}"
            bracket = "(" if lo_open else "["
            raise InputError(
                f"value {value!r} is outside its physical range {bracket}{lo_s}, {hi_s}] "
                f"({f.metadata['doc']})",
                source=where,
            )


def _validate_loss_map(m: Motor, source: str) -> None:
    where = f"{source}: [motor] loss map"
    parts = (m.loss_map_torque_nm, m.loss_map_speed_radps, m.loss_map_w)
    if not any(parts):
        return
    if m.map_method == "analytic":
        raise InputError(
            'a measured loss map needs map_method = "bspline" (or "linear"), not "analytic"',
            source=where,
        )
    try:
        tq, sp, loss = (np.asarray(x, dtype=float) for x in parts)
    except (TypeError, ValueError):
        raise InputError("the loss map must hold numbers", source=where) from None
    if tq.ndim != 1 or sp.ndim != 1 or tq.size < 4 or sp.size < 4:
        raise InputError("the grid needs at least 4 torques and 4 speeds", source=where)
    if loss.size != tq.size * sp.size:
        raise InputError(
            f"loss_map_w has {loss.size} values for a {tq.size} x {sp.size} grid", source=where
        )
    if not (np.all(np.isfinite(tq)) and np.all(np.isfinite(sp)) and np.all(np.isfinite(loss))):
        raise InputError("the loss map holds a non-finite value", source=where)
    if np.any(np.diff(tq) <= 0) or np.any(np.diff(sp) <= 0):
        raise InputError("torques and speeds must increase strictly", source=where)
    if tq[0] > 0 or sp[0] > 0:
        raise InputError("the grid must start at zero torque and zero speed", source=where)
    if tq[-1] < m.peak_torque_nm or sp[-1] < rpm_to_radps(m.max_speed_rpm) * (1 - 1e-9):
        raise InputError(
            f"the grid ends at {tq[-1]:g} N·m and {sp[-1]:g} rad/s; it must reach the peak "
            f"torque {m.peak_torque_nm:g} N·m and the maximum speed "
            f"{rpm_to_radps(m.max_speed_rpm):g} rad/s (no extrapolation)",
            source=where,
        )
    if np.any(loss < 0):
        k = int(np.argmax(loss < 0))
        raise InputError(
            f"negative loss {loss[k]:g} W at {tq[k // sp.size]:g} N·m, {sp[k % sp.size]:g} rad/s",
            source=where,
        )


def read_loss_map(path: str | Path) -> dict[str, tuple[float, ...]]:
    """A measured motor-loss map from a CSV file, as the three ``loss_map_*`` fields.

    Columns ``torque_nm``, ``speed_rpm`` or ``speed_radps``, ``loss_w``; one row per grid
    point, the points forming a full rectangular grid (any order). Errors name the file
    and the row.
    """
    src = str(path)
    cols = {
        "torque": {"torque_nm": 1.0},
        "speed": {"speed_rpm": rpm_to_radps(1.0), "speed_radps": 1.0},
        "loss": {"loss_w": 1.0},
    }
    table = read_table(
        read_text_file(path),
        src,
        cols,
        required=tuple(cols),
        accepted="torque_nm, speed_rpm (or speed_radps) and loss_w",
    )
    pts: dict[tuple[float, float], float] = {}
    for k, (t, s, loss) in enumerate(
        zip(table["torque"], table["speed"], table["loss"], strict=True)
    ):
        if (t, s) in pts:
            raise InputError(
                f"the point ({t:g} N·m, {s:g} rad/s) is repeated", source=src, row=table.lines[k]
            )
        pts[(float(t), float(s))] = float(loss)
    tq = sorted({t for t, _ in pts})
    sp = sorted({s for _, s in pts})
    if len(pts) != len(tq) * len(sp):
        absent = next((t, s) for t in tq for s in sp if (t, s) not in pts)
        raise InputError(
            f"not a full grid: {len(tq)} torques x {len(sp)} speeds need {len(tq) * len(sp)} "
            f"rows, found {len(pts)} (e.g. no row for {absent[0]:g} N·m, {absent[1]:g} rad/s)",
            source=src,
        )
    return {
        "loss_map_torque_nm": tuple(tq),
        "loss_map_speed_radps": tuple(sp),
        "loss_map_w": tuple(pts[(t, s)] for t in tq for s in sp),
    }


def _validate_soc_limits(b: Battery, source: str) -> None:
    where = f"{source}: [battery]"
    if not b.min_soc < b.max_soc:
        raise InputError(
            f"min_soc ({b.min_soc:g}) must be below max_soc ({b.max_soc:g})", source=where
        )
    if not b.min_soc <= b.initial_soc <= b.max_soc:
        raise InputError(
            f"initial_soc {b.initial_soc:g} is outside [min_soc, max_soc] = "
            f"[{b.min_soc:g}, {b.max_soc:g}]",
            source=where,
        )


def _validate_rc(b: Battery, source: str) -> None:
    """The RC tables: none, pair 1, or both pairs; one value each or one per SOC point."""
    where = f"{source}: [battery] polarisation (cell_r1_ohm, cell_c1_f, cell_r2_ohm, cell_c2_f)"
    given = {k: getattr(b, k) for k in RC_KEYS if getattr(b, k)}
    if not given:
        return
    pair1, pair2 = ("cell_r1_ohm", "cell_c1_f"), ("cell_r2_ohm", "cell_c2_f")
    for pair in (pair1, pair2):
        if (pair[0] in given) != (pair[1] in given):
            have, lack = (pair[0], pair[1]) if pair[0] in given else (pair[1], pair[0])
            raise InputError(
                f"{have} needs {lack} (an RC pair is a resistance and a capacitance)", source=where
            )
    if pair2[0] in given and pair1[0] not in given:
        raise InputError(
            "cell_r2_ohm/cell_c2_f need the first pair cell_r1_ohm/cell_c1_f", source=where
        )
    if pair1[0] not in given:
        raise InputError("cell_rc_soc needs cell_r1_ohm and cell_c1_f", source=where)
    for key, values in given.items():
        if not isinstance(values, tuple):
            raise InputError(f"{key} must be a number or a list of numbers", source=where)
        for i, x in enumerate(values):
            if not is_finite(x):
                raise InputError(f"{key}[{i}] must be a finite number, got {x!r}", source=where)
    soc = b.cell_rc_soc
    n = len(soc)
    if soc and (n < 2 or np.any(np.diff(soc) <= 0) or soc[0] > 0 or soc[-1] < 1):
        raise InputError(
            "cell_rc_soc must have 2 or more points, increase strictly and span 0 to 1",
            source=where,
        )
    limits = {"cell_r1_ohm": 0.5, "cell_r2_ohm": 0.5, "cell_c1_f": 1e7, "cell_c2_f": 1e7}
    for key, hi in limits.items():
        values = given.get(key, ())
        if values and len(values) not in ({1, n} if n else {1}):
            raise InputError(
                f"{key} has {len(values)} values: give one, or one per cell_rc_soc point ({n})"
                if n
                else f"{key} has {len(values)} values: give one value, or "
                "cell_rc_soc breakpoints for a table",
                source=where,
            )
        if any(not 0 < x <= hi for x in values):
            unit = "Ω" if key.endswith("ohm") else "F"
            raise InputError(f"{key} must be in (0, {hi:g}] {unit}", source=where)


def _validate_tables(b: Battery, source: str) -> None:
    where = f"{source}: [battery] cell_ocv_soc/cell_ocv_v"
    for key in ("cell_ocv_soc", "cell_ocv_v"):
        values = getattr(b, key)
        if not isinstance(values, tuple | list):
            raise InputError(f"{key} must be a list of numbers, got {values!r}", source=where)
        for i, x in enumerate(values):
            if not is_finite(x):
                raise InputError(f"{key}[{i}] must be a finite number, got {x!r}", source=where)
    soc, ocv = np.asarray(b.cell_ocv_soc, float), np.asarray(b.cell_ocv_v, float)
    if soc.size < 2 or soc.size != ocv.size:
        raise InputError("need two equally long lists with at least 2 points", source=where)
    if np.any(np.diff(soc) <= 0) or soc[0] > 0 or soc[-1] < 1:
        raise InputError("cell_ocv_soc must increase strictly and span 0 to 1", source=where)
    if np.any(ocv <= 0) or np.any(ocv > 10) or np.any(np.diff(ocv) < 0):
        raise InputError(
            "cell_ocv_v must be in (0, 10] V and non-decreasing with SOC", source=where
        )


# --------------------------------------------------------------------- loading
def _packaged_vehicles() -> dict[str, Path]:
    return packaged_files("evplan.model", "data/vehicles", ".toml")


def available_vehicles() -> list[str]:
    """Names of the packaged vehicles."""
    return list(_packaged_vehicles())


def load_vehicle(name_or_path: str | Path) -> Vehicle:
    """Load a packaged vehicle by name, or a TOML vehicle file by path.

    Parameters
    ----------
    name_or_path : str or Path
        A packaged name (see :func:`available_vehicles`) or a path, by the rule of
        :func:`evplan.io.is_path` (a separator or a ``.toml`` ending makes a path).
    """
    if isinstance(name_or_path, Vehicle):
        return name_or_path
    path, source = resolve(
        name_or_path, kind="vehicle", suffix=".toml", packaged=_packaged_vehicles()
    )
    return vehicle_from_toml(read_text_file(path), source=source, base_dir=path.parent)


def vehicle_from_toml(
    text: str, source: str = "<string>", base_dir: str | Path | None = None
) -> Vehicle:
    """Build a :class:`Vehicle` from TOML text (see the module docstring for the format)."""
    data = parse_toml(text, source)
    return vehicle_from_dict(data, source=source, base_dir=base_dir)


def vehicle_from_dict(
    data: dict, source: str = "<dict>", base_dir: str | Path | None = None
) -> Vehicle:
    """Build a :class:`Vehicle` from a nested dict as in a TOML vehicle file.

    ``base_dir``: where files the vehicle file names (``loss_map_file``) are read from
    (default: the current folder).
    """
    if not isinstance(data, dict):
        raise InputError(f"expected a table of tables, got {type(data).__name__}", source=source)
    data = dict(data)
    meta = data.pop("meta", None)
    if not isinstance(meta, dict) or "name" not in meta:
        raise InputError('missing [meta] table with at least name = "..."', source=source)
    if not isinstance(meta["name"], str) or not meta["name"].strip():
        raise InputError(
            f'[meta] name must be a non-empty string (name = "..."), got {meta["name"]!r}',
            source=source,
        )
    kw: dict[str, Any] = {}
    for sec, table in data.items():
        if sec == "charging":
            kw["charging"] = _charging_from(table, source)
            continue
        if sec not in _SECTIONS:
            raise InputError(unknown(sec, ["meta", *_SECTIONS, "charging"], "table"), source=source)
        if not isinstance(table, dict):
            raise InputError(f"[{sec}] must be a table", source=source)
        cls = _SECTIONS[sec]
        fields = {f.name: f for f in dataclasses.fields(cls)}
        if sec == "motor" and "loss_map_file" in table:  # a measured map, beside the file
            table = dict(table)
            name = table.pop("loss_map_file")
            if not isinstance(name, str):
                raise InputError(
                    f"[motor] loss_map_file must be a file name, got {name!r}", source=source
                )
            table.update(read_loss_map(Path(base_dir or ".") / name))
        for key in table:
            if key not in fields:
                raise InputError(unknown(key, list(fields), f"key in [{sec}]"), source=source)
        missing = [
            f.name
            for f in fields.values()
            if f.name not in table
            and f.default is dataclasses.MISSING
            and f.default_factory is dataclasses.MISSING
        ]
        if missing:
            raise InputError(f"[{sec}] is missing {', '.join(missing)}", source=source)
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
        kw[sec] = cls(**values)
    for sec in ("body", "driveline", "motor", "battery"):
        if sec not in kw:
            raise InputError(f"missing [{sec}] table", source=source)
    try:
        return Vehicle(name=str(meta["name"]), meta=meta, **kw)
    except InputError as exc:
        raise InputError(str(exc).removeprefix(f"{meta['name']}: "), source=source) from None


def _charging_from(table, source: str) -> Charging:
    """The ``[charging]`` table: known keys, the two curve lists, numbers."""
    if not isinstance(table, dict):
        raise InputError("[charging] must be a table", source=source)
    fields = {f.name for f in dataclasses.fields(Charging)}
    for key in table:
        if key not in fields:
            raise InputError(unknown(key, sorted(fields), "key in [charging]"), source=source)
    for key in ("dc_soc", "dc_power_w"):
        v = table.get(key)
        if not isinstance(v, list) or not all(is_finite(x) for x in v):
            raise InputError(
                f"[charging] {key} must be a list of numbers, got {v!r}"[:200], source=source
            )
    values = {k: tuple(float(x) for x in v) if isinstance(v, list) else v for k, v in table.items()}
    return Charging(**values)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            repr(v)
            if math.isfinite(v)
            else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
        )
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    return _toml_string(str(v))


def _toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped (the JSON
    escapes are TOML's; DEL too), so any text reads back as it was."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_key(k: str) -> str:
    return k if k and k.replace("_", "").isalnum() and k.isascii() else _toml_string(k)


def parameter_title(key: str) -> str:
    """A vehicle parameter key (``section.field``) as a reader's name with its unit, from
    the field's documentation: ``motor.peak_power_w`` -> ``motor: peak power [W]``."""
    sec, _, name = key.partition(".")
    cls = _SECTIONS.get(sec)
    f = next((x for x in dataclasses.fields(cls) if x.name == name), None) if cls else None
    doc = f.metadata.get("doc", "") if f is not None else ""
    if not doc:
        from evplan.units import label

        return f"{sec}: {label(name)}" if name else key
    return f"{sec}: {doc}"


def _field_comment(sec: str, f) -> str:
    doc = f.metadata.get("doc", "")
    lo, hi, lo_open = f.metadata.get("range", (None, None, False))
    parts = [doc] if doc else []
    if lo is not None or hi is not None:
        parts.append(f"range {'(' if lo_open else '['}{lo:g}, {hi:g}]")
    if "choices" in f.metadata:
        parts.append("one of " + ", ".join(f.metadata["choices"]))
    if f.default is not dataclasses.MISSING:
        parts.append(f"optional, default {_toml_value(f.default)}")
    return "# " + "; ".join(parts) if parts else ""


def vehicle_to_toml(vehicle: Vehicle, header: str = "", *, comments: bool = False) -> str:
    """Serialise a vehicle to TOML text that :func:`vehicle_from_toml` reads back.

    ``header`` is prepended as ``#`` comment lines; ``comments=True`` puts each key's
    meaning, unit, range and default above it.
    """
    d = vehicle.to_dict()
    lines = [f"# {h}".rstrip() for h in header.splitlines()] if header else []
    lines = [line.replace("\r", " ") for line in lines]
    lines.append("[meta]")
    meta = d.pop("meta")
    subtables = {k: v for k, v in meta.items() if isinstance(v, dict)}
    lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in meta.items() if k not in subtables]
    for name, table in subtables.items():
        lines.append(f"\n[meta.{_toml_key(name)}]")
        lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items()]
    for sec, table in d.items():
        cls = _SECTIONS.get(sec, Charging)
        lines.append(f"\n[{sec}]")
        if comments and cls.__doc__:
            lines.append(f"# {cls.__doc__.splitlines()[0]}")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for k, v in table.items():
            note = _field_comment(sec, fields[k]) if comments else ""
            lines += [note] if note else []
            lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def vehicle_template(
    based_on: str | Path = "nissan_leaf_30kwh", *, name: str = "my_vehicle"
) -> str:
    """A commented vehicle file to start from: every key with its meaning, unit and range.

    The values are those of ``based_on``; ``[meta.sources]`` says so for every number,
    to be replaced by where each of your numbers comes from. The text loads as it is.
    """
    base = load_vehicle(based_on)
    src = base.meta.get("sources", {})
    sources = {
        k: f"TODO: your source (template value from {base.name}: {src.get(k, 'see its file')})"
        for k in src
    }
    meta = {
        "name": name,
        "description": f"TODO: describe the vehicle (started from the {base.name} template)",
        "sources": sources,
    }
    header = (
        f"evplan vehicle file, started from the template of {base.name}.\n"
        "Units are in the key names (SI unless the name says otherwise). Change the values,\n"
        "say in [meta.sources] where each number comes from, then check it with\n"
        "  evplan vehicles show THIS_FILE.toml"
    )
    return vehicle_to_toml(dataclasses.replace(base, name=name, meta=meta), header, comments=True)
