"""The OCP's stage: one interval of a trip, with *named* inputs and outputs.

Every interval ``k`` of every eco-driving NLP (the full trip, the receding horizon) is one
call of the ``stage`` Function ``y_k = stage(z_k, p)``. Its inputs ``z_k`` are named by a
:class:`StageLayout`:

* ``v_prev, v, v_next``: the speeds at samples ``k − 1``, ``k``, ``k + 1`` [m/s];
* ``h_prev, h``: the lengths of intervals ``k − 1`` and ``k`` [s];
* ``soc, soc_next`` and, per further state of the model (the polarisation voltages of an
  RC battery), ``<state>, <state>_next``: the model state at samples ``k`` and ``k + 1``;
* ``q, q_next``: the position along the trip [m] on position-dependent trips (routes,
  graded cycles), else the grade [-];
* ``wind_mps``: the head wind on the interval [m/s] (a constant; read only on a
  :class:`Road` with ``wind``: the hindsight optimum of a closed loop with gusts).

Its outputs are :data:`STAGE_OUTPUTS`; every constraint and the objective of the NLPs is
linear in them (:mod:`evplan.ocp.transcription`). The physics is the catalogue's ``step``
(smoothed), nowhere else: a new model state adds a pair of inputs and a residual output
here and nothing else.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from evplan.cycles.cycle import tan_of_sin
from evplan.model.equations import (
    POWER_FLOW_OUTPUTS,
    Params,
    hvac_caps,
    model_functions,
    state_names,
)
from evplan.model.params import Vehicle
from evplan.units import kw_to_w

_OUT = {n: i for i, n in enumerate(POWER_FLOW_OUTPUTS)}

#: The inputs every stage has, in order (the model states follow as pairs).
BASE_INPUTS = (
    "v_prev",
    "v",
    "v_next",
    "h_prev",
    "h",
    "soc",
    "soc_next",
    "q",
    "q_next",
    "wind_mps",
)


@dataclass(frozen=True)
class StageLayout:
    """The named inputs of the stage (see the module docstring).

    Parameters
    ----------
    states : tuple of str
        The model's states after the SOC (e.g. ``("polarization_1_v",)``), each an input
        pair ``(name, name_next)`` and a residual output ``<name>_residual``.
    """

    states: tuple[str, ...] = ()
    #: per-interval decisions besides the speeds (``hvac_cabin_heat_kw``: the HVAC's heat
    #: into the cabin [kW], when the plan chooses it)
    controls: tuple[str, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """Every input, in the order of ``z``."""
        pairs = tuple(n for s in self.states for n in (s, f"{s}_next"))
        return BASE_INPUTS + pairs + self.controls

    @property
    def size(self) -> int:
        return len(self.names)

    def __getitem__(self, name: str) -> int:
        """The position of input ``name`` in ``z``."""
        return self.names.index(name)

    @property
    def state_names(self) -> tuple[str, ...]:
        """The model state at a sample: the SOC, then :attr:`states`."""
        return ("soc", *self.states)

    @property
    def outputs(self) -> tuple[str, ...]:
        """The stage outputs: :data:`STAGE_OUTPUTS`, then one residual per further state,
        then the HVAC's margins to its heating and cooling limits when the plan chooses
        the heat (``(Q − Q_heat,max)/Q_max`` and ``(−Q − Q_cool,max)/Q_max``, ≤ 0)."""
        hvac = (
            ("hvac_heat_margin", "hvac_cool_margin", "hvac_change")
            if "hvac_cabin_heat_kw" in self.controls
            else ()
        )
        torque = TORQUE_FLOORS if "motor_torque" in self.controls else ()
        return STAGE_OUTPUTS + tuple(residual_output(s) for s in self.states) + hvac + torque

    def output(self, name: str) -> int:
        """The position of output ``name`` in ``y``."""
        return self.outputs.index(name)


def layout_of(
    vehicle: Vehicle, hvac_control: bool = False, torque_control: bool = False
) -> StageLayout:
    """The stage layout of a vehicle: its model states after the SOC (one polarisation
    voltage per RC pair [V]; a thermal model's cabin and pack temperatures [°C]); with
    ``hvac_control`` the cabin's HVAC heat as a control; with ``torque_control`` the
    motor torque (per peak torque), bounded below by :data:`TORQUE_FLOORS`."""
    controls = ("hvac_cabin_heat_kw", "hvac_cabin_heat_kw_prev") if hvac_control else ()
    controls += ("motor_torque",) if torque_control else ()
    return StageLayout(state_names(vehicle)[1:], controls)


#: With the motor torque as a control: ``(line − T_m)/T_peak <= 0`` for each of the lines
#: whose largest is the exact model's torque: traction, the braking share, and the larger
#: (smoothed) of the torque curve and the battery's acceptance (see
#: ``ModelFunctions._power_flow``).
TORQUE_FLOORS = ("torque_floor_traction", "torque_floor_braking", "torque_floor_limits")


#: The outputs every stage has, in order (see :attr:`StageLayout.outputs`).
STAGE_OUTPUTS: tuple[str, ...] = (
    "soc_residual",  # 100 (soc_{k+1} - step(soc_k, ...)) [%-pt]
    "acceleration",  # (v_{k+1} - v_k)/h_k [m/s²]
    "torque_margin",  # (T_m - T_lim(ω))/T_peak: the model's torque curve, <= 0 [-]
    "motor_speed",  # ω_m/ω_max, <= 1 [-]
    "battery_power",  # P_b/P_discharge_max [-]
    "distance",  # v̄ h [m]
    "comfort",  # a² h [m²/s³]
    "jerk",  # (a_k - a_{k-1})/h_k [m/s³]
    "limit_excess",  # v_{k+1} - limit(s_{k+1}) (positional trips) [m/s]
)  # then <state>_residual per further state: <state>_{k+1} - step(...) [its unit]


def residual_output(state: str) -> str:
    """The stage output that is the recurrence residual of a model state."""
    return f"{state}_residual"


#: Below this run [m] an interval's grade is zero (a dwell does not move; the rise over
#: a shorter run loses digits).
MIN_RUN_M = 0.01


def _const_or_call(f, s):
    return f(s) if callable(f) else f + 0 * s


@dataclass(frozen=True)
class Road:
    """What the stage knows of the road: the grade and speed limit as functions of the
    position [m] (``positional``), or the grade given per sample (``q`` is the grade)."""

    positional: bool
    grade: float | Callable = 0.0
    speed_limit_mps: float | Callable = 40.0
    #: the stage's ``wind_mps`` input is the head wind (else the wind is zero)
    wind: bool = False
    #: the elevation [m] as a callable of position whose slope is ``grade`` (optional):
    #: an interval's grade is its rise over its run (else the mean of its end grades)
    elevation: Callable | None = None


def stage_function(
    vehicle: Vehicle,
    road: Road,
    smoothing_scale: float = 1.0,
    hvac_control: bool = False,
    torque_control: bool = False,
) -> tuple[ca.Function, StageLayout]:
    """The stage Function ``(z, p) -> y`` of a vehicle on a road, and its layout
    (``hvac_control``: the cabin's HVAC heat is an input; ``torque_control``: the motor
    torque is; see :func:`layout_of`)."""
    fns = model_functions(
        vehicle,
        smooth=True,
        smoothing_scale=smoothing_scale,
        hvac_control=hvac_control,
        torque_control=torque_control,
    )
    layout = layout_of(vehicle, hvac_control, torque_control)
    z = ca.SX.sym("z", layout.size)
    p = ca.SX.sym("p", vehicle.parameter_vector().size)
    P = Params(p)
    at = {name: z[layout[name]] for name in layout.names}
    vp, vn, hn = at["v"], at["v_next"], at["h"]
    vbar, acc = 0.5 * (vp + vn), (vn - vp) / hn
    acc_prev = (vp - at["v_prev"]) / at["h_prev"]
    if road.positional and road.elevation is not None:  # q is the position along the trip
        # the rise over the run: the climb of an interval of any length (the mean of its
        # end grades misses the breaks between them, and moving a sample across a break
        # changes the climb: long_highway's 1.25-km intervals had local optima from it);
        # at rest (a dwell, no run) zero, as DriveCycle.interval_grade has it
        run = at["q_next"] - at["q"]
        moving = ca.fabs(run) > MIN_RUN_M
        rise = road.elevation(at["q_next"]) - road.elevation(at["q"])
        sin = rise / ca.if_else(moving, run, 1.0)  # along the road: sin θ
        grade = ca.if_else(moving, tan_of_sin(sin), 0.0)
        excess = vn - _const_or_call(road.speed_limit_mps, at["q_next"])
    elif road.positional:
        gp, gn = _const_or_call(road.grade, at["q"]), _const_or_call(road.grade, at["q_next"])
        grade = 0.5 * (gp + gn)
        excess = vn - _const_or_call(road.speed_limit_mps, at["q_next"])
    else:  # q is the grade itself
        grade, excess = 0.5 * (at["q"] + at["q_next"]), 0.0 * vn
    # the simulator's step: power flow with the SOC-dependent charge acceptance (a full
    # battery takes no regeneration) and the coulomb-counting SOC update
    x = ca.vertcat(*[at[s] for s in layout.state_names])
    # the decision in kW (scaled like the speeds); its previous interval's value only
    # enters the smoothing term
    controls = [kw_to_w(at["hvac_cabin_heat_kw"])] if hvac_control else []
    if torque_control:
        controls.append(at["motor_torque"] * P["motor.peak_torque_nm"])
    # the head wind only where the NLP knows it: a literal zero otherwise, so that the
    # expression graph (and so IPOPT's path, which round-off can move) stays as it was
    wind = at["wind_mps"] if road.wind else 0
    st = fns.step(x, vbar, acc, grade, wind, hn, p, *controls)
    out = st[1:].__getitem__
    floors = st[-1] if torque_control else None
    residual = {s: at[f"{s}_next"] - st[0][i] for i, s in enumerate(layout.state_names)}
    y = {
        "soc_residual": 100 * residual["soc"],
        "acceleration": acc,
        "torque_margin": (out(_OUT["motor_torque_nm"]) - out(_OUT["motor_torque_limit_nm"]))
        / P["motor.peak_torque_nm"],
        "motor_speed": out(_OUT["motor_speed_radps"]) / P["motor.max_speed_radps"],
        "battery_power": out(_OUT["battery_power_w"]) / P["battery.max_discharge_power_w"],
        "distance": vbar * hn,
        "comfort": acc**2 * hn,
        "jerk": (acc - acc_prev) / hn,
        "limit_excess": excess,
    }
    for s in layout.states:
        y[residual_output(s)] = residual[s]
    if hvac_control:  # the HVAC's limits at the cabin's start-of-interval temperature
        q = kw_to_w(at["hvac_cabin_heat_kw"])
        pump = vehicle.hvac.heat_source == "heat_pump"
        supply = vehicle.hvac.cop_lift == "supply"
        _, _, q_heat, q_cool = hvac_caps(at["cabin_temp_c"], P, pump, fns.sw, supply)
        q_max = P["hvac.max_thermal_power_w"]
        y["hvac_heat_margin"] = (q - q_heat) / q_max
        y["hvac_cool_margin"] = (-q - q_cool) / q_max
        y["hvac_change"] = (at["hvac_cabin_heat_kw"] - at["hvac_cabin_heat_kw_prev"]) ** 2
    if torque_control:
        for j, name in enumerate(TORQUE_FLOORS):
            y[name] = floors[j] / P["motor.peak_torque_nm"] - at["motor_torque"]
    f = ca.Function(
        "stage", [z, p], [ca.vertcat(*[y[n] for n in layout.outputs])], ["z", "p"], ["y"]
    )
    return f, layout
