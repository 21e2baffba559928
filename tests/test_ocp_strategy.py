"""Same-stops plans converge on every packaged cycle across the trip-time range.

From just above the fastest feasible trip (1.05 x the minimum time) to 1.5 x the
cycle's duration, the planner's start strategy must converge and the re-simulated SOC
drop must match the prediction within 0.5 % of the drop. Solver-heavy: marked slow.
"""

from __future__ import annotations

import numpy as np
import pytest

import evplan
from evplan.cycles import available_cycles
from evplan.ocp import minimum_time, optimize, trip_from_cycle

pytestmark = pytest.mark.slow

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")


@pytest.mark.parametrize("name", available_cycles())
def test_same_stops_converges_across_trip_times(name):
    cycle = evplan.load_cycle(name)
    trip, guesses = trip_from_cycle(cycle, "same-stops")
    t_min = minimum_time(LEAF, trip, guesses=guesses)
    assert t_min < cycle.duration_s  # the cycle itself is feasible
    drops = []
    for T in (1.05 * t_min, cycle.duration_s, 1.5 * cycle.duration_s):
        res = optimize(LEAF, cycle=cycle, mode="same-stops", trip_time_s=T)
        assert res.success, f"{name} at {T:.0f} s: {res.message}"
        assert res.duration_s <= T * (1 + 1e-6)
        assert abs(res.mismatch_percent) < 0.5, f"{name} at {T:.0f} s"
        assert res.predicted_soc_drop > res.bounds["same_stops_soc_drop"]
        drops.append(res.predicted_soc_drop)
    # more time never costs energy here: the drop falls as the limit loosens
    assert np.all(np.diff(drops) < 0)


