"""Pareto fronts (evplan.ocp.pareto): monotone in the trip time, above the physical bounds."""

from __future__ import annotations

import itertools

import pytest

import evplan
from evplan.cycles import DriveCycle
from evplan.ocp import pareto_front

LEAF = evplan.load_vehicle("nissan_leaf_30kwh")


def _rezero(c: DriveCycle) -> DriveCycle:
    return DriveCycle(name=c.name, time_s=c.time_s - c.time_s[0], speed_mps=c.speed_mps)


@pytest.mark.slow
def test_pareto_front_is_monotone_and_above_bounds():
    ece = _rezero(evplan.load_cycle("nedc").microtrips()[2])
    front = pareto_front(LEAF, ece, [55, 60, 70, 85, 100])
    drops = [r.predicted_soc_drop for r in front]
    assert all(r.success for r in front)
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(drops))
    for r in front:
        assert r.predicted_soc_drop > r.bounds["same_stops_soc_drop"]
        assert r.duration_s <= r.trip_time_limit_s + 1e-6


def test_a_front_point_from_its_stretched_neighbour_is_the_cold_optimum():
    """Each point after the first starts from its neighbour's optimum stretched to its
    own limit: it must reach the optimum a cold solve at that limit reaches (1e-6)."""
    ece = _rezero(evplan.load_cycle("nedc").microtrips()[2])
    front = pareto_front(LEAF, ece, [60, 75])
    assert "previous solution" in front[0].initial_guess  # warm, from the 75-s point
    for r in front:
        cold = evplan.optimize(LEAF, cycle=ece, mode="same-stops", trip_time_s=r.trip_time_limit_s)
        assert r.success and cold.success
        assert r.predicted_soc_drop == pytest.approx(cold.predicted_soc_drop, rel=1e-6)
