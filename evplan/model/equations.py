"""The vehicle, powertrain and battery equations, written once in CasADi.

Everything here is symbolic. :class:`ModelFunctions` builds, for one vehicle
*structure* (motor loss table, OCV table), a catalogue of named ``casadi.Function``
objects that take the numeric parameters as an input vector ``p`` (ordered as
:data:`evplan.model.params.SI_PARAMETER_NAMES`). The forward simulator maps them over a
cycle; the optimiser calls them on its decision variables. Nothing else in evplan
evaluates vehicle physics.

Equations (after Urazel & Keskin, eqs. 1–13; SI units throughout):

* effective mass ``m_eff = m + J_wheels/r² + J_motor·G²/r²`` with ``G = i_gear·i_final``;
* aerodynamic drag ``F_aero = ½ ρ C_d A (v + v_w)|v + v_w|`` (head wind ``v_w > 0``);
* rolling resistance ``F_roll = C_rr m g cos θ``, grade ``F_grade = m g sin θ``,
  ``θ = atan(grade)``; inertia ``F_inertia = m_eff a``;
* at standstill (``v = 0``) the brakes hold the vehicle: no force reaches the motor;
* wheel torque ``T_w = F r``, motor speed ``ω_m = G v / r``;
* traction (``T_w ≥ 0``): ``T_m = T_w / (G η_t)`` (driveline losses are supplied by the
  motor); braking: the motor is asked for ``regen_gain·T_w·η_t/G``, limited by its torque
  curve and by what the battery accepts at its terminals (``max_charge_power_w``, and
  near ``max_soc`` only what fills it to ``max_soc`` in the step, as a BMS does); the
  torque at which the battery power equals ``−acceptance`` has a closed form because the
  loss is quadratic in torque (see :func:`charge_limited_torque`); friction brakes take
  the rest;
* motor torque limit ``T_max(ω) = min(T_peak, P_peak/ω)``;
* motor losses ``P_loss = loss_scale·(k_c T² + k_i ω + k_w ω³)`` (copper, iron, windage),
  evaluated from the coefficients in ``p`` (``map_method = "analytic"``, the default), or
  the same loss model tabulated on a torque–speed grid and used as a 2-D lookup table
  (``"bspline"``/``"linear"``, the paper's method; the table is then structural);
* motor electrical power ``P_e = T_m ω_m + P_loss``; battery terminal power
  ``P_b = P_e + P_aux``;
* battery: ``Voc(SOC) = n_s·ocv_cell(SOC)``, ``R = n_s R_cell / n_p``; the current solves
  ``Voc·I = I² R + P_b`` (eq. 12), taken as the root ``I = 2 P_b / (Voc + √(Voc² − 4 R P_b))``
  (no cancellation at small power); it exists only for ``P_b ≤ Voc²/(4R)``;
* SOC by coulomb counting, ``dSOC/dt = −I / (3600 C η_d)`` when discharging and
  ``−η_c I / (3600 C)`` when charging (``C`` pack capacity in Ah).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from evplan.model.params import SI_PARAMETER_NAMES, Vehicle
from evplan.units import COULOMB_PER_AH, c_to_k, rpm_to_radps

#: A CasADi expression or a number (what the symbolic building blocks take).
Sym = ca.SX | ca.MX | ca.DM | float


#: Outputs of :attr:`ModelFunctions.power_flow`, in order.
POWER_FLOW_OUTPUTS: tuple[str, ...] = (
    "aero_force_n",
    "rolling_force_n",
    "grade_force_n",
    "inertia_force_n",
    "tractive_force_n",
    "wheel_torque_nm",
    "wheel_speed_radps",
    "wheel_power_w",
    "motor_speed_radps",
    "motor_torque_nm",
    "motor_torque_limit_nm",
    "motor_mechanical_power_w",
    "motor_loss_w",
    "motor_electrical_power_w",
    "motor_efficiency",
    "driveline_loss_w",
    "friction_brake_power_w",
    "aux_power_w",
    "battery_power_w",
    "aero_power_w",
    "rolling_power_w",
    "grade_power_w",
    "inertia_power_w",
    "torque_shortfall_nm",
    "speed_excess_radps",
    "power_shortfall_w",
    "charge_acceptance_w",
    "soc_limit_brake_power_w",
)

#: Outputs of :attr:`ModelFunctions.battery`, in order.
BATTERY_OUTPUTS: tuple[str, ...] = (
    "battery_current_a",
    "ocv_v",
    "terminal_voltage_v",
    "battery_loss_w",
    "battery_max_power_w",
    "polarization_voltage_v",
    "soc_rate_per_s",
)

#: Width of the chunks the simulator evaluates at once (see :meth:`ModelFunctions.chunked`).
CHUNK = 64


class Switches:
    """The model's non-smooth operations, exact or smoothed.

    The simulator uses the exact model (``smooth=False``: ``if_else``, ``fmax``, ``fabs``).
    The optimiser needs derivatives that do not jump, so with ``smooth=True`` the same
    equations use ``select(c, a, b) = b + (a - b)·(1 + tanh(c/w))/2``,
    ``max(x, y) = (x + y + √((x - y)² + w²))/2`` (error ≤ w/2) and ``abs(x) = √(x² + w²)``.
    Each call states its width ``w`` in the unit of its argument (300 N on the
    traction/regeneration switch, 10 N·m on torque limits, 5 A on the coulombic-efficiency
    switch, 0.02 on OCV breakpoints): wide enough for Newton steps to cross the switches,
    while the smoothed and exact models differ only where the switched quantities are
    small, so re-simulating an optimum with the exact model changes its SOC drop by less
    than 0.5 % (the tests' bound, on every packaged cycle; measured at most 0.24 %, US06
    same-stops). The trip NLP with IPOPT has no traction switch: its motor torque is an
    input bounded below by the lines of ``torque_control`` (:meth:`ModelFunctions._power_flow`).
    """

    def __init__(self, smooth: bool, scale: float = 1.0):
        self.smooth = smooth
        self.scale = scale  # multiplies every width (tests check that results converge)

    def select(self, c: Sym, a: Sym, b: Sym, w: float) -> Sym:
        """``a`` where ``c > 0``, else ``b``."""
        if not self.smooth:
            return ca.if_else(c > 0, a, b)
        return b + (a - b) * 0.5 * (1 + ca.tanh(c / (w * self.scale)))

    def max(self, x: Sym, y: Sym, w: float) -> Sym:
        """Maximum of ``x`` and ``y``."""
        if not self.smooth:
            return ca.fmax(x, y)
        return 0.5 * (x + y + ca.sqrt((x - y) ** 2 + (w * self.scale) ** 2))

    def min(self, x: Sym, y: Sym, w: float) -> Sym:
        """Minimum of ``x`` and ``y``."""
        if not self.smooth:
            return ca.fmin(x, y)
        return 0.5 * (x + y - ca.sqrt((x - y) ** 2 + (w * self.scale) ** 2))

    def abs(self, x: Sym, w: float) -> Sym:
        """Absolute value."""
        if not self.smooth:
            return ca.fabs(x)
        return ca.sqrt(x**2 + (w * self.scale) ** 2)


EXACT = Switches(False)


class Params:
    """Named access to the entries of the symbolic parameter vector ``p``."""

    def __init__(self, p: Sym):
        self.p = p
        self._index = {n: i for i, n in enumerate(SI_PARAMETER_NAMES)}

    def __getitem__(self, name: str):
        return self.p[self._index[name]]


def n_params() -> int:
    """Length of the parameter vector ``p``."""
    return len(SI_PARAMETER_NAMES)


# ------------------------------------------------------------- building blocks
def effective_mass(P: Params) -> Sym:
    """Mass plus rotating-inertia equivalent at the wheel [kg]."""
    r = P["body.wheel_radius_m"]
    G = P["driveline.gear_ratio"] * P["driveline.final_drive_ratio"]
    return (
        P["body.mass_kg"]
        + P["body.wheel_inertia_kgm2"] / r**2
        + P["motor.rotor_inertia_kgm2"] * G**2 / r**2
    )


def road_forces(
    v: Sym, a: Sym, grade: Sym, wind: Sym, P: Params, sw: Switches = EXACT
) -> tuple[Sym, Sym, Sym, Sym]:
    """Aero, rolling, grade and inertia forces [N] at speed ``v`` and acceleration ``a``."""
    m, g = P["body.mass_kg"], P["environment.gravity_mps2"]
    # cos θ and sin θ of θ = atan(grade), without trigonometric calls
    inv_hyp = 1 / ca.sqrt(1 + grade**2)
    v_air = v + wind
    f_aero = (
        0.5
        * P["environment.air_density_kgpm3"]
        * P["body.drag_coefficient"]
        * P["body.frontal_area_m2"]
        * v_air
        * sw.abs(v_air, 0.1)
    )
    f_roll = P["body.rolling_resistance_coefficient"] * m * g * inv_hyp
    f_grade = m * g * grade * inv_hyp
    f_inertia = effective_mass(P) * a
    moving = v > 0
    return tuple(ca.if_else(moving, f, 0) for f in (f_aero, f_roll, f_grade, f_inertia))


def motor_torque_limit(omega: Sym, P: Params, sw: Switches = EXACT) -> Sym:
    """Motor torque available at speed ``omega`` [N·m]: ``min(T_peak, P_peak/ω)``."""
    return sw.min(P["motor.peak_torque_nm"], P["motor.peak_power_w"] / ca.fmax(omega, 1e-3), 10.0)


def loss_table(vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Torque grid [N·m], speed grid [rad/s] and loss table [W] of a tabulated motor map.

    The grid spans 0–110 % of peak torque and maximum speed so that demands just past
    the limits (which the simulator flags) are still interpolated, not extrapolated.
    """
    m = vehicle.motor
    if m.measured_map:
        torque, speed = np.asarray(m.loss_map_torque_nm), np.asarray(m.loss_map_speed_radps)
        return torque, speed, np.asarray(m.loss_map_w).reshape(torque.size, speed.size)
    torque = np.linspace(0.0, 1.1 * m.peak_torque_nm, m.map_torque_points)
    speed = np.linspace(0.0, 1.1 * rpm_to_radps(m.max_speed_rpm), m.map_speed_points)
    T, W = np.meshgrid(torque, speed, indexing="ij")
    loss = (
        m.copper_loss_coefficient_w_per_nm2 * T**2
        + m.iron_loss_coefficient_w_per_radps * W
        + m.windage_loss_coefficient_w_per_radps3 * W**3
    )
    return torque, speed, loss


