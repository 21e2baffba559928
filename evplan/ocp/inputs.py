"""Inputs of the planning jobs given as objects or as names and paths (the loaders' one
rule, :func:`evplan.io.is_path`), checked with an :class:`~evplan.errors.InputError` that
names the argument."""

from __future__ import annotations

from pathlib import Path

from evplan.cycles import DriveCycle, load_cycle
from evplan.errors import InputError
from evplan.model.params import Vehicle, load_vehicle
from evplan.ocp.trip import Comfort
from evplan.routes import Route, is_log, load_logged_route, load_route


def as_vehicle(vehicle: Vehicle | str | Path) -> Vehicle:
    """A :class:`Vehicle`, or one loaded by name or path."""
    if isinstance(vehicle, Vehicle):
        return vehicle
    if isinstance(vehicle, str | Path):
        return load_vehicle(vehicle)
    raise InputError(
        f"must be an evplan Vehicle, a packaged name or a TOML path, got {type(vehicle).__name__}",
        source="vehicle",
    )


def as_cycle(cycle: DriveCycle | str | Path) -> DriveCycle:
    """A :class:`DriveCycle`, or one loaded by name or path."""
    if isinstance(cycle, DriveCycle):
        return cycle
    if isinstance(cycle, str | Path):
        return load_cycle(cycle)
    raise InputError(
        f"must be an evplan DriveCycle, a packaged name or a CSV path, got {type(cycle).__name__}",
        source="cycle",
    )


def as_route(route: Route | str | Path, speed_limits: str | Path | None = None) -> Route:
    """A :class:`Route`: given, loaded by name or TOML path, or derived from a logged trip
    (a ``.gpx``/``.csv`` path, with an optional speed-limit table)."""
    if speed_limits is not None and not (isinstance(route, str | Path) and is_log(route)):
        raise InputError(
            "a speed-limit table applies to a route given as a GPX or CSV log",
            source="speed_limits",
        )
    if isinstance(route, Route):
        return route
    if isinstance(route, str | Path):
        if is_log(route):
            return load_logged_route(route, speed_limits=speed_limits)
        return load_route(route)
    raise InputError(
        f"must be an evplan Route, a packaged name, a route TOML path or a GPX/CSV log, got "
        f"{type(route).__name__}",
        source="route",
    )


def check_comfort(comfort: Comfort) -> Comfort:
    """``comfort`` if it is a :class:`Comfort`."""
    if not isinstance(comfort, Comfort):
        raise InputError(
            f"must be an evplan.ocp.Comfort, got {type(comfort).__name__}", source="comfort"
        )
    return comfort
