"""Physical lower bounds on the SOC drop of a trip (``ocp_anchors.md`` §6).

With distance ``D`` and driving time ``T`` on a flat road, rolling work is ``c_r m g D``
whatever the profile, and Hölder's inequality gives ``∫v³dt ≥ D³/T²``, so the wheel
energy is at least ``c_r m g D + ½ ρ C_d A D³/T²`` (constant speed, instantaneous
acceleration, ideal regeneration). Grade adds ``m g Δh``; the auxiliaries draw
``P_aux · T_trip`` whatever the profile. Every other loss only adds to this. The energy
is converted to SOC at the starting open-circuit voltage (the highest of the trip).

* **no-stop bound**: the whole trip as one constant-speed drive over the full trip time;
* **same-stops bound**: per stop-to-stop phase, constant speed over its driving time;
  with free timing the best split of the driving time gives all phases the same speed,
  which is the formula with the total distance and the total driving time.
"""

from __future__ import annotations

from evplan.model.equations import BATTERY_OUTPUTS, model_functions
from evplan.model.params import Vehicle
from evplan.units import J_PER_WH


def _ocv0(vehicle: Vehicle) -> float:
    """Pack open-circuit voltage at the initial SOC, from the model's battery Function."""
    out = model_functions(vehicle).battery(
        vehicle.battery.initial_soc, 0.0, vehicle.parameter_vector()
    )
    return float(out[BATTERY_OUTPUTS.index("ocv_v")])


def lower_bounds(vehicle: Vehicle, trip, trip_time_s: float) -> dict:
    """No-stop and same-stops lower bounds on the SOC drop, and their energies.

    Parameters
    ----------
    vehicle : Vehicle
    trip : evplan.ocp.problem.Trip
    trip_time_s : float
        Trip time including dwell [s].

    Returns
    -------
    dict
        ``no_stop_soc_drop``, ``same_stops_soc_drop`` and the energies ``*_wh`` [Wh].
    """
    b, body, env = vehicle.battery, vehicle.body, vehicle.environment
    m, g = body.mass_kg, env.gravity_mps2
    k_aero = 0.5 * env.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2
    d_total = trip.distance_m
    rise = float(trip.meta.get("elevation_gain_m", 0.0))
    aux = vehicle.auxiliaries.power_w * trip_time_s

    def wheel(d, t):
        return body.rolling_resistance_coefficient * m * g * d + k_aero * d**3 / t**2

    no_stop = wheel(d_total, trip_time_s) + m * g * rise + aux
    drive_time = trip_time_s - trip.dwell_total_s
    fixed = [ph.duration_s for ph in trip.phases]
    if all(t is not None for t in fixed):
        same = sum(wheel(ph.distance_m, ph.duration_s) for ph in trip.phases)
    else:
        same = wheel(d_total, drive_time)
    same += m * g * rise + aux
    scale = 1.0 / (3600.0 * b.capacity_ah * _ocv0(vehicle))  # J -> SOC (Ah·V = 3600 J)
    return {
        "no_stop_wh": no_stop / J_PER_WH,
        "same_stops_wh": same / J_PER_WH,
        "no_stop_soc_drop": no_stop * scale,
        "same_stops_soc_drop": same * scale,
    }
