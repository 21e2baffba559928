"""The stage-block NLP's hand-assembled derivatives equal CasADi's symbolic ones."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import random_point

import evplan
from evplan.cycles import DriveCycle
from evplan.ocp import Comfort, TripNLP, trip_from_cycle, trip_from_route
from evplan.routes import read_route_text

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")
ROUTE = read_route_text(
    """
[route]
name = "mini"
length_m = 900.0
default_speed_limit_kmh = 50.0
[[speed_limit]]
start_m = 300.0
end_m = 600.0
limit_kmh = 30.0
[[stop]]
position_m = 450.0
dwell_s = 4.0
[elevation]
distance_m = [0.0, 400.0, 900.0]
elevation_m = [10.0, 16.0, 12.0]
"""
)


def _mini_cycle() -> DriveCycle:
    u = evplan.load_cycle("udds")
    sub = u.microtrips()[1]
    t = np.r_[0.0, 1.0, 2.0, sub.time_s - sub.time_s[0] + 3.0]  # an initial dwell
    v = np.r_[0.0, 0.0, 0.0, sub.speed_mps]
    return DriveCycle(name="mini", time_s=t, speed_mps=v)


def _trips():
    c = _mini_cycle()
    yield "same-schedule", trip_from_cycle(c, "same-schedule")[0], Comfort()
    yield (
        "same-stops",
        trip_from_cycle(c, "same-stops", trip_time_s=c.duration_s)[0],
        Comfort(weight=0.3),
    )
    yield "route", trip_from_route(ROUTE, 120.0, spacing_m=40.0)[0], Comfort(max_jerk_mps3=1.5)


@pytest.mark.parametrize(("label", "trip", "comfort"), list(_trips()), ids=lambda x: str(x)[:12])
@pytest.mark.parametrize("objective", ["soc", "time"])
def test_assembled_derivatives_equal_symbolic_ones(label, trip, comfort, objective, monkeypatch):
    """Both kernel paths: the interpreted NLP gives the symbolic reference (CasADi
    differentiates the whole problem), and the assembled derivatives of the interpreted
    and of the compiled NLP must equal it."""
    with monkeypatch.context() as m:
        m.setenv("EVPLAN_KERNELS", "interpreted")
        nlp = TripNLP(LEAF, trip, comfort, objective=objective)
    compiled = TripNLP(LEAF, trip, comfort, objective=objective)
    B = nlp.blocks
    assert B.kernels == "interpreted"
    lam_f, lam_g = ca.MX.sym("lf"), ca.MX.sym("lg", B.n_g)
    ref = ca.Function(
        "ref",
        [B.x, B.p, lam_f, lam_g],
        [
            ca.gradient(B.f, B.x),
            ca.jacobian(B.g, B.x),
            ca.triu(ca.hessian(lam_f * B.f + ca.dot(lam_g, B.g), B.x)[0]),
        ],
    )
    rng = np.random.default_rng(7)
    p = LEAF.parameter_vector()
    for _ in range(3):  # random points inside the bounds, random multipliers
        x = random_point(nlp, rng)
        lf, lg = rng.uniform(0.5, 2.0), rng.normal(size=B.n_g)
        gf_ref, jg_ref, h_ref = (np.asarray(ca.densify(m)) for m in ref(x, p, lf, lg))
        scale = lambda a: max(1.0, np.abs(a).max())  # noqa: E731
        for blocks in (B, compiled.blocks):  # interpreted, then compiled (when available)
            _, gf = blocks.grad_f(x, p)
            _, jg = blocks.jac_g(x, p)
            h = blocks.hess_lag(x, p, lf, lg)
            np.testing.assert_allclose(
                np.asarray(gf).ravel(), gf_ref.ravel(), atol=1e-9 * scale(gf_ref)
            )
            np.testing.assert_allclose(
                np.asarray(ca.densify(jg)), jg_ref, atol=1e-9 * scale(jg_ref)
            )
            np.testing.assert_allclose(np.asarray(ca.densify(h)), h_ref, atol=1e-8 * scale(h_ref))
    # the assembled problem has real content
    assert B.n_g > 10 and np.count_nonzero(jg_ref) > 2 * B.n_g and np.count_nonzero(h_ref) > B.n_x
