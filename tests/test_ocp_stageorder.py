"""The transcription in stage order (evplan.ocp.stageorder) and FATROP on it.

The lifted NLP must be the same problem: at the lifted image of any point its rows are
the original rows (and its copy and running-sum rows hold exactly), its objective is the
original one, and its full Hessian of the Lagrangian is block diagonal by stage; FATROP
on it must reach IPOPT's optimum of the original NLP.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import random_point
from test_ocp_blocks import LEAF, ROUTE  # the same graded mini route with a stop

import evplan
from evplan.ocp import Comfort, TripNLP, trip_from_cycle, trip_from_route
from evplan.ocp import transcription as tx
from evplan.ocp.replan import HorizonNLP
from evplan.routes import load_route


def _ece():
    nedc = evplan.load_cycle("nedc")
    sub = nedc.microtrips()[2]
    return evplan.DriveCycle(name="ece", time_s=sub.time_s - sub.time_s[0], speed_mps=sub.speed_mps)


def _trips():
    c = _ece()
    yield "same-schedule", trip_from_cycle(c, "same-schedule")[0], None
    yield "same-stops", trip_from_cycle(c, "same-stops", trip_time_s=c.duration_s)[0], None
    route_trip = trip_from_route(ROUTE, 120.0, spacing_m=40.0)[0]
    yield "route", route_trip, 120.0


TRIPS = list(_trips())


@pytest.mark.parametrize("group", [1, 3])
@pytest.mark.parametrize(("label", "trip", "limit"), TRIPS, ids=[t[0] for t in TRIPS])
def test_the_lifted_nlp_is_the_same_problem_in_stage_order(label, trip, limit, group):
    nlp = TripNLP(LEAF, trip, Comfort(max_jerk_mps3=1.5))
    built = nlp.nlp
    a = built.assembled
    fat = tx.FatropNLP(a, built.stage, nlp.p.size, tx.TRIP_SETTINGS, group=group)
    L, lf, blocks = fat.lifted, fat.lifted.nlp, fat.blocks
    assert len(L.nx) == -(-built.blocks.n_intervals // group)
    rng = np.random.default_rng(3)
    p = nlp.p
    for _ in range(2):
        x = random_point(nlp, rng)
        y = np.asarray(built.blocks.outputs_y(x, p))
        xl = L.x_to_lifted(x, y.T.reshape(-1))
        assert np.array_equal(L.x_from_lifted(xl), x)
        g_orig = np.asarray(built.blocks.jac_g(x, p)[0]).ravel()
        g_lift = np.asarray(blocks.jac_g(xl, p)[0]).ravel()
        # the original rows, where the lifted NLP keeps their bounds
        np.testing.assert_allclose(g_lift[L.row_of], g_orig, rtol=1e-12, atol=1e-9)
        # every other row (copies, running sums) holds exactly at the lifted point
        other = np.setdiff1d(np.arange(g_lift.size), L.row_of)
        assert np.all(lf.lbg[other] == 0) and np.all(lf.ubg[other] == 0)
        np.testing.assert_allclose(g_lift[other], 0.0, atol=1e-9)
        f_orig = float(built.blocks.grad_f(x, p)[0])
        f_lift = float(blocks.grad_f(xl, p)[0])
        assert f_lift == pytest.approx(f_orig, rel=1e-12, abs=1e-12)
    # the full Hessian and the Jacobian fit FATROP's stage blocks
    lg = ca.DM(rng.normal(size=lf.n_g))
    H = blocks.hess_lag(xl, p, 1.0, lg)[1]
    rows, cols = H.sparsity().get_triplet()
    stage_of_var = np.repeat(np.arange(len(L.nx)), np.add(L.nx, L.nu))
    assert np.array_equal(stage_of_var[rows], stage_of_var[cols])
    assert np.allclose(np.asarray(ca.densify(H)), np.asarray(ca.densify(H)).T)
    fat.solver()  # CasADi's FATROP interface checks the structure when it is built


def test_fatrop_reaches_ipopts_optimum_on_cycles_and_routes():
    for label, trip, limit in TRIPS:
        # the same NLP: FATROP keeps the smoothed traction switch (see TripNLP)
        ref = TripNLP(LEAF, trip, torque_control=False).solve(trip_time_limit_s=limit)
        sol = TripNLP(LEAF, trip, solver="fatrop").solve(trip_time_limit_s=limit)
        assert ref.success and sol.success, label
        assert sol.solver == "fatrop", (label, sol.solver)
        assert sol.predicted_soc_drop == pytest.approx(ref.predicted_soc_drop, rel=1e-6), label


def test_fatrop_hands_over_to_ipopt_and_says_why(monkeypatch):
    _, trip, limit = TRIPS[1]
    monkeypatch.setattr(tx, "FATROP_MAX_ITER", 2)
    nlp = TripNLP(LEAF, trip, solver="fatrop")
    sol = nlp.solve(trip_time_limit_s=limit)
    assert sol.success
    assert sol.solver.startswith("ipopt (FATROP stopped after ")
    # once failed from a start, the same start goes to IPOPT directly
    again = nlp.solve(trip_time_limit_s=limit)
    assert again.solver.startswith("ipopt (FATROP stopped") and "before" in again.solver
    # a warm start with multipliers is IPOPT's (CasADi's FATROP takes none)
    warm = nlp.solve(trip_time_limit_s=limit, warm=sol)
    assert warm.success and warm.solver == f"ipopt ({tx.WARM_REASON})"


def test_the_horizon_nlp_with_fatrop_gives_ipopts_plan():
    route = load_route("three_lights")
    plans = []
    for solver in ("ipopt", "fatrop"):
        h = HorizonNLP(LEAF, route, n_intervals=20, step_s=1.0, solver=solver)
        plans.append(
            h.solve(
                t_s=0.0,
                windows=[],
                position_m=0.0,
                speed_mps=0.0,
                acceleration_mps2=0.0,
                soc=1.0,
                reference=lambda t: (8.0 * t, 10.0),
            )
        )
    assert plans[0]["success"] and plans[1]["success"]
    assert plans[1]["solver"] == "fatrop"
    np.testing.assert_allclose(plans[1]["speed_mps"], plans[0]["speed_mps"], atol=1e-4)


@pytest.mark.slow
def test_replan_with_fatrop_drives_hilly_commute_like_ipopt():
    """The closed loop with stop signs, every replan by FATROP: the same drive as IPOPT's
    (re-solves off, so that both loops take the same decisions)."""
    route = load_route("hilly_commute")
    # one plan to track (IPOPT's trip NLP carries the torque as a control, FATROP's the
    # blend: their plans differ by the blend's bias)
    plan = evplan.replan(LEAF, route, 700.0, resolve_lag_m=None, hindsight=False).plan
    loops = [
        evplan.replan(LEAF, route, 700.0, solver=s, resolve_lag_m=None, hindsight=False, plan=plan)
        for s in ("ipopt", "fatrop")
    ]
    assert all(loop.success for loop in loops)
    assert loops[1].summary()["replan_solvers"] == {"fatrop": len(loops[1].trace)}
    assert loops[1].plant_soc_drop == pytest.approx(loops[0].plant_soc_drop, rel=1e-5)
    assert "replans solved by: fatrop" in loops[1].report()


def test_auto_picks_fatrop_for_the_horizon_and_ipopt_for_trips():
    """The default: the solver measured faster for each kind of NLP (docs)."""
    route = load_route("three_lights")
    horizon = HorizonNLP(LEAF, route, n_intervals=10, step_s=1.0, solver="auto")
    assert isinstance(horizon.nlp, tx.FatropNLP)
    trip = TripNLP(LEAF, TRIPS[1][1], solver="auto")
    assert isinstance(trip.nlp, tx.BuiltNLP) and trip.solver_name == "ipopt"
    res = evplan.optimize(LEAF, cycle=_ece())  # the library's default
    assert res.success and res.solver == "ipopt"


def test_a_horizon_fatrop_that_needed_long_is_replaced_by_a_fresh_one(monkeypatch):
    """CasADi's FATROP keeps its solver's state from call to call (docs): after a solve
    over FATROP_FRESH_AFTER_ITER iterations the next one starts from a fresh solver, which
    gives what a solver never used before gives."""
    route = load_route("three_lights")
    kw = {
        "t_s": 0.0,
        "windows": [],
        "position_m": 0.0,
        "speed_mps": 0.0,
        "acceleration_mps2": 0.0,
        "soc": 1.0,
        "reference": lambda t: (8.0 * t, 10.0),
    }
    h = HorizonNLP(LEAF, route, n_intervals=20, step_s=1.0, solver="fatrop")
    monkeypatch.setattr(tx, "FATROP_FRESH_AFTER_ITER", 10**6)
    first = h.solve(**kw)
    kept = h.nlp._solver
    assert first["success"] and kept is not None
    h.solve(**kw, x0=first["x"])
    assert h.nlp._solver is kept  # a short solve: the same solver goes on
    monkeypatch.setattr(tx, "FATROP_FRESH_AFTER_ITER", 0)
    h.solve(**kw, x0=first["x"])
    assert h.nlp._solver is None  # replaced before the next solve
    again = h.solve(**kw, x0=first["x"])
    new = HorizonNLP(LEAF, route, n_intervals=20, step_s=1.0, solver="fatrop")
    ref = new.solve(**kw, x0=first["x"])
    assert again["iterations"] == ref["iterations"]
    np.testing.assert_allclose(again["x"], ref["x"], rtol=0, atol=1e-12)
