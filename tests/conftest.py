"""Shared fixtures. Every fixture parameter has a distinct value so that a mix-up of two
parameters in the code cannot be hidden by equal numbers."""

from __future__ import annotations

import os

import numpy as np
import pytest

from evplan.cycles import DriveCycle
from evplan.model import vehicle_from_dict

#: Every PDF a test writes is checked page by page (evplan.reports.layout): a clipped,
#: covered or tiny text fails the test that made the report.
os.environ["EVPLAN_LAYOUT_CHECK"] = "1"

FLAT_OCV = [3.7, 3.7]


def vehicle_dict(**overrides) -> dict:
    """A test vehicle as a dict; ``overrides`` maps ``"section.key"`` to values."""
    d = {
        "meta": {"name": "test_vehicle", "description": "distinct-valued test vehicle"},
        "body": {
            "mass_kg": 1234.5,
            "drag_coefficient": 0.291,
            "frontal_area_m2": 2.17,
            "rolling_resistance_coefficient": 0.0097,
            "wheel_radius_m": 0.3123,
            "wheel_inertia_kgm2": 2.9,
        },
        "environment": {"air_density_kgpm3": 1.187, "gravity_mps2": 9.8066},
        "driveline": {
            "gear_ratio": 7.31,
            "final_drive_ratio": 1.13,
            "transmission_efficiency": 0.953,
            "regen_gain": 1.0,
        },
        "motor": {
            "peak_torque_nm": 271.0,
            "peak_power_w": 83000.0,
            "max_speed_rpm": 11200.0,
            "rotor_inertia_kgm2": 0.047,
            "copper_loss_coefficient_w_per_nm2": 0.061,
            "iron_loss_coefficient_w_per_radps": 0.77,
            "windage_loss_coefficient_w_per_radps3": 3.3e-7,
            "loss_scale": 1.0,
        },
        "battery": {
            "cells_in_series": 97,
            "cells_in_parallel": 3,
            "cell_capacity_ah": 23.3,
            "cell_resistance_ohm": 0.00213,
            "cell_ocv_soc": [0.0, 0.5, 1.0],
            "cell_ocv_v": [3.41, 3.72, 4.11],
            "charge_efficiency": 0.981,
            "discharge_efficiency": 0.993,
            "max_discharge_power_w": 95000.0,
            "max_charge_power_w": 61000.0,
            "initial_soc": 0.9,
        },
        "auxiliaries": {"power_w": 333.0},
    }
    for key, value in overrides.items():
        sec, name = key.split(".")
        d[sec][name] = value
    return d


def make_vehicle(**overrides):
    return vehicle_from_dict(vehicle_dict(**overrides), source="test")


@pytest.fixture
def vehicle():
    return make_vehicle()


def constant_cycle(speed_mps: float, duration_s: float, dt_s: float = 1.0, **kw) -> DriveCycle:
    t = np.arange(0.0, duration_s + dt_s / 2, dt_s)
    return DriveCycle(name="constant", time_s=t, speed_mps=np.full(t.size, speed_mps), **kw)


def pdf_pages(path) -> list[str]:
    """The text of every page of a PDF (pypdf's extraction), to test reports by content."""
    from pypdf import PdfReader

    return [page.extract_text() or "" for page in PdfReader(str(path)).pages]


def random_point(nlp, rng) -> np.ndarray:
    """A random point of a trip NLP inside its bounds (at most 30 above the lower one);
    an unbounded variable (a position) within 15 of the guess."""
    lo = np.where(np.isfinite(nlp.lbx), nlp.lbx, nlp.x0 - 15)
    hi = np.where(np.isfinite(nlp.ubx), nlp.ubx, nlp.x0 + 15)
    return lo + (np.minimum(hi, lo + 30) - lo) * rng.uniform(0.05, 0.95, lo.size)
