"""The dual-polarisation (2-RC) battery: against an independent integration, analytic
relaxation, the R-int limit, batch = single runs, the OCP = the simulator, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import evplan
from evplan.cli import main
from evplan.errors import InputError

RC = "nissan_leaf_30kwh_2rc"


@pytest.fixture(scope="module")
def rc():
    return evplan.load_vehicle(RC)


def _pack_rc(v, soc):
    """Pack (R_j, tau_j) of each pair at ``soc``, from the file's tables (numpy)."""
    b = v.battery
    out = []
    for r, c in (("cell_r1_ohm", "cell_c1_f"), ("cell_r2_ohm", "cell_c2_f"))[: b.rc_pairs]:

        def val(key, soc=soc):
            tab = np.asarray(getattr(b, key))
            return tab[0] if tab.size == 1 else np.interp(soc, b.cell_rc_soc, tab)

        r_cell, c_cell = val(r), val(c)
        out.append((b.cells_in_series / b.cells_in_parallel * r_cell, r_cell * c_cell))
    return out


def test_agrees_with_an_independent_fine_step_integration(rc):
    """RK4 of the DAE in numpy (current re-solved in every substep) vs evplan's step."""
    cyc = evplan.load_cycle("us06")
    ts = evplan.simulate(rc, cyc).timeseries
    b = rc.battery
    r0 = b.resistance_ohm
    q_as = 3600 * b.capacity_ah
    p_term = ts.battery_power_w.to_numpy()[1:]
    dts = np.diff(ts.time_s.to_numpy())

    def current(soc, u, p):
        e = b.cells_in_series * np.interp(soc, b.cell_ocv_soc, b.cell_ocv_v) - u.sum()
        return 2 * p / (e + np.sqrt(e * e - 4 * r0 * p))

    def rhs(x, p):
        soc, u = x[0], x[1:]
        i = current(soc, u, p)
        eff = 1 / b.discharge_efficiency if i > 0 else b.charge_efficiency
        pairs = _pack_rc(rc, soc)
        return np.r_[
            -eff * i / q_as, [(i * r - uj) / tau for uj, (r, tau) in zip(u, pairs, strict=True)]
        ]

    # 1. evplan's own scheme (current held over the step, exact RC update), in numpy
    x = np.r_[b.initial_soc, 0.0, 0.0]
    held = [x.copy()]
    for p, dt in zip(p_term, dts, strict=True):
        i = current(x[0], x[1:], p)
        eff = 1 / b.discharge_efficiency if i > 0 else b.charge_efficiency
        pairs = _pack_rc(rc, x[0])
        f = [np.exp(-dt / tau) for _, tau in pairs]
        rc_next = [u * fj + i * r * (1 - fj) for u, (r, _), fj in zip(x[1:], pairs, f, strict=True)]
        x = np.r_[x[0] - eff * i * dt / q_as, rc_next]
        held.append(x.copy())
    held = np.array(held)
    np.testing.assert_allclose(held[:, 0], ts.soc, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        held[:-1, 1:].sum(axis=1), ts.polarization_voltage_v[1:], rtol=1e-9, atol=1e-9
    )
    # 2. the continuous DAE, RK4 with the current re-solved in every substep
    x = np.r_[b.initial_soc, 0.0, 0.0]
    socs, pols = [x[0]], [0.0]
    for p, dt in zip(p_term, dts, strict=True):
        h = dt / 20
        for _ in range(20):
            k1 = rhs(x, p)
            k2 = rhs(x + h / 2 * k1, p)
            k3 = rhs(x + h / 2 * k2, p)
            k4 = rhs(x + h * k3, p)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        socs.append(x[0])
        pols.append(x[1:].sum())
    socs, pols = np.array(socs), np.array(pols)
    # evplan holds the current over a step (set by u at its start); within the step u
    # moves by du and the current by |dI| <= |I| du / (E - 2 R0 |I|) (from the root's
    # derivative): the drops agree to the current-weighted mean of that, from the trace
    drop = b.initial_soc - ts.soc.iloc[-1]
    i = ts.battery_current_a.to_numpy()[1:]
    du = np.abs(np.diff(pols))
    e = ts.ocv_v.to_numpy()[1:] - ts.polarization_voltage_v.to_numpy()[1:]
    bound = float(np.sum(np.abs(i) * du / (e - 2 * r0 * np.abs(i)) * dts) / np.sum(np.abs(i) * dts))
    assert 0 < bound < 1e-3
    assert b.initial_soc - socs[-1] == pytest.approx(drop, rel=bound)
    u_ev = ts.polarization_voltage_v.to_numpy()[1:]  # at the start of each step
    np.testing.assert_allclose(u_ev, pols[:-1], atol=0.01 * np.abs(pols).max())
    assert np.abs(pols).max() > 1.0  # polarisation is there, not a trivial zero


