"""Routes: road data for planning (speed limits, stop signs, traffic lights, chargers,
elevation),
read from route TOML or derived from a logged trip; where a drive passes the lights.

numpy only: the smooth CasADi forms the optimiser needs live in :mod:`evplan.ocp.road`.
"""

from evplan.routes.logged import is_log, load_logged_route, read_speed_limits, route_from_log
from evplan.routes.route import (
    Charger,
    Route,
    TrafficLight,
    available_routes,
    load_route,
    read_route_text,
)
from evplan.routes.signals import crossings

__all__ = [
    "Charger",
    "Route",
    "TrafficLight",
    "available_routes",
    "crossings",
    "is_log",
    "load_logged_route",
    "load_route",
    "read_route_text",
    "read_speed_limits",
    "route_from_log",
]