def piecewise_linear(
    x: Sym, xs: ArrayLike, ys: ArrayLike, sw: Switches = EXACT, width: float = 0.0
) -> Sym:
    """Linear interpolation through ``(xs, ys)`` as a sum of hinges, for symbolic ``x``.

    ``y(x) = y_0 + s_0 (x - x_0) + Σ_i (s_i - s_{i-1}) max(x - x_i, 0)`` equals the linear
    interpolant exactly on ``[x_0, x_n]`` (and extrapolates with the end slopes). It is
    plain SX arithmetic, so it costs no Function call per evaluation.
    """
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    slopes = np.diff(ys) / np.diff(xs)
    y = ys[0] + slopes[0] * (x - xs[0])
    for i in range(1, slopes.size):
        y += (slopes[i] - slopes[i - 1]) * sw.max(x - xs[i], 0, width)
    return y


def _ocv_lookup(vehicle: Vehicle, sw: Switches):
    b = vehicle.battery
    return lambda soc: piecewise_linear(soc, b.cell_ocv_soc, b.cell_ocv_v, sw, 0.02)


def _rc_lookup(vehicle: Vehicle, sw: Switches, P: Params):
    """``soc -> [(R_pack, C_pack), ...]`` of the RC pairs [Ω, F] (tables baked in).

    Pack values from cells: ``R = n_s/n_p R_cell``, ``C = n_p/n_s C_cell`` (so the time
    constant is the cell's); a single value is a constant, a list is a piecewise-linear
    table over ``cell_rc_soc``.
    """
    b = vehicle.battery
    ns, npar = P["battery.cells_in_series"], P["battery.cells_in_parallel"]
    keys = [("cell_r1_ohm", "cell_c1_f"), ("cell_r2_ohm", "cell_c2_f")][: b.rc_pairs]

    def value(key, soc):
        tab = getattr(b, key)
        if len(tab) == 1:
            return tab[0]
        return piecewise_linear(ca.fmin(ca.fmax(soc, 0), 1), b.cell_rc_soc, tab, sw, 0.02)

    return lambda soc: [(ns / npar * value(r, soc), npar / ns * value(c, soc)) for r, c in keys]