def test_relaxation_at_rest_is_two_exponentials(rc):
    """At rest with no auxiliary load the current is zero: u(t) = a e^(-t/τ1) + b e^(-t/τ2)."""
    car = rc.replace(**{"auxiliaries.power_w": 0.0})
    u = evplan.load_cycle("udds")
    stop = int(np.flatnonzero((u.time_s > 100) & (u.speed_mps == 0))[0])  # first stop
    t = np.r_[u.time_s[: stop + 1], u.time_s[stop] + np.arange(1, 1201)]
    v = np.r_[u.speed_mps[: stop + 1], np.zeros(1200)]
    ts = evplan.simulate(car, evplan.DriveCycle(name="rest", time_s=t, speed_mps=v)).timeseries
    rest = ts.time_s > t[stop] + 1
    tr = ts.time_s[rest].to_numpy() - (t[stop] + 2)
    ur = ts.polarization_voltage_v[rest].to_numpy()
    soc = ts.soc[rest].to_numpy()
    assert np.ptp(soc) == 0  # no current, no SOC change
    (_, tau1), (_, tau2) = _pack_rc(car, soc[0])
    A = np.column_stack([np.exp(-tr / tau1), np.exp(-tr / tau2)])
    coef = np.linalg.solve(A[[0, 100]], ur[[0, 100]])  # two samples fix the amplitudes
    np.testing.assert_allclose(A @ coef, ur, atol=1e-9 * max(1.0, np.abs(ur).max()))
    assert abs(ur[0]) > 0.1


def test_negligible_pairs_give_the_r_int_results():
    base = evplan.load_vehicle("nissan_leaf_30kwh")
    tiny = base.replace(
        **{
            "battery.cell_r1_ohm": 1e-12,
            "battery.cell_c1_f": 1.0,
            "battery.cell_r2_ohm": 1e-12,
            "battery.cell_c2_f": 2.0,
        }
    )
    cyc = evplan.load_cycle("wltc_class3b")
    a, b = evplan.simulate(base, cyc), evplan.simulate(tiny, cyc)
    assert tiny.battery.rc_pairs == 2
    for col in ("soc", "battery_current_a", "terminal_voltage_v"):
        np.testing.assert_allclose(b.timeseries[col], a.timeseries[col], rtol=1e-9, atol=1e-9)
    # the loss differs by what the (negligible) pairs take: I u, u <= I R_pairs
    u_max = b.timeseries.polarization_voltage_v.abs().max()
    i_max = b.timeseries.battery_current_a.abs().max()
    assert u_max < 1e-7
    # (the change of R0 I² through I adds I u · 2 R0 I / E < I u)
    np.testing.assert_allclose(
        b.timeseries.battery_loss_w, a.timeseries.battery_loss_w, rtol=0, atol=2 * i_max * u_max
    )
    assert (a.timeseries.polarization_voltage_v == 0).all()


def test_energy_audit_closes_and_batch_equals_single_runs(rc):
    cyc = evplan.load_cycle("us06")
    r = evplan.simulate(rc, cyc)
    assert r.audit["closure_relative_error"] < 1e-12
    masses = np.array([1500.0, 1700.0])
    batch = evplan.simulate_batch(rc, cyc, {"body.mass_kg": masses})
    for m, drop in zip(masses, batch.soc_drop, strict=True):
        one = evplan.simulate(rc.replace(**{"body.mass_kg": m}), cyc).summary["soc_drop"]
        assert drop == pytest.approx(one, rel=1e-12)


