"""Physical lower bounds on the SOC drop of a trip (see ``docs/ocp_formulation.md``).

With distance ``D`` and driving time ``T`` on a flat road, rolling work is ``c_r m g D``
whatever the profile, and Hölder's inequality gives ``∫v³dt ≥ D³/T²``, so the wheel
energy is at least ``c_r m g D + ½ ρ C_d A D³/T²`` (constant speed, instantaneous
acceleration, ideal regeneration). Grade adds ``m g Δh`` (``Δh`` the trip's net
elevation change, negative downhill; rolling is taken on the steepest grade, where
``cos θ`` is smallest); the auxiliaries draw
``P_aux · T_trip`` whatever the profile. Every other loss only adds to this. The energy
is converted to SOC at the starting open-circuit voltage (the highest of the trip).

* **no-stop bound**: the whole trip as one constant-speed drive over the full trip time;
* **same-stops bound**: per stop-to-stop phase, constant speed over its driving time;
  with free timing the best split of the driving time gives all phases the same speed,
  which is the formula with the total distance and the total driving time;
* **fixed-schedule bound** (only when every phase has a fixed duration, as in the
  same-schedule mode): each phase at constant speed over its own duration. It is at
  least the same-stops bound of the same trip time (the same stops, less freedom).

Each bound has one name and one value for a given trip and trip time, whichever mode
the optimum was found in.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from evplan.model.equations import BATTERY_OUTPUTS, model_functions, road_load
from evplan.model.params import Vehicle
from evplan.units import COULOMB_PER_AH, J_PER_WH

if TYPE_CHECKING:
    from evplan.ocp.trip import Trip


def _ocv(vehicle: Vehicle, soc: float) -> float:
    """Pack open-circuit voltage at ``soc``, from the model's battery Function [V]."""
    out = model_functions(vehicle).battery(soc, 0.0, vehicle.parameter_vector())
    return float(out[BATTERY_OUTPUTS.index("ocv_v")])


def lower_bounds(vehicle: Vehicle, trip: Trip, trip_time_s: float) -> dict:
    """No-stop, same-stops and (for fixed phase durations) fixed-schedule lower bounds on
    the SOC drop, and their energies.

    Parameters
    ----------
    vehicle : Vehicle
    trip : evplan.ocp.problem.Trip
        Its ``net_elevation_change_m`` and ``max_abs_grade`` enter the bound.
    trip_time_s : float
        Trip time including dwell [s].

    Returns
    -------
    dict
        ``no_stop_soc_drop``, ``same_stops_soc_drop``, ``fixed_schedule_soc_drop`` (None
        unless every phase has a fixed duration) and the energies ``*_wh`` [Wh].
    """
    rl = road_load(vehicle)
    # rolling force C_rr m g cos θ: at least its value on the steepest grade of the trip
    f_roll = rl["f0_n"] / (1.0 + trip.max_abs_grade**2) ** 0.5
    k_aero = rl["f2_n_s2_per_m2"]
    d_total = trip.distance_m
    rise_j = rl["weight_n"] * trip.net_elevation_change_m
    aux = vehicle.auxiliaries.power_w * trip_time_s

    def wheel(d, t):
        return f_roll * d + k_aero * d**3 / t**2

    no_stop = wheel(d_total, trip_time_s) + rise_j + aux
    drive_time = trip_time_s - trip.dwell_total_s
    same = wheel(d_total, drive_time) + rise_j + aux
    fixed = None
    if all(ph.duration_s is not None for ph in trip.phases):
        fixed = sum(wheel(ph.distance_m, ph.duration_s) for ph in trip.phases) + rise_j + aux
    b = vehicle.battery
    # J -> SOC (Ah·V = 3600 J): a drain at the highest OCV of the trip (the start: the SOC
    # only falls), a net gain at the lowest OCV the battery may reach (charging at a
    # terminal voltage above Voc with efficiency <= 1 gains less than that)
    v_drain, v_gain = _ocv(vehicle, b.initial_soc), _ocv(vehicle, b.min_soc)

    def soc(e_j):
        return e_j / (COULOMB_PER_AH * b.capacity_ah * (v_drain if e_j >= 0 else v_gain))

    return {
        "no_stop_wh": no_stop / J_PER_WH,
        "same_stops_wh": same / J_PER_WH,
        "fixed_schedule_wh": None if fixed is None else fixed / J_PER_WH,
        "no_stop_soc_drop": soc(no_stop),
        "same_stops_soc_drop": soc(same),
        "fixed_schedule_soc_drop": None if fixed is None else soc(fixed),
        # the HVAC's energy is not in the bounds: still bounds, but loose in the cold
        "hvac_excluded": vehicle.thermal,
    }


