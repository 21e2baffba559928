"""The statement of an eco-driving problem: what is driven, not how it is transcribed.

A :class:`Trip` is a sequence of :class:`Phase` s (drive a distance, then dwell) with an
optional trip-time limit; :class:`Comfort` bounds acceleration and jerk. The cycle modes
(:mod:`evplan.ocp.cycles`) and routes (:mod:`evplan.ocp.road`) build trips; the NLPs
(:mod:`evplan.ocp.problem`, :mod:`evplan.ocp.replan`) transcribe them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from evplan.errors import InputError
from evplan.validate import MAX_TRIP_TIME_S, number


def check_trip_time(trip_time_s: object, name: str = "trip_time_s") -> float:
    """A trip-time limit as a float in (0, :data:`MAX_TRIP_TIME_S`], or a located error."""
    return number(trip_time_s, name, lo=0.0, lo_open=True, hi=MAX_TRIP_TIME_S, unit="s")


@dataclass(frozen=True, kw_only=True)
class Comfort:
    """Comfort bounds and the optional comfort weight.

    Parameters
    ----------
    max_acceleration_mps2 : float
        Upper bound on acceleration [m/s²].
    max_deceleration_mps2 : float
        Upper bound on deceleration (positive number) [m/s²].
    max_jerk_mps3 : float or None
        Bound on the change of acceleration between intervals [m/s³]; None: no bound.
    weight : float
        Weight on ``Σ a² h`` added to the objective (SOC drop in %-points), off (0) by
        default; reported when on [%-pt·s³/m²].
    cabin_band_k : float or None
        A thermal vehicle: the plan chooses the HVAC's cabin heat, and the cabin must stay
        within ``set_point ± cabin_band_k`` from ``cabin_warmup_s`` on [K]; None (default):
        the thermostat drives the HVAC.
    cabin_warmup_s : float
        Time from the start after which the cabin band holds [s].
    """

    max_acceleration_mps2: float = 2.0
    max_deceleration_mps2: float = 2.5
    max_jerk_mps3: float | None = 2.5
    weight: float = 0.0
    cabin_band_k: float | None = None
    cabin_warmup_s: float = 900.0

    def __post_init__(self) -> None:
        for name in ("max_acceleration_mps2", "max_deceleration_mps2"):
            number(getattr(self, name), name, lo=0.0, lo_open=True, hi=10.0, unit="m/s²")
        if self.max_jerk_mps3 is not None:
            number(self.max_jerk_mps3, "max_jerk_mps3", lo=0.0, lo_open=True, hi=100.0, unit="m/s³")
        number(self.weight, "weight", lo=0.0, hi=1e6, hi_open=True)
        if self.cabin_band_k is not None:
            number(self.cabin_band_k, "cabin_band_k", lo=0.0, lo_open=True, hi=15.0, unit="K")
        number(self.cabin_warmup_s, "cabin_warmup_s", lo=0.0, hi=86400.0, unit="s")


@dataclass(frozen=True)
class Phase:
    """Drive ``distance_m`` in ``n_intervals`` steps, then dwell.

    A phase starts where the previous one ended (at rest for the first) and ends at rest,
    or, with ``end_at_rest=False``, at speed (a traffic light passed on green: the next
    phase continues from the speed reached; no dwell). ``duration_s`` fixed
    (same-schedule) or None (free). ``speed_limit_mps`` and ``grade`` are callables of
    position within the whole trip [m] (``np``/``ca`` generic), or constants.
    ``start_m`` is the phase's start position along the trip.
    """

    distance_m: float
    n_intervals: int
    duration_s: float | None
    dwell_s: float
    start_m: float = 0.0
    speed_limit_mps: float | Callable = 40.0
    grade: float | Callable = 0.0
    dwell_intervals: int = 1
    end_at_rest: bool = True
    #: the road's elevation [m] as a callable of position whose slope is ``grade``
    #: (optional): an interval's grade is then its rise over its run
    elevation_m: Callable | None = None


@dataclass
class Trip:
    """A sequence of phases and the overall time limit."""

    phases: list[Phase]
    name: str
    trip_time_limit_s: float | None = None
    initial_dwell_s: float = 0.0
    initial_dwell_intervals: int = 1
    position_dependent: bool = False
    #: end minus start elevation along the trip [m] (negative: net descent)
    net_elevation_change_m: float = 0.0
    #: steepest |grade| of the trip (rise over run) [-]
    max_abs_grade: float = 0.0
    #: names of the crossings (traffic lights), one per phase that ends at speed, in
    #: order; their passing times get a row each (see :meth:`TripNLP.solve`)
    crossings: tuple[str, ...] = ()
    #: the speed limit the user asked for, a number or a function of position [m/s] (the
    #: posted limit of a route; the NLP's smooth limit never exceeds it); None: no check
    posted_limit_mps: float | Callable | None = None
    #: the speed [m/s] and acceleration [m/s²] at the start (a trip re-planned under way:
    #: the first phase starts at speed, and the jerk bound holds from its first interval)
    initial_speed_mps: float = 0.0
    initial_acceleration_mps2: float = 0.0
    #: the model state at the start by name (``soc``, polarisation voltages [V], a thermal
    #: model's ``cabin_temp_c``, ``pack_temp_c`` [°C]); the names left out, and None: the
    #: vehicle's start state (:func:`evplan.ocp.problem.start_state`)
    initial_state: dict[str, float] | None = None

    def __post_init__(self) -> None:
        number(self.initial_speed_mps, "initial_speed_mps", lo=0.0, hi=100.0, unit="m/s")
        number(
            self.initial_acceleration_mps2,
            "initial_acceleration_mps2",
            lo=-10.0,
            hi=10.0,
            unit="m/s²",
        )
        if self.initial_speed_mps > 0 and self.initial_dwell_s > 0:
            raise InputError(
                "a trip that starts at speed cannot start with a dwell", source="initial_dwell_s"
            )
        if self.initial_speed_mps == 0 and self.initial_acceleration_mps2 < 0:
            raise InputError(
                "a trip that starts at rest cannot start braking",
                source="initial_acceleration_mps2",
            )

    def stops(self) -> list[tuple[float, float]]:
        """``(position_m, dwell_s)`` of every phase end at rest before the trip's end."""
        return [
            (ph.start_m + ph.distance_m, ph.dwell_s) for ph in self.phases[:-1] if ph.end_at_rest
        ]

    def crossing_positions(self) -> list[float]:
        """Where the crossings are (the ends of the phases that end at speed) [m]."""
        return [ph.start_m + ph.distance_m for ph in self.phases if not ph.end_at_rest]

    @property
    def distance_m(self) -> float:
        return float(sum(p.distance_m for p in self.phases))

    @property
    def dwell_total_s(self) -> float:
        return float(self.initial_dwell_s + sum(p.dwell_s for p in self.phases))


__all__ = ["Comfort", "Phase", "Trip"]
