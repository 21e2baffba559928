"""Dynamic programming over a speed grid: a global check of the NLP on single micro-trips.

Distance domain: the micro-trip of length ``D`` is cut into ``M`` equal steps ``Δs``; the
state is the speed on a uniform grid. Going from ``v_i`` to ``v_j`` over one step takes
``Δt = 2Δs/(v_i + v_j)`` at constant acceleration ``(v_j² − v_i²)/(2Δs)`` — exactly one
interval of the simulator's discretisation — and costs the battery charge ``I·Δt``, with
``I`` from the exact (unsmoothed) model Functions at the starting SOC. Transitions that
break the acceleration bounds or the motor/battery limits are excluded. The trip-time
constraint is priced in with a multiplier ``λ`` (minimise charge + λ·time) found by
bisection, so the DP returns the best profile on its grid that is no slower than ``T``.

The DP profile is then re-simulated with :func:`evplan.simulate`; that SOC drop is what
the NLP is compared with. DP is approximate (grids), so an NLP result better than DP is
expected; one worse by more than about 1 % would point to a local optimum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evplan.cycles import DriveCycle
from evplan.errors import InfeasibleError
from evplan.model.equations import BATTERY_OUTPUTS, POWER_FLOW_OUTPUTS, model_functions
from evplan.model.params import Vehicle
from evplan.model.simulate import evaluate, simulate
from evplan.ocp.trip import Comfort


@dataclass(frozen=True)
class DpResult:
    """A DP profile and its re-simulated SOC drop."""

    profile: DriveCycle
    soc_drop: float
    duration_s: float
    multiplier: float


def dp_microtrip(
    vehicle: Vehicle,
    distance_m: float,
    duration_s: float,
    *,
    comfort: Comfort | None = None,
    speed_limit_mps: float = 30.0,
    n_steps: int = 120,
    speed_step_mps: float = 0.2,
) -> DpResult:
    """Least-charge profile for one stop-to-stop drive of ``distance_m`` within ``duration_s``.

    Parameters
    ----------
    vehicle : Vehicle
    distance_m, duration_s : float
        The micro-trip [m], [s].
    comfort : Comfort, optional
        Acceleration bounds (jerk is not a DP state and is not bounded).
    speed_limit_mps : float
        Top of the speed grid [m/s].
    n_steps : int
        Distance steps.
    speed_step_mps : float
        Speed-grid spacing [m/s].
    """
    comfort = comfort or Comfort()
    ds = distance_m / n_steps
    grid = np.arange(0.0, speed_limit_mps + 1e-9, speed_step_mps)
    vi, vj = np.meshgrid(grid, grid, indexing="ij")
    vbar = 0.5 * (vi + vj)
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(vbar > 0, ds / vbar, np.inf)
    acc = (vj**2 - vi**2) / (2 * ds)
    fns = model_functions(vehicle)
    p = vehicle.parameter_vector()
    n = vbar.size
    pf = evaluate(
        fns.power_flow.map("pf", "serial", n, [4], []),
        vbar.reshape(1, -1),
        acc.reshape(1, -1),
        np.zeros((1, n)),
        np.zeros((1, n)),
        p,
    )
    out = {k: x.reshape(vbar.shape) for k, x in zip(POWER_FLOW_OUTPUTS, pf, strict=True)}
    soc0 = vehicle.battery.initial_soc
    bat = evaluate(
        fns.battery.map("b", "serial", n, [2], []),
        np.full((1, n), soc0),
        out["battery_power_w"].reshape(1, -1),
        p,
    )
    bo = {k: x.reshape(vbar.shape) for k, x in zip(BATTERY_OUTPUTS, bat, strict=True)}
    b = vehicle.battery
    ok = (
        np.isfinite(dt)
        & (acc <= comfort.max_acceleration_mps2 + 1e-12)
        & (acc >= -comfort.max_deceleration_mps2 - 1e-12)
        & (out["torque_shortfall_nm"] <= 0)
        & (out["speed_excess_radps"] <= 0)
        & (out["battery_power_w"] <= b.max_discharge_power_w)
    )
    charge = np.where(ok, -bo["soc_rate_per_s"] * dt, np.inf)  # SOC drop per transition
    tcost = np.where(ok, dt, np.inf)

    def run(lam: float):
        cost = charge + lam * tcost
        J = np.full(grid.size, np.inf)
        J[0] = 0.0
        arg = np.zeros((n_steps, grid.size), dtype=int)
        for k in range(n_steps):
            tot = J[:, None] + cost
            if k == n_steps - 1:
                tot[:, 1:] = np.inf  # arrive at rest
            arg[k] = np.argmin(tot, axis=0)
            J = tot[arg[k], np.arange(grid.size)]
        idx = np.zeros(n_steps + 1, dtype=int)
        for k in range(n_steps - 1, -1, -1):
            idx[k] = arg[k, idx[k + 1]]
        v = grid[idx]
        t = np.concatenate([[0.0], np.cumsum(dt[idx[:-1], idx[1:]])])
        return v, t

    lo, hi = 0.0, 1e-6
    v, t = run(hi)
    while t[-1] > duration_s and hi < 1.0:
        hi *= 4
        v, t = run(hi)
    if t[-1] > duration_s:
        raise InfeasibleError(
            f"DP: no profile on the grid finishes {distance_m:.0f} m in {duration_s:.0f} s"
        )
    best = (v, t, hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        v, t = run(mid)
        if t[-1] <= duration_s:
            hi, best = mid, (v, t, mid)
        else:
            lo = mid
        if hi - lo < 1e-9 * max(hi, 1e-12):
            break
    v, t, lam = best
    prof = DriveCycle(name="dp", time_s=t, speed_mps=v, provenance="evplan DP profile")
    sim = simulate(vehicle, prof)
    return DpResult(
        profile=prof,
        soc_drop=sim.summary["soc_drop"],
        duration_s=float(t[-1]),
        multiplier=lam if math.isfinite(lam) else math.nan,
    )
