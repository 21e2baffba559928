"""The drivers a plan is compared with (:mod:`evplan.driving.rules`)."""

from __future__ import annotations

import numpy as np
import pytest

from evplan.driving.rules import (
    REFERENCE_ACCELERATION_MPS2,
    REFERENCE_DECELERATION_MPS2,
    reference_drive,
)
from evplan.routes import load_route


def test_route_reference_drive_matches_the_kinematic_closed_form(tmp_path):
    """One limit v, accelerate at a from rest, brake at b to rest, a stop sign in the
    middle held for its dwell: each half lasts ``D/v + v/(2a) + v/(2b)`` (the
    trapezoidal timing is exact at constant acceleration; only the four 1-m cells where
    a ramp meets the cruise are not, 7.5e-5 s in all), and the profile is the closed
    form ``min(v, √(2 a s), √(2 b (D - s)))`` at every metre."""
    a, b = REFERENCE_ACCELERATION_MPS2, REFERENCE_DECELERATION_MPS2
    path = tmp_path / "two_halves.toml"
    path.write_text(
        '[route]\nname = "two_halves"\nlength_m = 4000.0\ndefault_speed_limit_kmh = 72.0\n'
        "[[stop]]\nposition_m = 1800.0\ndwell_s = 12.0\n"
    )
    ref = reference_drive(load_route(path))
    v = 20.0
    halves = [1800.0, 2200.0]
    expected = sum(d / v + v / (2 * a) + v / (2 * b) for d in halves) + 12.0
    assert ref.duration_s == pytest.approx(expected, abs=1e-3)
    s = np.round(ref.distance_m, 6)  # the 1-m grid (the cumulated distance has round-off)
    d_left = np.where(s <= 1800.0, 1800.0 - s, 4000.0 - s)
    d_done = np.where(s <= 1800.0, s, s - 1800.0)
    closed = np.minimum(v, np.minimum(np.sqrt(2 * a * d_done), np.sqrt(2 * b * d_left)))
    np.testing.assert_allclose(ref.speed_mps, closed, atol=1e-9)