def test_ctrl_c_stops_a_solve_cleanly(tmp_path):
    """SIGINT while IPOPT iterates: exit 130 within seconds, nothing written."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    cmd = [
        *(sys.executable, "-m", "evplan", "optimize", "--vehicle", "nissan_leaf_30kwh"),
        *("--cycle", "nrel_class3_surrogate", "--mode", "same-stops", "--out", str(out)),
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    t0 = time.time()
    for line in proc.stderr:  # wait until IPOPT reports progress
        if "iteration" in line or time.time() - t0 > 120:
            break
    os.kill(proc.pid, signal.SIGINT)
    t_sig = time.time()
    rest = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, rest
    assert time.time() - t_sig < 10
    assert "interrupted" in rest and "Traceback" not in rest
    assert not out.exists()


def test_quiet_suppresses_progress(tmp_path, capsys):
    from evplan.cli import main

    ece = ["--vehicle", "nissan_leaf_30kwh", "--cycle", "hwfet", "--mode", "same-stops"]
    assert main(["optimize", *ece, "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "iteration" not in err and "optimising" not in err


def test_route_reference_drive_is_a_typical_legal_drive():
    """The reference a route's saving is quoted against: at most the limit, the stated
    accelerations, every stop held for its dwell, the whole route."""
    from evplan.driving.rules import (
        REFERENCE_ACCELERATION_MPS2,
        REFERENCE_DECELERATION_MPS2,
        reference_drive,
    )
    from evplan.routes import load_route

    route = load_route("hilly_commute")
    ref = reference_drive(route)
    assert ref.total_distance_m == pytest.approx(route.length_m, rel=1e-9)
    assert np.all(ref.speed_mps <= route.limit_at(ref.distance_m) + 1e-9)
    a = ref.acceleration_mps2
    assert a.max() <= REFERENCE_ACCELERATION_MPS2 * 1.001
    assert -a.min() <= REFERENCE_DECELERATION_MPS2 * 1.001
    assert a.max() > 0.95 * REFERENCE_ACCELERATION_MPS2  # it does accelerate that hard
    for x, dwell in route.stops:
        at = np.flatnonzero(np.abs(ref.distance_m - x) < 0.5)
        assert ref.time_s[at[-1]] - ref.time_s[at[0]] >= dwell - 1e-6
    res = optimize(LEAF, route=route, trip_time_s=1.2 * ref.duration_s)
    assert res.baseline is not None and res.saving_percent > 0


def test_the_shortest_trip_of_a_trip_the_battery_cannot_cover_is_refused_before_solving():
    """The paper's vehicle on a 500-km leg: the minimum-time problem used to run 40 s into
    an infeasible NLP and say only its IPOPT status; the SOC lower bound (the same one
    the eco-driving plan checks) answers first, with the numbers."""
    from evplan.errors import InfeasibleError
    from evplan.ocp.road import trip_from_route

    vehicle = evplan.load_vehicle("urazel_keskin_calibrated")
    trip, _ = trip_from_route(evplan.load_route("long_highway"), 1e5)
    with pytest.raises(InfeasibleError, match=r"no shortest trip time: the battery holds"):
        minimum_time(vehicle, trip)
    assert minimum_time(LEAF, trip) > 0  # a Leaf covers it (slowly): no refusal


@pytest.mark.parametrize(
    ("vehicle", "cycle", "factor"),
    [("fastsim_renault_zoe_ze50_2022", "udds", 1.2), ("urazel_keskin_calibrated", "nedc", 1.0)],
)
def test_a_lossy_transmissions_plan_re_simulates_to_its_prediction(vehicle, cycle, factor):
    """η = 0.92 (Zoe) and 0.90 (the paper's vehicle): the smoothed traction/regeneration
    blend lies below the exact motor torque, so the unpolished plans re-simulated 1.6 %
    and 1.4 % above their predictions and needed polishes of hundreds of iterations. With
    the motor torque as a control bounded by its lines there is no blend: within 0.5 %
    unpolished, in few iterations; FATROP's NLP keeps the blend and is polished."""
    c = evplan.load_cycle(cycle)
    limit = factor * c.duration_s
    res = optimize(vehicle, cycle=cycle, mode="same-stops", trip_time_s=limit)
    assert res.success, res.message
    assert res.smoothing_scale == 1 and res.iterations <= 60
    assert abs(res.mismatch_percent) < 0.5
    blend = optimize(vehicle, cycle=cycle, mode="same-stops", trip_time_s=limit, solver="fatrop")
    assert blend.success and abs(blend.mismatch_percent) < 0.5
    assert blend.smoothing_scale < 1  # the blend alone was 1.4-1.6 % off: polished


def test_the_fastest_trip_and_the_limit_are_told_apart_in_the_message():
    """'the fastest ... is 392 s (asked for at most 392 s)' read as a contradiction."""
    from evplan.ocp.strategy import _fastest_vs_limit

    assert _fastest_vs_limit(392.334, 392.32) == "392.33 s (asked for at most 392.32 s)"
    assert _fastest_vs_limit(688.0, 600.0) == "688 s (asked for at most 600 s)"


def test_a_micro_trip_that_cannot_be_kept_is_known_before_the_solve():
    """HWFET (21.5 m/s on average) under a 5 m/s limit, or UDDS at 0.3 m/s², ran the solve
    to 'solver did not converge: Infeasible_Problem_Detected'."""
    from evplan.ocp.trip import Comfort

    res = evplan.optimize("nissan_leaf_30kwh", cycle="hwfet", speed_limit_mps=5.0)
    assert not res.success and res.failure == "infeasible" and res.iterations == 0
    assert "part 1 of hwfet" in res.message and "at least 3303" in res.message
    slow = Comfort(max_acceleration_mps2=0.3)
    res = evplan.optimize("nissan_leaf_30kwh", cycle="udds", comfort=slow)
    assert res.failure == "infeasible" and "part 2 of udds" in res.message


def test_a_failed_schedule_says_what_the_reference_drive_shows(tmp_path):
    """A 50 % descent at a fixed 50 km/h from a full battery: no regeneration anywhere and
    the solve fails; the message says the battery is full on the reference drive (it said
    only 'Infeasible_Problem_Detected')."""
    path = tmp_path / "downhill.csv"
    path.write_text("time_s,speed_kmh,grade\n0,0,0\n10,50,-0.5\n200,50,-0.5\n210,0,0\n")
    res = evplan.optimize("nissan_leaf_30kwh", cycle=str(path))
    assert not res.success
    assert "the battery is full for" in res.message and "below max_soc" in res.message


def test_a_limit_just_under_the_fastest_trip_is_known_at_once():
    """flat_town's fastest is 392.33 s: 392.32 s took 42-83 s of eco-driving solves to
    fail; within 15 % of the kinematic bound the minimum-time problem is asked first."""
    res = evplan.optimize("nissan_leaf_30kwh", route="flat_town", trip_time_s=392.32)
    assert not res.success and res.failure == "infeasible" and res.iterations == 0
    assert "392.33 s (asked for at most 392.32 s)" in res.message
    ok = evplan.optimize("nissan_leaf_30kwh", route="flat_town", trip_time_s=392.4)
    assert ok.success and ok.duration_s <= 392.4 * (1 + 1e-6)