def _motor_loss_lookup(vehicle: Vehicle, method: str) -> ca.Function:
    torque, speed, loss = loss_table(vehicle)
    return ca.interpolant(
        "motor_loss_map",
        method,
        [torque, speed],
        loss.ravel(order="F"),
    )


def pack(
    soc: Sym, P: Params, ocv: Callable[[Sym], Sym], r_factor: Sym = 1.0
) -> tuple[Sym, Sym, Sym]:
    """Pack open-circuit voltage [V], internal resistance [Ω] and capacity [Ah] at ``soc``.

    ``Voc = n_s·ocv_cell(SOC)`` (SOC clamped to [0, 1] for the table), ``R = n_s R_cell /
    n_p`` (times ``r_factor``, the pack temperature's factor), ``C = n_p C_cell``.
    """
    ns, npar = P["battery.cells_in_series"], P["battery.cells_in_parallel"]
    voc = ns * ocv(ca.fmin(ca.fmax(soc, 0), 1))
    res = ns / npar * P["battery.cell_resistance_ohm"] * r_factor
    return voc, res, npar * P["battery.cell_capacity_ah"]


def charge_limited_torque(
    omega: Sym, acceptance_w: Sym, P: Params, sw: Switches = EXACT, aux_w: Sym | None = None
) -> Sym:
    """Regenerative motor torque at which the battery takes exactly ``acceptance_w`` [N·m].

    In braking the battery terminal power is ``P_b(T) = T ω + s(k_c T² + k_i ω + k_w ω³)
    + P_aux`` (``s`` the loss scale), a parabola in the torque ``T``. ``P_b = −A`` has the
    root nearest zero ``T = −2c / (ω + √(ω² − 4ac))`` with ``a = s k_c`` and
    ``c = s(k_i ω + k_w ω³) + P_aux + A`` (written so that it has no cancellation and
    holds for ``k_c = 0``). Where ``ω² < 4ac`` no torque makes the battery take ``A``
    and the returned torque lies beyond the parabola's vertex, so it never binds.
    ``aux_w``: the auxiliary load [W] (default the constant ``auxiliaries.power_w``; with a
    thermal model it includes the HVAC).
    """
    s = P["motor.loss_scale"]
    a = s * P["motor.copper_loss_coefficient_w_per_nm2"]
    w = ca.fmax(omega, 1e-3)
    c = (
        s
        * (
            P["motor.iron_loss_coefficient_w_per_radps"] * w
            + P["motor.windage_loss_coefficient_w_per_radps3"] * w**3
        )
        + (P["auxiliaries.power_w"] if aux_w is None else aux_w)
        + acceptance_w
    )
    # floored above zero: where the target is out of reach the root does not bind, and a
    # sqrt(0) would put an infinite derivative (NaN in gradients) into the graph
    disc = sw.max(w**2 - 4 * a * c, 1e-9, 1.0)
    return -2 * c / (w + ca.sqrt(disc))


def charge_acceptance(
    soc: Sym,
    dt: Sym,
    ocv: Callable[[Sym], Sym],
    P: Params,
    sw: Switches = EXACT,
    polarization_v: Sym = 0.0,
    r_factor: Sym = 1.0,
) -> Sym:
    """Most charging power the battery takes at its terminals in a step of ``dt`` [W].

    The smaller of ``max_charge_power_w`` and the power that brings the SOC exactly to
    ``max_soc`` at the end of the step (the current ``I`` with
    ``η_c I dt / (3600 C) = max_soc − soc``; terminal power ``Voc I + R I²``), so a BMS
    never lets the SOC pass its upper limit: what the battery refuses goes to the
    friction brakes.
    """
    voc, res, cap_ah = pack(soc, P, ocv, r_factor)
    headroom = ca.fmax(P["battery.max_soc"] - soc, 0)
    i_acc = (
        headroom * COULOMB_PER_AH * cap_ah / (P["battery.charge_efficiency"] * ca.fmax(dt, 1e-9))
    )
    e = voc - polarization_v
    return sw.min(P["battery.max_charge_power_w"], e * i_acc + res * i_acc**2, 100.0)


# ----------------------------------------------------------------- thermal model
#: Air at the film temperature ``T`` [°C] for the cabin's outside convection: thermal
#: conductivity ``k = K0 + K1·T`` [W/(m·K)] and dynamic viscosity ``μ = M0 + M1·T``
#: [Pa·s] (straight lines through the tables FASTSim 3.1 uses, within 0.6 % over
#: −30…50 °C), Prandtl number 0.709, density of an ideal gas at 101 325 Pa.
AIR_K = (0.02436, 7.6e-5)
AIR_MU = (1.7216e-5, 5.0e-8)
AIR_PR = 0.709
AIR_R_J_PER_KGK = 287.05
SEA_LEVEL_PA = 101325.0
#: Smoothing width of the HVAC's limits in the optimiser's model [W].
HVAC_WIDTH_W = 200.0
#: Below this speed the cabin has its stopped outside coefficient (2 mph, FASTSim's) [m/s].
CABIN_MOVING_MPS = 0.894


def cabin_conductance(v: Sym, t_cab: Sym, t_amb: Sym, P: Params, sw: Switches = EXACT) -> Sym:
    """Cabin–ambient conductance ``U·A`` [W/K] at speed ``v`` [m/s].

    ``A = L·W``; moving, the shell coefficient in series with flat-plate forced
    convection along the car, ``h_out = Nu·k/L`` with ``Nu = max(0.664 Re^½ Pr^⅓,
    (0.037 Re^0.8 − 871) Pr)`` (laminar, turbulent; ``Re = ρ v L / μ`` at the film
    temperature); at rest (below 2 mph) the stopped coefficient in series with the shell.
    """
    length, width = P["cabin.length_m"], P["cabin.width_m"]
    t_film = 0.5 * (t_cab + t_amb)
    k_air = AIR_K[0] + AIR_K[1] * t_film
    mu = AIR_MU[0] + AIR_MU[1] * t_film
    rho = SEA_LEVEL_PA / (AIR_R_J_PER_KGK * c_to_k(t_film))
    re = rho * sw.max(v, 0.0, 0.05) * length / mu
    nu = sw.max(
        0.664 * ca.sqrt(re + 1.0) * AIR_PR ** (1 / 3),
        (0.037 * (re + 1.0) ** 0.8 - 871.0) * AIR_PR,
        10.0,
    )
    h_shell = P["cabin.shell_htc_w_per_m2k"]
    h_move = 1 / (1 / (nu * k_air / length) + 1 / h_shell)
    h_stop = 1 / (1 / P["cabin.stopped_htc_w_per_m2k"] + 1 / h_shell)
    return length * width * sw.select(v - CABIN_MOVING_MPS, h_move, h_stop, 0.3)