def least_soc_drop(vehicle: Vehicle, trip: Trip, longest_s: float = math.inf) -> float:
    """The least SOC drop any drive of ``trip`` can have within ``longest_s`` [s] [-].

    The no-stop bound of :func:`lower_bounds` at its best trip time: aerodynamic work
    ``k D³/T²`` falls with the time ``T``, the auxiliaries' ``P_aux T`` grows, so the
    least is at ``T* = (2 k D³ / P_aux)^(1/3)`` (or at ``longest_s`` when that is sooner).
    A drive needing more than the battery holds above ``min_soc`` cannot exist.
    """
    t = min(max(best_pace_s(vehicle, trip), 1e-3), longest_s, 1e9)
    return lower_bounds(vehicle, trip, t)["no_stop_soc_drop"]


def best_pace_s(vehicle: Vehicle, trip: Trip) -> float:
    """The driving time of the no-stop bound's least SOC drop,
    ``T* = (2 k D³ / P_aux)^(1/3)`` [s] (infinite without auxiliaries; dwell excluded)."""
    rl = road_load(vehicle)
    k, d = rl["f2_n_s2_per_m2"], trip.distance_m
    p_aux = vehicle.auxiliaries.power_w
    return (2 * k * d**3 / p_aux) ** (1 / 3) if p_aux > 0 else math.inf


def phase_fastest_s(trip: Trip, comfort) -> list[float]:
    """A lower bound on each phase's driving time [s] (dwells excluded): at the comfort
    bounds' acceleration and deceleration up to its highest speed limit, no motor or
    battery limit (see :func:`fastest_kinematic_s`)."""
    a, b = comfort.max_acceleration_mps2, comfort.max_deceleration_mps2
    out, v_in = [], trip.initial_speed_mps
    for ph in trip.phases:
        s = np.linspace(ph.start_m, ph.start_m + ph.distance_m, 200)
        f = ph.speed_limit_mps
        v_top = float(np.max(np.asarray(f(s) if callable(f) else f + 0 * s, dtype=float)))
        v_top = max(v_top, v_in, 1e-6)
        d = ph.distance_m
        # accelerate from v_in to v_top, cruise, brake to rest (or not, at a crossing)
        d_up = (v_top**2 - v_in**2) / (2 * a)
        d_down = v_top**2 / (2 * b) if ph.end_at_rest else 0.0
        if d_up + d_down <= d:
            t = (v_top - v_in) / a + v_top / b * ph.end_at_rest + (d - d_up - d_down) / v_top
            v_in = 0.0 if ph.end_at_rest else v_top
        elif ph.end_at_rest:  # no cruise: the peak speed where the two parabolas meet
            v_pk = np.sqrt((2 * d + v_in**2 / a) / (1 / a + 1 / b))
            t = (v_pk - v_in) / a + v_pk / b
            v_in = 0.0
        else:
            v_pk = np.sqrt(v_in**2 + 2 * a * d)
            t = (v_pk - v_in) / a
            v_in = v_pk
        out.append(float(t))
    return out


def fastest_kinematic_s(trip: Trip, comfort) -> float:
    """A lower bound on the trip time [s]: every phase driven at the comfort bounds'
    acceleration and deceleration up to its highest speed limit, dwell included (no
    motor or battery limit: the real fastest trip is longer). A limit below this is
    infeasible without a solve."""
    return float(trip.dwell_total_s + sum(phase_fastest_s(trip, comfort)))
