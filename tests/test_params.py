"""Vehicle parameters: loading, validation, provenance, the parameter vector."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import make_vehicle, vehicle_dict

from evplan.cli import main
from evplan.errors import InputError
from evplan.model import (
    PARAMETER_NAMES,
    available_vehicles,
    load_vehicle,
    vehicle_from_dict,
    vehicle_from_toml,
    vehicle_to_toml,
)
from evplan.model.params import _SECTIONS, thermal_name
from evplan.units import rpm_to_radps


@pytest.mark.parametrize("name", available_vehicles())
def test_packaged_vehicle_loads_and_every_number_has_a_source(name):
    v = load_vehicle(name)
    sources = v.meta["sources"]
    for sec in _SECTIONS:
        if getattr(v, sec) is None:
            continue  # an optional table not given (the thermal model)
        for f in dataclasses.fields(getattr(v, sec)):
            if f.name.startswith("map_") or getattr(getattr(v, sec), f.name) in ((), None):
                continue  # numerical settings of the lookup table, or no numbers at all
            if thermal_name(f"{sec}.{f.name}") and not v.thermal:
                continue  # read by the thermal model only
            assert f"{sec}.{f.name}" in sources, f"{name}: no source for {sec}.{f.name}"
    if v.charging is not None:  # the optional [charging] table: every key sourced too
        for f in dataclasses.fields(v.charging):
            assert f"charging.{f.name}" in sources, f"{name}: no source for charging.{f.name}"
    for key in sources:  # every source names a real parameter
        sec, _, field = key.partition(".")
        if sec == "charging":
            assert v.charging is not None and hasattr(v.charging, field), key
        else:
            v.get(key)


def test_packaged_leaf_matches_its_published_specification():
    """Figures computed from the file's numbers against Nissan's published ones."""
    v = load_vehicle("nissan_leaf_30kwh")
    assert v.battery.nominal_energy_wh == pytest.approx(30_000, rel=0.05)  # "30 kWh"
    nominal_v = v.battery.cells_in_series * float(np.mean(v.battery.cell_ocv_v))
    assert nominal_v == pytest.approx(360, rel=0.06)  # 360 V nominal pack
    # top speed of the motor at the wheels: about 150 km/h (published 144-150 km/h)
    ratio = v.driveline.gear_ratio * v.driveline.final_drive_ratio
    top_kmh = rpm_to_radps(v.motor.max_speed_rpm) / ratio * v.body.wheel_radius_m * 3.6
    assert 140 <= top_kmh <= 160


def test_unknown_key_suggests_closest():
    d = vehicle_dict()
    d["body"]["mass_kgg"] = d["body"].pop("mass_kg")
    with pytest.raises(
        InputError, match=r"unknown key in \[body\] 'mass_kgg'\. Did you mean 'mass_kg'"
    ):
        vehicle_from_dict(d)
    d = vehicle_dict()
    d["motr"] = d.pop("motor")
    with pytest.raises(InputError, match="Did you mean 'motor'"):
        vehicle_from_dict(d)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("body.mass_kg", -5.0, "outside its physical range (0, 60000]"),
        ("driveline.transmission_efficiency", 1.2, "outside its physical range [0.5, 1]"),
        ("battery.cell_capacity_ah", 0.0, "outside its physical range (0, 500]"),
        ("battery.charge_efficiency", 1.01, "outside"),
        ("body.drag_coefficient", math.nan, "outside"),
        ("motor.peak_power_w", "lots", "must be a number"),
        ("motor.map_method", "cubic", "must be one of"),
        ("battery.cell_ocv_v", [4.1, 3.5, 3.7], "non-decreasing"),
        ("battery.cell_ocv_soc", [0.0, 0.5, 0.9], "span 0 to 1"),
    ],
)
def test_out_of_range_values_are_errors(key, value, message):
    with pytest.raises(InputError) as exc:
        make_vehicle(**{key: value})
    assert message in str(exc.value)
    assert key.split(".")[1] in str(exc.value)


def test_missing_key_and_table():
    d = vehicle_dict()
    del d["battery"]["cell_capacity_ah"]
    with pytest.raises(InputError, match="missing cell_capacity_ah"):
        vehicle_from_dict(d)
    d = vehicle_dict()
    del d["motor"]
    with pytest.raises(InputError, match="missing \\[motor\\]"):
        vehicle_from_dict(d)
    with pytest.raises(InputError, match="not valid TOML"):
        vehicle_from_toml("[body\nmass_kg = 1", source="x.toml")


def test_toml_round_trip():
    v = load_vehicle("nissan_leaf_30kwh")
    w = vehicle_from_toml(vehicle_to_toml(v))
    assert w == v
    assert w.meta["sources"] == v.meta["sources"]


def test_parameter_vector_maps_each_name_to_its_own_value(vehicle):
    p = vehicle.parameter_vector()
    assert len(p) == len(PARAMETER_NAMES)
    for i, name in enumerate(PARAMETER_NAMES):
        expected = vehicle.get(name)
        if name == "motor.max_speed_rpm":
            expected *= 2 * math.pi / 60
        assert p[i] == pytest.approx(expected, rel=1e-15), name
    # the fixture has distinct values, so no two entries coincide by accident (the thermal
    # tables it does not have take their defaults)
    read = set(vehicle.variable_parameters())
    nonunit = [x for x, n in zip(p, PARAMETER_NAMES, strict=True) if x != 1.0 and n in read]
    assert len(set(nonunit)) == len(nonunit)


def test_replace_changes_only_the_named_parameter(vehicle):
    w = vehicle.replace(**{"body.mass_kg": 1500.0})
    assert w.body.mass_kg == 1500.0 and vehicle.body.mass_kg == 1234.5
    assert w.battery == vehicle.battery
    with pytest.raises(InputError, match="Did you mean 'mass_kg'"):
        vehicle.replace(**{"body.mass": 1.0})


def test_load_vehicle_by_path_and_bad_name(tmp_path):
    p = tmp_path / "car.toml"
    p.write_text(vehicle_to_toml(load_vehicle("nissan_leaf_30kwh")), encoding="utf-8")
    assert load_vehicle(str(p)).name == "nissan_leaf_30kwh"
    with pytest.raises(InputError, match="Did you mean 'nissan_leaf_30kwh'"):
        load_vehicle("nissan_leaf")
    with pytest.raises(InputError, match="no such file"):
        load_vehicle(str(tmp_path / "missing.toml"))


def _toml(tmp_path, text, name="v.toml", encoding="utf-8"):
    p = tmp_path / name
    p.write_bytes(text.encode(encoding))
    return str(p)


def _leaf_text():
    from importlib import resources

    return (
        resources.files("evplan.model") / "data" / "vehicles" / "nissan_leaf_30kwh.toml"
    ).read_text()


@pytest.mark.parametrize(
    ("edit", "encoding", "match"),
    [
        (lambda s: s.replace("Nissan", "Nißan"), "latin-1", "not UTF-8"),
        (lambda s: s.replace("3.30, 3.45", '"3.30", 3.45'), "utf-8", r"cell_ocv_v\[0\]"),
        (
            lambda s: s.replace("loss_scale = 1.0", "loss_scale = 1.0\nmap_torque_points = 2.5"),
            "utf-8",
            "whole number",
        ),
        (lambda s: s.replace("min_soc = 0.0", "min_soc = 1.0"), "utf-8", "must be below max_soc"),
    ],
)
def test_bad_vehicle_files_give_one_line_errors(tmp_path, capsys, edit, encoding, match):
    path = _toml(tmp_path, edit(_leaf_text()), encoding=encoding)
    code = main(["simulate", "--vehicle", path, "--cycle", "udds"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert err.startswith("evplan: error:")
    assert path in err
    assert __import__("re").search(match, err)