def cop(t_ref: Sym, lift_k: Sym, P: Params, sw: Switches = EXACT) -> Sym:
    """Coefficient of performance of a heat pump or the air conditioning [-]:
    ``min(max_cop, cop_fraction_of_ideal · T_ref[K] / max(lift, min_lift_k))``."""
    ideal = c_to_k(t_ref) / sw.max(lift_k, P["hvac.min_lift_k"], 0.5)
    return sw.min(P["hvac.cop_fraction_of_ideal"] * ideal, P["hvac.max_cop"], 0.1)


def hvac_caps(
    t_cab: Sym, P: Params, heat_pump: bool, sw: Switches = EXACT, supply_lift: bool = True
) -> tuple[Sym, Sym, Sym, Sym]:
    """The cabin HVAC's heating and cooling COPs [-] and the most heat it can put into
    and take out of the cabin [W] (``min(Q_max, P_max·COP)``).

    ``COP_h = 1`` for a resistance heater; a heat pump's and the cooling COP from the lift
    between the ambient and, with ``supply_lift`` (``hvac.cop_lift = "supply"``), the air
    the HVAC delivers, at least as warm (heating) or as cool (cooling) as the set point;
    else the cabin's temperature (``"cabin"``, FASTSim's form: a soaked cabin then heats
    at a COP of 8 at −30 °C). A heat pump's COP is at least 1 (a resistive element takes
    over below).
    """
    t_amb, t_set = P["environment.ambient_temp_c"], P["hvac.set_point_c"]
    t_hot = sw.max(t_cab, t_set, 0.5) if supply_lift else t_cab
    t_cold = sw.min(t_cab, t_set, 0.5) if supply_lift else t_cab
    cop_h = sw.max(cop(t_hot, t_hot - t_amb, P, sw), 1.0, 0.05) if heat_pump else 1.0
    cop_c = cop(t_cold, t_amb - t_cold, P, sw)
    q_max, p_max = P["hvac.max_thermal_power_w"], P["hvac.max_electrical_power_w"]
    q_heat = sw.min(q_max, p_max * cop_h, HVAC_WIDTH_W)
    q_cool = sw.min(q_max, p_max * cop_c, HVAC_WIDTH_W)
    return cop_h, cop_c, q_heat, q_cool


def hvac_command(
    q_cab: Sym, t_pack: Sym, cop_h: Sym, cop_c: Sym, P: Params, sw: Switches = EXACT
) -> tuple[Sym, Sym]:
    """The pack's conditioning heat [W] and the HVAC's electrical power [W] for a cabin
    heat ``q_cab`` [W] (+ heating, − cooling).

    Pack: heated below ``pack_heat_below_c`` (by the cabin's heat source), cooled above
    ``pack_cool_above_c``, ``pack_gain_w_per_k`` per kelvin, up to its own electrical
    limit (a BMS function: never a decision of the plan).
    """
    q_max = P["hvac.max_thermal_power_w"]
    k_pack, p_pack_max = P["hvac.pack_gain_w_per_k"], P["hvac.pack_max_electrical_power_w"]
    q_ph = sw.min(
        sw.max(k_pack * (P["hvac.pack_heat_below_c"] - t_pack), 0.0, HVAC_WIDTH_W),
        sw.min(q_max, p_pack_max * cop_h, HVAC_WIDTH_W),
        10.0,
    )
    q_pc = sw.min(
        sw.max(k_pack * (t_pack - P["hvac.pack_cool_above_c"]), 0.0, HVAC_WIDTH_W),
        sw.min(q_max, p_pack_max * cop_c, HVAC_WIDTH_W),
        10.0,
    )
    p_cab = sw.select(q_cab, q_cab / cop_h, -q_cab / cop_c, HVAC_WIDTH_W)
    return q_ph - q_pc, p_cab + q_ph / cop_h + q_pc / cop_c


def hvac_thermostat(
    v: Sym,
    t_cab: Sym,
    t_pack: Sym,
    P: Params,
    heat_pump: bool,
    sw: Switches = EXACT,
    ua: Sym | None = None,
    caps: tuple | None = None,
) -> Sym:
    """The thermostat's cabin heat [W] (+ heating, − cooling), from the state at the start
    of a step.

    ``Q = Q_hold + gain·(T_hold − T_cab)``, ``Q_hold = U·A·(T_hold − T_amb) +
    G_cab·(T_hold − T_pack) − Q_sun`` the net loss at ``T_hold`` (so the cabin settles on it);
    ``T_hold = T_set − deadband·tanh(T_set − T_amb)``, the deadband's edge on the side of
    the ambient (FASTSim's thermostat waits there); clamped to :func:`hvac_caps`.
    """
    t_amb, t_set = P["environment.ambient_temp_c"], P["hvac.set_point_c"]
    # held at the edge of the deadband on the ambient's side (a smooth sign, 1 K wide)
    t_set = t_set - P["hvac.deadband_k"] * ca.tanh(t_set - t_amb)
    ua = cabin_conductance(v, t_cab, t_amb, P, sw) if ua is None else ua
    g_cab = P["battery_thermal.conductance_to_cabin_w_per_k"]
    q_req = (
        ua * (t_set - t_amb)
        + g_cab * (t_set - t_pack)
        - P["environment.solar_load_w"]
        + P["hvac.gain_w_per_k"] * (t_set - t_cab)
    )
    _, _, q_heat, q_cool = hvac_caps(t_cab, P, heat_pump, sw) if caps is None else caps
    return sw.max(sw.min(q_req, q_heat, HVAC_WIDTH_W), -q_cool, HVAC_WIDTH_W)


# ----------------------------------------------------------------- catalogue
def state_names(vehicle: Vehicle) -> tuple[str, ...]:
    """The model state of a vehicle, in order: the SOC, one polarisation voltage per RC
    pair [V], and with a thermal model the cabin and pack temperatures [°C]."""
    return (
        "soc",
        *(f"polarization_{j + 1}_v" for j in range(vehicle.battery.rc_pairs)),
        *(("cabin_temp_c", "pack_temp_c") if vehicle.thermal else ()),
    )


