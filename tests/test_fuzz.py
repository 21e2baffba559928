"""Property-based tests: readers take any input to a valid object or an InputError, and the
model keeps its invariants (SOC within limits, energy audit closes, batch == single)."""

from __future__ import annotations

import warnings
from importlib import resources

import numpy as np
import pytest
from conftest import vehicle_dict
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import evplan
from evplan.cycles import DriveCycle, read_csv
from evplan.errors import EvplanWarning, InputError
from evplan.model import Vehicle, vehicle_from_dict, vehicle_from_toml
from evplan.model.simulate import AUDIT_PARTS
from evplan.routes import Route, read_route_text

FUZZ = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

_CSV_ATOMS = st.sampled_from(
    [
        "time_s",
        "speed_mps",
        "speed_kmh",
        "grade",
        "elevation_m",
        "wind_speed_mps",
        "Time (s)",
        "Speed (mph)",
        ",",
        "\n",
        "\r\n",
        "0",
        "1",
        "-1",
        "1e400",
        "nan",
        "3.5",
        '"',
        "\x00",
        "\ufeff",
        " ",
        "abc",
        "250",
        "99999",
    ]
)


def _accepts(fn, *args):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EvplanWarning)
        try:
            return fn(*args)
        except InputError:
            return None


@FUZZ
@given(st.one_of(st.binary(max_size=400), st.lists(_CSV_ATOMS, max_size=80).map("".join)))
def test_cycle_reader_gives_a_cycle_or_an_input_error(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("csv") / "c.csv"
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8", "surrogatepass"))
    cyc = _accepts(read_csv, path)
    if cyc is not None:
        assert isinstance(cyc, DriveCycle)
        assert np.all(np.isfinite(cyc.interval_grade)) and np.all(cyc.speed_mps >= 0)


_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.booleans(),
    st.text(max_size=5),
    st.lists(st.floats(-10, 10), max_size=4),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@FUZZ
@given(st.lists(st.tuples(st.integers(0, 200), _VALUES), min_size=1, max_size=4))
def test_vehicle_from_mutated_dict_is_valid_or_an_input_error(changes):
    d = vehicle_dict()
    keys = [(sec, k) for sec, table in d.items() if sec != "meta" for k in table]
    for i, value in changes:
        sec, k = keys[i % len(keys)]
        d[sec][k] = value
    veh = _accepts(vehicle_from_dict, d)
    if veh is not None:
        assert isinstance(veh, Vehicle)
        assert np.all(np.isfinite(veh.parameter_vector()))


@FUZZ
@given(st.binary(max_size=300))
def test_vehicle_toml_from_any_bytes(data):
    veh = _accepts(vehicle_from_toml, data.decode("utf-8", "replace"))
    assert veh is None or isinstance(veh, Vehicle)


_ROUTE = (resources.files("evplan.routes") / "data" / "hilly_commute.toml").read_text()


@FUZZ
@given(
    st.integers(0, 10**6),
    st.sampled_from(["", "x", "-1", "1e9", "[1, 2]", "{a = 1}", '"s"', "nan", "0", "[]", "[[1]]"]),
)
def test_route_reader_on_mutated_files(pos, token):
    lines = _ROUTE.splitlines()
    i = pos % len(lines)
    line = lines[i]
    if "=" in line:
        key = line.split("=", 1)[0]
        lines[i] = f"{key}= {token}"
    else:
        lines.insert(i, token)
    route = _accepts(read_route_text, "\n".join(lines), "r.toml")
    assert route is None or isinstance(route, Route)


@FUZZ
@given(st.binary(max_size=300))
def test_route_reader_on_any_bytes(data):
    route = _accepts(read_route_text, data.decode("utf-8", "replace"), "r.toml")
    assert route is None or isinstance(route, Route)


# ---------------------------------------------------------------- invariants
@st.composite
def _cases(draw):
    mass = draw(st.floats(700, 3500))
    cap = draw(st.floats(0.3, 60))
    soc0 = draw(st.floats(0.05, 1.0))
    max_soc = draw(st.floats(soc0, 1.0))
    min_soc = draw(st.floats(0.0, soc0))
    if not min_soc < max_soc:
        min_soc, max_soc = 0.0, 1.0
    n = draw(st.integers(5, 60))
    acc = np.array(draw(st.lists(st.floats(-2.5, 2.5), min_size=n - 1, max_size=n - 1)))
    v = np.clip(np.concatenate([[0.0], np.cumsum(acc * 2.0)]), 0.0, 30.0)
    v *= np.minimum(1.0, (n - 1 - np.arange(n)) / 3.0)  # back to rest at the end
    slope = np.array(draw(st.lists(st.floats(-0.15, 0.15), min_size=n - 1, max_size=n - 1)))
    ds = 0.5 * (v[1:] + v[:-1]) * 2.0
    jump = np.where(ds > 0, 0.0, draw(st.floats(-2, 2)))  # elevation drift while standing
    z = 100 + np.concatenate([[0.0], np.cumsum(slope * ds + jump)])
    return mass, cap, soc0, min_soc, max_soc, v, z


@settings(max_examples=40, deadline=None)
@given(_cases())
def test_model_invariants_on_random_vehicles_and_roads(case):
    mass, cap, soc0, min_soc, max_soc, v, z = case
    veh = vehicle_from_dict(
        vehicle_dict(
            **{
                "body.mass_kg": mass,
                "battery.cell_capacity_ah": cap,
                "battery.initial_soc": soc0,
                "battery.min_soc": min_soc,
                "battery.max_soc": max_soc,
            }
        )
    )
    t = np.arange(v.size, dtype=float) * 2.0
    # slopes of at most 15 % are valid roads and this battery can always deliver the power:
    # every generated case reaches the assertions
    cyc = DriveCycle(name="fuzz", time_s=t, speed_mps=v, elevation_m=z)
    res = evplan.simulate(veh, cyc)
    soc = res.timeseries["soc"]
    assert soc.min() >= min_soc - 1e-12
    assert soc.max() <= max_soc + 1e-12
    audit = res.audit
    scale = sum(
        abs(audit[k])
        for k in (
            "aero_wh",
            "rolling_wh",
            "grade_wh",
            "inertia_wh",
            "auxiliaries_wh",
            "battery_loss_wh",
        )
    )
    parts = sum(audit[k] for k in AUDIT_PARTS)
    assert parts == pytest.approx(audit["battery_internal_wh"], abs=1e-9 * max(scale, 1e-9))
    k = len(res.timeseries) - 1
    # grade work = m g Δz over the moving intervals (changes at rest do not count)
    moving = cyc.interval_speed_mps[:k] > 0
    dz_moving = np.sum(np.diff(cyc.elevation_m[: k + 1])[moving])
    assert audit["grade_wh"] * 3600 == pytest.approx(mass * 9.8066 * dz_moving, abs=1e-6)
    batch = evplan.simulate_batch(veh, cyc, {"body.mass_kg": [mass]})
    assert batch["final_soc"].iloc[0] == pytest.approx(res.summary["final_soc"], rel=1e-12)
    assert bool(batch["depleted"].iloc[0]) == res.summary["depleted"]
