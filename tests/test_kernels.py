"""The compiled-kernel layer: both paths give the same numbers, the cache is atomic and
keyed, and a machine without a (working) compiler runs interpreted and says so."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest

import evplan
from evplan import kernels
from evplan.errors import EvplanWarning
from evplan.model.simulate import cycle_evaluator, evaluate

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")
NEEDS_CC = pytest.mark.skipif(kernels.kernel_path() != "compiled", reason="no C compiler")


@NEEDS_CC
def test_compiled_and_interpreted_simulations_agree(monkeypatch):
    cyc = evplan.load_cycle("wltc_class3b")
    fast = evplan.simulate(LEAF, cyc)
    monkeypatch.setenv("EVPLAN_KERNELS", "interpreted")
    slow = evplan.simulate(LEAF, cyc)
    assert fast.summary["kernels"] == "compiled" and slow.summary["kernels"] == "interpreted"
    a, b = fast.timeseries, slow.timeseries
    assert list(a.columns) == list(b.columns)
    np.testing.assert_allclose(a.to_numpy(float), b.to_numpy(float), rtol=1e-12, atol=1e-9)
    assert fast.summary["soc_drop"] == pytest.approx(slow.summary["soc_drop"], rel=1e-12)


@NEEDS_CC
def test_compiled_and_interpreted_batches_agree(monkeypatch):
    cyc = evplan.load_cycle("us06")
    variants = {
        "body.mass_kg": np.linspace(1200, 2200, 7),
        "auxiliaries.power_w": np.arange(7.0) * 200,
    }
    fast = evplan.simulate_batch(LEAF, cyc, variants)
    monkeypatch.setenv("EVPLAN_KERNELS", "interpreted")
    slow = evplan.simulate_batch(LEAF, cyc, variants)
    num = fast.select_dtypes("number").columns
    np.testing.assert_allclose(fast[num].to_numpy(float), slow[num].to_numpy(float), rtol=1e-11)


def test_no_compiler_runs_interpreted_and_says_so(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert kernels.kernel_path() == "interpreted"
    res = evplan.simulate(LEAF, evplan.load_cycle("hwfet"))
    assert res.summary["kernels"] == "interpreted"
    assert 0 < res.summary["soc_drop"] < 0.2


@NEEDS_CC
def test_a_failing_compiler_falls_back_with_a_warning(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "false")  # a "compiler" that always fails
    monkeypatch.setenv("EVPLAN_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x", 2)
    f = ca.Function("kernel_test_fail", [x], [ca.sin(x) * 3.25])
    with pytest.warns(EvplanWarning, match="running it interpreted"):
        (g,), path = kernels.compiled("failing", [f])
    assert path == "interpreted" and g is f
    assert not list(tmp_path.rglob("*.so"))  # nothing half-written left behind
    assert not [p for p in tmp_path.rglob("*") if p.name.startswith(".build-")]


@NEEDS_CC
def test_the_cache_is_keyed_by_source_and_reused(monkeypatch, tmp_path):
    monkeypatch.setenv("EVPLAN_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x", 3)
    f1 = ca.Function("kernel_test_a", [x], [x**2 + 1.5])
    f2 = ca.Function("kernel_test_a", [x], [x**2 + 2.5])  # same name, other source
    (g1,), path = kernels.compiled("cachetest", [f1])
    assert path == "compiled"
    libs = sorted(tmp_path.rglob("cachetest-*.so"))
    assert len(libs) == 1 and kernels.cache_dir() == libs[0].parent
    stamp = libs[0].stat().st_mtime_ns
    kernels._LOADED.clear()  # a new process: loads from disk, does not rebuild
    (g1b,), _ = kernels.compiled("cachetest", [f1])
    assert libs[0].stat().st_mtime_ns == stamp
    (g2,), _ = kernels.compiled("cachetest", [f2])
    assert len(sorted(tmp_path.rglob("cachetest-*.so"))) == 2
    v = np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(np.asarray(g1(v)).ravel(), v**2 + 1.5)
    np.testing.assert_allclose(np.asarray(g1b(v)).ravel(), v**2 + 1.5)
    np.testing.assert_allclose(np.asarray(g2(v)).ravel(), v**2 + 2.5)


def test_long_traces_run_in_pieces_with_the_soc_carried():
    """A trace longer than one kernel call sequence equals the concatenation of its parts."""
    u = evplan.load_cycle("udds")
    long = u.repeat(14)  # about 19 000 intervals: more than one piece
    ev = cycle_evaluator(LEAF)
    assert long.n_samples - 1 > 64 * ev.chunk
    res = evplan.simulate(LEAF, long)
    # the same SOC path by chaining the single-cycle run 14 times
    soc = LEAF.battery.initial_soc
    for _ in range(14):
        soc = evplan.simulate(LEAF, u, initial_soc=soc).summary["final_soc"]
    assert res.summary["final_soc"] == pytest.approx(soc, rel=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, nc, U = ev.inputs(u)
        _, s, _ = evaluate(ev.function(nc), 1.0, U, LEAF.parameter_vector())
    assert s.shape == (1, nc * ev.chunk)
