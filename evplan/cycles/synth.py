"""Deterministic synthesis of drive cycles that match target statistics.

The paper's third cycle (NREL DriveCAT "Class 3") is not available offline, so evplan
ships a *surrogate* built here. The recipe:

1. micro-trip distances are drawn from a log-normal distribution and scaled to the
   target distance;
2. each micro-trip gets an acceleration and a deceleration rate drawn around the target
   mean (clipped to the stated maximum) and a cruise speed that grows with its distance;
   one scale factor on all cruise speeds is found by bisection so that the moving time
   equals ``duration × (1 - idle_fraction)``;
3. each micro-trip is a trapezoid (accelerate, cruise with a gentle speed ripple,
   decelerate) whose cruise speed is solved exactly for its whole-second duration;
4. the trace is made jerk-limited by averaging the speed over a short window
   (``smoothing_s``), which keeps the distance, and sampled at 1 Hz;
5. idle time is split among the stops with a seeded Dirichlet draw, whole seconds;
6. speeds are finally scaled so the trapezoidal distance equals the target exactly.

Same targets and seed give the same trace, bit for bit, on every machine.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from evplan.cycles.cycle import DriveCycle
from evplan.errors import InputError
from evplan.units import kmh_to_mps, mps_to_kmh


@dataclass(frozen=True, kw_only=True)
class SynthesisTargets:
    """Target statistics for :func:`synthesize` (SI units in the names)."""

    name: str = "synthetic"
    duration_s: int = 3600  # one hour [s]
    distance_m: float = 11_000.0
    idle_fraction: float = 0.40
    stops: int = 30
    max_speed_mps: float = kmh_to_mps(70.0)
    mean_acceleration_mps2: float = 1.0
    max_acceleration_mps2: float = 1.6
    mean_deceleration_mps2: float = 1.1
    max_deceleration_mps2: float = 1.8
    smoothing_s: float = 2.0
    seed: int = 3
    #: put the longest (fastest, most demanding) micro-trips first
    demanding_first: int = 0

    def validate(self) -> None:
        """Raise :class:`InputError` for inconsistent targets."""
        checks = [
            (self.duration_s > 0, "duration_s must be positive"),
            (self.distance_m > 0, "distance_m must be positive"),
            (0 <= self.idle_fraction < 0.9, "idle_fraction must be in [0, 0.9)"),
            (self.stops >= 1, "stops must be ≥ 1"),
            (self.max_speed_mps > 0, "max_speed_mps must be positive"),
            (
                0 < self.mean_acceleration_mps2 <= self.max_acceleration_mps2,
                "need 0 < mean_acceleration_mps2 ≤ max_acceleration_mps2",
            ),
            (
                0 < self.mean_deceleration_mps2 <= self.max_deceleration_mps2,
                "need 0 < mean_deceleration_mps2 ≤ max_deceleration_mps2",
            ),
        ]
        for ok, msg in checks:
            if not ok:
                raise InputError(msg, source="SynthesisTargets")
        moving = self.duration_s * (1 - self.idle_fraction)
        if self.distance_m / moving > 0.9 * self.max_speed_mps:
            raise InputError(
                f"infeasible targets: covering {self.distance_m:.0f} m in {moving:.0f} s of "
                f"moving time needs a mean moving speed of {self.distance_m / moving:.1f} m/s, "
                f"too close to max_speed_mps = {self.max_speed_mps:.1f}",
                source="SynthesisTargets",
            )


#: Targets for the NREL DriveCAT "Class 3" surrogate, from the paper's description
#: (class-3 EV test cycle, rapid accelerations, long stops, about 11 km at about 11 km/h).
#: Idle fraction, stop count, accelerations and top speed are our assumptions for an
#: urban delivery-type route; they are not published figures.
NREL_CLASS3_TARGETS = SynthesisTargets(
    name="nrel_class3_surrogate",
    duration_s=3600,
    distance_m=11_000.0,
    idle_fraction=0.40,
    stops=30,
    max_speed_mps=kmh_to_mps(72.0),
    mean_acceleration_mps2=1.0,
    max_acceleration_mps2=1.6,
    mean_deceleration_mps2=1.1,
    max_deceleration_mps2=1.8,
    smoothing_s=2.0,
    seed=3,
    # the paper: the cycle "requires more power at the beginning", with a "drastic drop" in
    # SOC early on: the three longest (fastest) micro-trips come first
    demanding_first=3,
)

_FINE = 20  # sub-steps per second for the construction grid


def _trip_profile(d, tau, a, b, ripple_phase, rng_ripple):
    """Speed on a fine grid (``tau*_FINE + 1`` points) of one trapezoidal micro-trip."""
    k = 1 / (2 * a) + 1 / (2 * b)
    disc = tau**2 - 4 * k * d
    vc = (tau - np.sqrt(max(disc, 0.0))) / (2 * k)
    t = np.linspace(0.0, tau, round(tau * _FINE) + 1)
    t_acc, t_dec = vc / a, vc / b
    v = np.minimum.reduce([a * t, np.full_like(t, vc), b * (tau - t)])
    cruise = (t > t_acc) & (t < tau - t_dec)
    if cruise.any() and tau - t_acc - t_dec > 8:
        span = tau - t_acc - t_dec
        x = (t[cruise] - t_acc) / span
        v[cruise] *= 1 + rng_ripple * np.sin(np.pi * x) * np.sin(2 * np.pi * x * 2 + ripple_phase)
    return np.maximum(v, 0.0)


def synthesize(targets: SynthesisTargets = NREL_CLASS3_TARGETS) -> DriveCycle:
    """Build a drivable 1-Hz speed trace that matches ``targets``.

    Parameters
    ----------
    targets : SynthesisTargets
        Duration, distance, idle fraction, number of stops, top speed, acceleration
        distribution, smoothing window and seed.

    Returns
    -------
    DriveCycle
        Flagged ``surrogate=True``; ``provenance`` records the targets and seed.

    Notes
    -----
    Duration, number of stops and distance are met exactly; idle fraction within
    about a second per stop (rounding to whole seconds and the smoothing window);
    maximum speed and accelerations stay below their targets.
    """
    targets.validate()
    rng = np.random.default_rng(targets.seed)
    n = targets.stops
    d = rng.lognormal(mean=0.0, sigma=0.9, size=n)
    d *= targets.distance_m / d.sum()
    if targets.demanding_first:
        first = np.argsort(-d)[: targets.demanding_first]
        d = np.concatenate([d[first], np.delete(d, first)])
    acc = np.clip(
        rng.normal(targets.mean_acceleration_mps2, 0.2, n),
        0.5,
        targets.max_acceleration_mps2 * 0.97,
    )
    dec = np.clip(
        rng.normal(targets.mean_deceleration_mps2, 0.2, n),
        0.5,
        targets.max_deceleration_mps2 * 0.97,
    )
    ripple = rng.uniform(0.0, 0.05, n)
    phase = rng.uniform(0, 2 * np.pi, n)
    k = 1 / (2 * acc) + 1 / (2 * dec)
    v_apex = np.sqrt(d / k)  # cruise speed at which the trip is a triangle
    vmax = targets.max_speed_mps * 0.93  # headroom for ripple and rescaling
    shape = (d / d.mean()) ** 0.45

    longest = int(np.argmax(d))

    def moving_time(c):
        vc = np.minimum.reduce([c * shape, 0.9 * v_apex, np.full(n, vmax)])
        vc[longest] = min(vmax, 0.9 * v_apex[longest])  # the longest trip sets the top speed
        return d / vc + k * vc, vc

    t_move_target = targets.duration_s * (1 - targets.idle_fraction) - n * targets.smoothing_s
    lo, hi = 1e-3, 100.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if moving_time(mid)[0].sum() > t_move_target:
            lo = mid
        else:
            hi = mid
    tau_real, _ = moving_time(hi)
    tau = np.maximum(np.round(tau_real), np.ceil(2 * np.sqrt(k * d)) + 1).astype(int)

    idle_total = targets.duration_s - int(tau.sum()) - 1
    min_dwell = int(np.ceil(targets.smoothing_s)) + 2
    if idle_total < (n + 1) * min_dwell:
        raise InputError(
            "infeasible targets: not enough idle time for the stops", source="SynthesisTargets"
        )
    w = rng.dirichlet(np.full(n + 1, 1.5))
    dwell = min_dwell + np.floor(w * (idle_total - (n + 1) * min_dwell)).astype(int)
    dwell[np.argmax(dwell)] += idle_total - dwell.sum()

    pieces = [np.zeros(dwell[0] * _FINE)]
    for i in range(n):
        pieces.append(_trip_profile(d[i], tau[i], acc[i], dec[i], phase[i], ripple[i])[:-1])
        pieces.append(np.zeros(dwell[i + 1] * _FINE))
    fine = np.concatenate([*pieces, np.zeros(_FINE + 1)])
    width = max(1, round(targets.smoothing_s * _FINE))
    kernel = np.ones(width) / width
    fine = np.convolve(fine, kernel, mode="same")
    v = fine[::_FINE][: targets.duration_s + 1]
    v[v < 1e-6] = 0.0
    v[0] = v[-1] = 0.0
    t = np.arange(v.size, dtype=float)
    dist = np.sum(0.5 * (v[1:] + v[:-1]))
    v *= targets.distance_m / dist
    prov = (
        f"SYNTHETIC surrogate built by evplan.cycles.synthesize with targets {asdict(targets)}; "
        "not measured or published data"
    )
    return DriveCycle(name=targets.name, time_s=t, speed_mps=v, provenance=prov, surrogate=True)


def main() -> None:  # pragma: no cover - maintenance entry point
    """Write the packaged surrogate CSV (``python -m evplan.cycles.synth``)."""
    from importlib import resources

    cycle = synthesize(NREL_CLASS3_TARGETS)
    out = resources.files("evplan.cycles") / "data" / "nrel_class3_surrogate.csv"
    lines = ["time_s,speed_kmh"] + [
        f"{int(t)},{mps_to_kmh(v):.4f}" for t, v in zip(cycle.time_s, cycle.speed_mps, strict=True)
    ]
    with open(str(out), "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")
    print(out, cycle.stats())


if __name__ == "__main__":  # pragma: no cover
    main()
