"""Range (evplan.model.range): the cycle repeated until min_soc, SAE J1634 multi-cycle style."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_vehicle

import evplan
from evplan.cycles import DriveCycle
from evplan.errors import InfeasibleError
from evplan.model.range import estimate_range


def _ramp_cycle(speed, seconds, grade=0.0, wind=0.0, dt=1.0):
    """Accelerate from rest over 5 s, cruise, brake to rest over 5 s."""
    t = np.arange(0.0, seconds + dt / 2, dt)
    v = np.full(t.size, speed)
    ramp = np.minimum(1.0, np.minimum(t, t[-1] - t) / 5.0)
    return DriveCycle(
        name="ramp",
        time_s=t,
        speed_mps=v * ramp,
        grade=np.full(t.size, grade),
        wind_speed_mps=np.full(t.size, wind),
    )


def test_range_repeats_the_cycle_until_depletion():
    veh = make_vehicle(**{"battery.cell_capacity_ah": 4.0, "battery.min_soc": 0.1})
    cyc = evplan.load_cycle("udds")
    rr = estimate_range(veh, cyc)
    # independent: one cycle at a time, each starting at the SOC the last one ended with
    soc, total = 0.9, 0.0
    for _ in range(100):
        s = evplan.simulate(veh, cyc, initial_soc=soc).summary
        if s["depleted"]:
            total += s["range_m"]
            break
        total += s["distance_m"]
        soc = s["final_soc"]
    assert rr.range_m == pytest.approx(total, rel=1e-9)
    n = rr.cycles_completed
    assert not evplan.simulate(veh, cyc.repeat(n)).summary["depleted"]
    assert evplan.simulate(veh, cyc.repeat(n + 1)).summary["depleted"]
    assert rr.per_cycle["complete"].sum() == n
    assert rr.per_cycle["distance_m"].sum() == pytest.approx(
        rr.run.timeseries["distance_m"].iloc[-1]
    )


def test_range_of_a_charging_cycle_is_refused():
    veh = make_vehicle(**{"battery.initial_soc": 0.5})
    with pytest.raises(InfeasibleError, match="unbounded"):
        estimate_range(veh, _ramp_cycle(10.0, 300, grade=-0.06))


def test_a_cycle_that_never_moves_has_no_range():
    """Was: 145 182 cycles (121 h) simulated for 0 km."""
    still = evplan.DriveCycle(name="still", time_s=[0.0, 1.0, 2.0], speed_mps=[0.0, 0.0, 0.0])
    with pytest.raises(evplan.InputError, match="never moves") as exc:
        estimate_range(evplan.load_vehicle("nissan_leaf_30kwh"), still)
    assert exc.value.source == "cycle"