def test_long_traces_carry_the_state_across_kernel_pieces(rc, monkeypatch):
    """A trace run in several kernel pieces gives what one piece gives: the state
    (SOC and polarisation) is handed on, not reset, at every piece boundary."""
    import importlib

    sim = importlib.import_module("evplan.model.simulate")

    long = evplan.load_cycle("udds").repeat(3)
    monkeypatch.setattr(sim, "MAX_CHUNKS_PER_CALL", 2)  # pieces of 2 chunks
    pieces = evplan.simulate(rc, long).timeseries
    monkeypatch.setattr(sim, "MAX_CHUNKS_PER_CALL", 10_000)  # one piece
    whole = evplan.simulate(rc, long).timeseries
    assert long.n_samples > 4 * 2 * sim.cycle_evaluator(rc).chunk
    for col in ("soc", "polarization_voltage_v", "battery_current_a"):
        np.testing.assert_allclose(pieces[col], whole[col], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"battery.cell_r1_ohm": 0.001}, "cell_r1_ohm needs cell_c1_f"),
        ({"battery.cell_r2_ohm": 0.001, "battery.cell_c2_f": 1e5}, "need the first pair"),
        ({"battery.cell_r1_ohm": -0.001, "battery.cell_c1_f": 1e4}, r"must be in \(0, 0.5\]"),
        ({"battery.cell_r1_ohm": (0.001, 0.002), "battery.cell_c1_f": 1e4}, "breakpoints"),
        (
            {
                "battery.cell_rc_soc": (0.0, 1.0),
                "battery.cell_r1_ohm": (1e-3, 2e-3, 3e-3),
                "battery.cell_c1_f": 1e4,
            },
            "one per cell_rc_soc point",
        ),
        (
            {
                "battery.cell_rc_soc": (0.2, 1.0),
                "battery.cell_r1_ohm": 1e-3,
                "battery.cell_c1_f": 1e4,
            },
            "span 0 to 1",
        ),
        ({"battery.cell_r1_ohm": "x", "battery.cell_c1_f": 1e4}, "a number or a list"),
    ],
)
def test_bad_rc_tables_are_named(changes, message):
    base = evplan.load_vehicle("nissan_leaf_30kwh")
    with pytest.raises(InputError, match=message):
        base.replace(**changes)


def test_cli_simulate_forward(tmp_path):
    out = tmp_path / "fwd"
    assert (
        main(["simulate", "--forward", "--vehicle", RC, "--cycle", "udds", "--out", str(out)]) == 0
    )
    assert (out / "timeseries.csv").exists()


@pytest.mark.slow
def test_replan_carries_the_polarisation_in_plant_and_horizon(rc):
    """The closed loop's plant steps (SOC, u1, u2) like evplan.simulate of its trace, and
    undisturbed it reproduces the plan (as for R-int, tests/test_ocp_replan.py)."""
    from evplan.ocp.replan import replan
    from evplan.routes import load_route

    res = replan(rc, load_route("three_lights"), 300.0)
    assert res.success and res.summary()["replans_failed"] == 0
    assert res.plant_soc_drop == pytest.approx(res.simulation.summary["soc_drop"], rel=1e-9)
    assert abs(res.energy_gap_percent) < 0.5
    assert np.abs(res.simulation.timeseries.polarization_voltage_v).max() > 0.1


@pytest.mark.slow
def test_the_ocp_carries_the_polarisation_like_the_simulator(rc):
    from evplan.ocp import optimize
    from evplan.routes import load_route

    route = load_route("hilly_commute")
    res = optimize(rc, route=route, trip_time_s=600.0)
    base = optimize(evplan.load_vehicle("nissan_leaf_30kwh"), route=route, trip_time_s=600.0)
    assert res.success and base.success
    assert abs(res.mismatch_percent) < 0.5  # the OCP's u1, u2 are the simulator's
    assert np.abs(res.simulation.timeseries.polarization_voltage_v).max() > 0.1
    # same car, same 10-s resistance: the optimum hardly moves (docs/battery_models.md)
    assert res.resimulated_soc_drop == pytest.approx(base.resimulated_soc_drop, rel=0.01)