class ModelFunctions:
    """Named CasADi Functions of one vehicle structure (see module docstring).

    Attributes
    ----------
    motor_loss : casadi.Function
        ``(torque_nm, speed_radps, p) -> loss_w`` (on ``|torque|``).
    power_flow : casadi.Function
        ``(speed_mps, acceleration_mps2, grade, wind_speed_mps, p) -> POWER_FLOW_OUTPUTS``,
        with the battery accepting up to ``max_charge_power_w`` (SOC not known).
    power_flow_limited : casadi.Function
        The same with the charge acceptance as an input:
        ``(speed_mps, acceleration_mps2, grade, wind_speed_mps, charge_acceptance_w, p)``.
    battery : casadi.Function
        ``(soc, battery_power_w, p) -> BATTERY_OUTPUTS``.
    battery_step : casadi.Function
        ``(soc, battery_power_w, dt_s, p) -> (soc_next, *BATTERY_OUTPUTS)``: explicit
        coulomb-counting step with the current evaluated at the start-of-step SOC.
    step : casadi.Function
        ``(soc, speed_mps, acceleration_mps2, grade, wind_speed_mps, dt_s, p) ->
        (soc_next, *POWER_FLOW_OUTPUTS, *BATTERY_OUTPUTS)``: one interval of the
        simulation with the SOC-dependent charge acceptance (:func:`charge_acceptance`);
        what the simulator and the optimiser both use.
    longitudinal : casadi.Function
        ``(speed_mps, wheel_force_n, grade, wind_speed_mps, p) -> acceleration_mps2``:
        Newton's law with the same road forces and effective mass (forward-facing use).
    traction_limit : casadi.Function
        ``(speed_mps, p) -> max_wheel_force_n``: the motor torque curve at the wheels.
    road_load : casadi.Function
        ``(p) -> (f0_n, f1_n_per_mps, f2_n_s2_per_m2, effective_mass_kg, weight_n)``: the
        level-road, still-air road load ``F = f0 + f1 v + f2 v²`` of :func:`road_forces` as
        coastdown coefficients (``f1 = 0``: the model has no linear term), the inertia mass
        and the weight ``m g``.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        smooth: bool = False,
        smoothing_scale: float = 1.0,
        hvac_control: bool = False,
        torque_control: bool = False,
    ):
        if hvac_control and not vehicle.thermal:
            raise ValueError("hvac_control needs a thermal model")
        self.hvac_control = hvac_control
        self.structure = vehicle.structure_key()
        self.smooth = smooth
        sw = self.sw = Switches(smooth, smoothing_scale)
        p = ca.SX.sym("p", n_params())
        P = Params(p)
        ocv = _ocv_lookup(vehicle, sw)

        tq, om = ca.SX.sym("torque_nm"), ca.SX.sym("speed_radps")
        if vehicle.motor.map_method == "analytic":
            t_abs = sw.abs(tq, 1.0)
            loss = P["motor.loss_scale"] * (
                P["motor.copper_loss_coefficient_w_per_nm2"] * t_abs**2
                + P["motor.iron_loss_coefficient_w_per_radps"] * om
                + P["motor.windage_loss_coefficient_w_per_radps3"] * om**3
            )
        else:
            # the optimiser needs a C² map: the smooth model always uses the B-spline
            lut = _motor_loss_lookup(vehicle, "bspline" if smooth else vehicle.motor.map_method)
            loss = P["motor.loss_scale"] * sw.max(lut(ca.vertcat(sw.abs(tq, 1.0), om)), 0, 1.0)
        self.motor_loss = ca.Function(
            "motor_loss", [tq, om, p], [loss], ["torque_nm", "speed_radps", "p"], ["loss_w"]
        )

        v, a = ca.SX.sym("speed_mps"), ca.SX.sym("acceleration_mps2")
        grade, wind = ca.SX.sym("grade"), ca.SX.sym("wind_speed_mps")
        acc_w = ca.SX.sym("charge_acceptance_w")
        flow_in = ["speed_mps", "acceleration_mps2", "grade", "wind_speed_mps"]
        self.power_flow_limited = ca.Function(
            "power_flow_limited",
            [v, a, grade, wind, acc_w, p],
            list(self._power_flow(v, a, grade, wind, acc_w, P, p)),
            [*flow_in, "acceptance_w", "p"],
            list(POWER_FLOW_OUTPUTS),
        )
        self.power_flow = ca.Function(
            "power_flow",
            [v, a, grade, wind, p],
            self.power_flow_limited(v, a, grade, wind, P["battery.max_charge_power_w"], p),
            [*flow_in, "p"],
            list(POWER_FLOW_OUTPUTS),
        )

        soc, pb, dt = ca.SX.sym("soc"), ca.SX.sym("battery_power_w"), ca.SX.sym("dt_s")
        outs = self._battery(soc, pb, P, ocv, sw)
        # forward dynamics: acceleration from the force at the wheels (for driver models)
        fw = ca.SX.sym("wheel_force_n")
        fa, fr, fg, _ = road_forces(v, 0.0, grade, wind, P, sw)
        self.longitudinal = ca.Function(
            "longitudinal",
            [v, fw, grade, wind, p],
            [(fw - fa - fr - fg) / effective_mass(P)],
            ["speed_mps", "wheel_force_n", "grade", "wind_speed_mps", "p"],
            ["acceleration_mps2"],
        )
        ratio = P["driveline.gear_ratio"] * P["driveline.final_drive_ratio"]
        r_w = P["body.wheel_radius_m"]
        self.traction_limit = ca.Function(
            "traction_limit",
            [v, p],
            [
                motor_torque_limit(v / r_w * ratio, P, sw)
                * ratio
                * P["driveline.transmission_efficiency"]
                / r_w
            ],
            ["speed_mps", "p"],
            ["max_wheel_force_n"],
        )
        # level road, still air, 1 m/s (exact switches): rolling force and aero coefficient
        f_aero1, f_roll1, _, _ = road_forces(1.0, 0.0, 0.0, 0.0, P, EXACT)
        self.road_load = ca.Function(
            "road_load",
            [p],
            [
                f_roll1,
                0.0 * f_roll1,
                f_aero1,
                effective_mass(P),
                P["body.mass_kg"] * P["environment.gravity_mps2"],
            ],
            ["p"],
            ["f0_n", "f1_n_per_mps", "f2_n_s2_per_m2", "effective_mass_kg", "weight_n"],
        )
        self.battery = ca.Function(
            "battery",
            [soc, pb, p],
            list(outs),
            ["soc", "battery_power_w", "p"],
            list(BATTERY_OUTPUTS),
        )
        bo = self.battery(soc, pb, p)
        self.battery_step = ca.Function(
            "battery_step",
            [soc, pb, dt, p],
            [soc + bo[-1] * dt, *bo],
            ["soc", "battery_power_w", "dt_s", "p"],
            ["soc_next", *BATTERY_OUTPUTS],
        )
        # one interval with the SOC-dependent acceptance: the simulator's and the OCP's step.
        # The state is the SOC, then one polarisation voltage per RC pair (pack) [V].
        pairs = vehicle.battery.rc_pairs
        thermal = vehicle.thermal
        q_cmd = ca.SX.sym("hvac_cabin_heat_w")  # the cabin heat, an input (hvac_control)
        # the motor torque, an input (torque_control: the optimiser's epigraph variable)
        t_cmd = ca.SX.sym("motor_torque_cmd_nm") if torque_control else None
        self._floors = None
        #: the state: the SOC, the polarisation voltages [V], the cabin and pack
        #: temperatures [°C] (a thermal model)
        self.state_names = state_names(vehicle)
        self.n_states = len(self.state_names)
        x = ca.SX.sym("x", self.n_states) if self.n_states > 1 else soc
        soc_x = x[0] if self.n_states > 1 else soc
        u_rc = [x[1 + j] for j in range(pairs)]
        u_pol = sum(u_rc) if pairs else 0.0
        if thermal:
            t_cab, t_pack = x[1 + pairs], x[2 + pairs]
            bt = vehicle.battery_thermal
            r_factor = (
                piecewise_linear(
                    ca.fmin(ca.fmax(t_pack, bt.resistance_temp_c[0]), bt.resistance_temp_c[-1]),
                    bt.resistance_temp_c,
                    bt.resistance_factor,
                    sw,
                    1.0,
                )
                if len(bt.resistance_temp_c) > 1
                else bt.resistance_factor[0]
            )
            pump = vehicle.hvac.heat_source == "heat_pump"
            caps = hvac_caps(t_cab, P, pump, sw, vehicle.hvac.cop_lift == "supply")
            cop_h, cop_c = caps[0], caps[1]
            ua = cabin_conductance(v, t_cab, P["environment.ambient_temp_c"], P, sw)
            q_cab = (
                q_cmd
                if hvac_control
                else hvac_thermostat(v, t_cab, t_pack, P, pump, sw, ua=ua, caps=caps)
            )
            q_pack, p_hvac = hvac_command(q_cab, t_pack, cop_h, cop_c, P, sw)
            acc = charge_acceptance(soc_x, dt, ocv, P, sw, u_pol, r_factor)
            flow = list(self._power_flow(v, a, grade, wind, acc, P, p, p_hvac, t_cmd))
        else:
            r_factor = 1.0
            acc = charge_acceptance(soc_x, dt, ocv, P, sw, u_pol)
            flow = (
                list(self._power_flow(v, a, grade, wind, acc, P, p, 0.0, t_cmd))
                if torque_control
                else self.power_flow_limited(v, a, grade, wind, acc, p)
            )
        pb_flow = flow[POWER_FLOW_OUTPUTS.index("battery_power_w")]
        bo = self._battery(soc_x, pb_flow, P, ocv, sw, u_pol, r_factor)
        bs = [soc_x + bo[-1] * dt, *bo]  # as battery_step, with the polarisation
        soc_next = bs[0]
        if not smooth:  # the acceptance fills to max_soc exactly; drop the round-off above
            soc_next = ca.fmin(soc_next, ca.fmax(P["battery.max_soc"], soc_x))
        nxt = [soc_next]
        current = bs[1 + BATTERY_OUTPUTS.index("battery_current_a")]
        if pairs:  # exact for a current held over the step: u' = u e^(-dt/τ) + I R (1 - e^(-dt/τ))
            decay = [
                (r_j, ca.exp(-dt / (r_j * c_j))) for r_j, c_j in _rc_lookup(vehicle, sw, P)(soc_x)
            ]
            nxt += [
                u * f + current * r_j * (1 - f) for u, (r_j, f) in zip(u_rc, decay, strict=True)
            ]
        nan = ca.DM(float("nan"))
        if thermal:  # explicit Euler over the step, from the start-of-step state
            t_amb = P["environment.ambient_temp_c"]
            q_amb = ua * (t_amb - t_cab)
            q_cp = P["battery_thermal.conductance_to_cabin_w_per_k"] * (t_cab - t_pack)
            q_pa = P["battery_thermal.conductance_to_ambient_w_per_k"] * (t_amb - t_pack)
            q_loss = bs[1 + BATTERY_OUTPUTS.index("battery_loss_w")]
            q_sun = P["environment.solar_load_w"]
            nxt += [
                t_cab + dt * (q_cab + q_amb + q_sun - q_cp) / P["cabin.heat_capacity_j_per_k"],
                t_pack
                + dt * (q_pack + q_loss + q_cp + q_pa) / P["battery_thermal.heat_capacity_j_per_k"],
            ]
            th = [t_amb, *nxt[-2:], q_cab, q_pack, p_hvac, q_amb, q_cp, q_pa, q_loss, cop_h]
            th.append(q_sun)
        else:  # no temperatures: NaN, and no heat
            th = [nan, nan, nan] + [0.0] * 7 + [nan, 0.0]
        th = [t + 0 * v for t in th]
        x_next = ca.vertcat(*nxt) if self.n_states > 1 else soc_next
        extra = ([q_cmd] if hvac_control else []) + ([t_cmd] if torque_control else [])
        floors = [ca.vertcat(*self._floors)] if torque_control else []
        self.step = ca.Function(
            "step",
            [x, v, a, grade, wind, dt, p, *extra],
            [x_next, *flow, *bs[1:], *th, *floors],
            ["x" if self.n_states > 1 else "soc", *flow_in, "dt_s", "p"]
            + (["hvac_cabin_heat_w"] if hvac_control else [])
            + (["motor_torque_cmd_nm"] if torque_control else []),
            ["x_next" if self.n_states > 1 else "soc_next", *STEP_OUTPUTS]
            + (["motor_torque_floors_nm"] if torque_control else []),
        )
        #: the interval inputs of the kernels: speed, acceleration, grade, wind, dt (and
        #: the cabin heat with ``hvac_control``)
        self.n_inputs = 5 + len(extra)
        self._chunked: dict = {}

    # ---------------------------------------------------------------- physics
    def _power_flow(
        self, v, a, grade, wind, acceptance_w, P: Params, p, hvac_w: Sym = 0.0, t_in=None
    ):
        """The power flow (:data:`POWER_FLOW_OUTPUTS`); ``hvac_w``: an auxiliary load on
        top of the constant one (the HVAC's electrical power) [W].

        ``t_in``: the motor torque as an input [N·m] (the optimiser's epigraph variable).
        The exact model's torque is the largest of four lines: traction ``T_w/(Gη)``,
        the braking share ``g·η·T_w/G``, the torque curve ``−T_lim(ω)`` and the torque at
        which the battery takes what it accepts; the first is the largest exactly in
        traction. With ``t_in``, the first two and the (smoothed) larger of the last two
        are kept in ``self._floors``: the optimiser bounds ``t_in`` below by each, an
        exact relaxation wherever more torque costs more energy, with no smoothing of the
        traction/regeneration switch (the two limits, far below the torque in traction,
        are merged: one row fewer per interval, measured 22 instead of 35 iterations and
        24 instead of 29 ms an iteration on UDDS)."""
        sw = self.sw
        f_aero, f_roll, f_grade, f_inertia = road_forces(v, a, grade, wind, P, sw)
        f_total = f_aero + f_roll + f_grade + f_inertia
        r = P["body.wheel_radius_m"]
        G = P["driveline.gear_ratio"] * P["driveline.final_drive_ratio"]
        eta = P["driveline.transmission_efficiency"]
        t_wheel = f_total * r
        w_wheel = v / r
        w_motor = w_wheel * G
        p_wheel = f_total * v
        t_lim = motor_torque_limit(w_motor, P, sw)
        # braking: motor torque limited by its curve and by what the battery accepts at its
        # terminals (closed form); the SOC-limit share is what acceptance < max charge costs
        # the motor torque's lines: traction, the braking share, the battery's acceptance
        t_traction = t_wheel / (G * eta)
        t_braking = P["driveline.regen_gain"] * t_wheel * eta / G
        aux_all = P["auxiliaries.power_w"] + hvac_w
        t_accept = charge_limited_torque(w_motor, acceptance_w, P, sw, aux_all)
        t_ask = sw.max(t_braking, -t_lim, 10.0)
        t_full = sw.max(
            t_ask,
            charge_limited_torque(w_motor, P["battery.max_charge_power_w"], P, sw, aux_all),
            10.0,
        )
        t_regen = sw.max(t_ask, t_accept, 10.0)
        # traction where the tractive force is positive (smoothed over about ±300 N)
        t_motor = sw.select(f_total, t_traction, t_regen, 300.0)
        if t_in is not None:
            self._floors = (t_traction, t_braking, sw.max(-t_lim, t_accept, 10.0))
            t_motor = t_in
        p_mech = t_motor * w_motor
        p_wheel_motor_side = sw.select(f_total, p_wheel, t_regen * G / eta * w_wheel, 300.0)
        braking = sw.select(f_total, 0.0, 1.0, 300.0)
        p_soc_limit = braking * (t_regen - t_full) * G / eta * w_wheel  # >= 0
        traction = f_total >= 0
        p_friction = p_wheel_motor_side - p_wheel  # >= 0: dissipated by friction brakes
        p_driveline = p_mech - p_wheel_motor_side  # >= 0 in both directions
        p_loss = self.motor_loss(t_motor, w_motor, p)
        p_elec = p_mech + p_loss
        p_aux = P["auxiliaries.power_w"]
        p_batt = p_elec + p_aux + hvac_w
        eff = ca.if_else(
            p_mech > 0,
            p_mech / ca.fmax(p_elec, 1e-9),
            ca.if_else(p_mech < 0, ca.fmax(p_elec, 0) / ca.fmin(p_mech, -1e-9), 0),
        )
        shortfall = ca.if_else(traction, ca.fmax(t_motor - t_lim, 0), 0)
        speed_excess = ca.fmax(w_motor - P["motor.max_speed_radps"], 0)
        power_short = ca.fmax(p_batt - P["battery.max_discharge_power_w"], 0)
        return (
            f_aero,
            f_roll,
            f_grade,
            f_inertia,
            f_total,
            t_wheel,
            w_wheel,
            p_wheel,
            w_motor,
            t_motor,
            t_lim,
            p_mech,
            p_loss,
            p_elec,
            eff,
            p_driveline,
            p_friction,
            p_aux + 0 * v,
            p_batt,
            f_aero * v,
            f_roll * v,
            f_grade * v,
            f_inertia * v,
            shortfall,
            speed_excess,
            power_short,
            acceptance_w + 0 * v,
            p_soc_limit,
        )

    @staticmethod
    def _battery(soc, pb, P: Params, ocv, sw: Switches, u_pol: Sym = 0.0, r_factor: Sym = 1.0):
        """R-int with ``u_pol``, the polarisation voltage (RC pairs), in series: the
        current from ``(Voc − u_pol) I = R I² + P``; the loss includes what the RC
        branches take (``I·u_pol``: dissipated there or stored). ``r_factor`` scales
        ``R`` (the pack temperature's factor)."""
        voc, res, cap_ah = pack(soc, P, ocv, r_factor)
        e = voc - u_pol
        disc = e**2 - 4 * res * pb
        # (smooth variant: the root stays differentiable where the power is infeasible)
        current = 2 * pb / (e + ca.sqrt(sw.max(disc, 0, 100.0)))
        v_term = e - current * res
        loss = current**2 * res + current * u_pol
        p_max = e**2 / (4 * res)
        eff = sw.select(
            current, 1 / P["battery.discharge_efficiency"], P["battery.charge_efficiency"], 5.0
        )
        soc_rate = -eff * current / (COULOMB_PER_AH * cap_ah)
        return current, voc, v_term, loss, p_max, u_pol + 0 * pb, soc_rate

    # ---------------------------------------------------------------- kernels
    def _stacked_step(self, outputs: tuple[str, ...] | None) -> ca.Function:
        """``(soc, u, p) -> (soc_next, y)``: :attr:`step` with one stacked input
        ``u = (v, a, grade, wind, dt)`` and one stacked output ``y`` (``outputs``)."""
        names = outputs or STEP_OUTPUTS
        idx = [STEP_OUTPUTS.index(n) + 1 for n in names]
        x, u, p = (
            ca.SX.sym("x", self.n_states),
            ca.SX.sym("u", self.n_inputs),
            ca.SX.sym("p", n_params()),
        )
        us = ca.vertsplit(u)
        out = self.step(x, *us[:5], p, *us[5:])
        return ca.Function("step_stacked", [x, u, p], [out[0], ca.vertcat(*[out[i] for i in idx])])

    def chunked(self, outputs: tuple[str, ...] | None = None) -> ca.Function:
        """:attr:`step` run over :data:`CHUNK` intervals in sequence, unrolled in one SX Function.

        ``map``/``mapaccum`` pay a per-call overhead of about a microsecond in the
        interpreter; unrolling ``CHUNK`` steps per call (once, at build time) amortises
        it. (For compiled kernels :meth:`looped` is used instead: a C loop.)

        Parameters
        ----------
        outputs : tuple of str, optional
            Names from :data:`STEP_OUTPUTS` to return (all by default).

        Returns
        -------
        casadi.Function
            ``(x0, U, p) -> (x_end, SOC, Y)`` (``x``: SOC, then the polarisation voltages
            of an RC battery) with ``U`` the ``5×CHUNK`` stacked
            inputs (speed, acceleration, grade, wind, dt per interval), ``SOC`` the SOC
            at the end of each interval and ``Y`` the ``len(outputs)×CHUNK`` outputs.
        """
        key = ("chunked", outputs)
        if key in self._chunked:
            return self._chunked[key]
        step = self._stacked_step(outputs)
        K = CHUNK
        U = ca.SX.sym("U", self.n_inputs, K)
        p = ca.SX.sym("p", n_params())
        x = x0 = ca.SX.sym("x0", self.n_states)
        socs, ys = [], []
        for k in range(K):  # unrolled once, at build time
            x, y = step(x, U[:, k], p)
            socs.append(x[0])
            ys.append(y)
        f = ca.Function(
            "step_chunk",
            [x0, U, p],
            [x, ca.horzcat(*socs), ca.horzcat(*ys)],
            ["x0", "U", "p"],
            ["x_end", "SOC", "Y"],
        )
        self._chunked[key] = f
        return f

    def looped(self, outputs: tuple[str, ...] | None = None, chunk: int = 256) -> ca.Function:
        """The same signature as :meth:`chunked` over ``chunk`` intervals, as a loop
        (``mapaccum`` of the one-interval step): small C code, for compilation."""
        key = ("looped", outputs, chunk)
        if key in self._chunked:
            return self._chunked[key]
        acc = self._stacked_step(outputs).mapaccum("steps", chunk)
        x0 = ca.MX.sym("x0", self.n_states)
        U, p = ca.MX.sym("U", self.n_inputs, chunk), ca.MX.sym("p", n_params())
        X, Y = acc(x0, U, ca.repmat(p, 1, chunk))
        f = ca.Function(
            "step_loop",
            [x0, U, p],
            [X[:, chunk - 1], X[0, :], Y],
            ["x0", "U", "p"],
            ["x_end", "SOC", "Y"],
        )
        self._chunked[key] = f
        return f


#: Outputs of the thermal model in :attr:`ModelFunctions.step` (NaN temperatures and COP,
#: zero heat, without one): heat flows are into the body named first [W].
THERMAL_OUTPUTS: tuple[str, ...] = (
    "ambient_temp_c",
    "cabin_temp_c",  # at the end of the interval (as the SOC)
    "pack_temp_c",
    "cabin_hvac_heat_w",  # + heating, − cooling
    "pack_hvac_heat_w",
    "hvac_power_w",  # electrical, drawn from the battery (in battery_power_w)
    "cabin_ambient_heat_w",
    "cabin_to_pack_heat_w",
    "pack_ambient_heat_w",
    "pack_loss_heat_w",  # the battery's own loss
    "hvac_heating_cop",
    "cabin_solar_heat_w",  # the sun's heat into the cabin
)

#: Outputs of :attr:`ModelFunctions.step` after ``soc_next``, in order.
STEP_OUTPUTS: tuple[str, ...] = POWER_FLOW_OUTPUTS + BATTERY_OUTPUTS + THERMAL_OUTPUTS


def model_functions(
    vehicle: Vehicle,
    smooth: bool = False,
    smoothing_scale: float = 1.0,
    hvac_control: bool = False,
    torque_control: bool = False,
) -> ModelFunctions:
    """The (cached) :class:`ModelFunctions` for a vehicle's structure.

    Vehicles that differ only in scalar parameters share one set of Functions.
    ``smooth=True`` gives the smoothed variant for optimisers (see :class:`Switches`);
    ``hvac_control=True`` (a thermal model) takes the cabin's HVAC heat as an input of
    ``step`` in place of the thermostat (the optimiser's decision; its re-simulation).
    """
    key = (vehicle.structure_key(), smooth, smoothing_scale, hvac_control, torque_control)
    cached = _CACHE.get(key)
    if cached is None:
        cached = _CACHE[key] = ModelFunctions(
            vehicle, smooth, smoothing_scale, hvac_control, torque_control
        )
    return cached


_CACHE: dict[tuple, ModelFunctions] = {}


def road_load(vehicle: Vehicle) -> dict[str, float]:
    """The vehicle's road-load coefficients and inertia mass (:attr:`ModelFunctions.road_load`).

    Returns
    -------
    dict
        ``f0_n`` [N], ``f1_n_per_mps`` [N/(m/s)], ``f2_n_s2_per_m2`` [N/(m/s)²],
        ``effective_mass_kg`` [kg] and ``weight_n`` (m·g, the grade force per unit
        sin θ) [N].
    """
    f = model_functions(vehicle).road_load
    vals = f(vehicle.parameter_vector())
    return {name: float(v) for name, v in zip(f.name_out(), vals, strict=True)}
