"""``evplan optimize``: the least-SOC drive of a cycle, a route (with its traffic lights) or
a logged trip; the same call as :func:`evplan.optimize`."""

from __future__ import annotations

from evplan.cli import common

#: The commands this module adds, with their one-line help (``evplan --help`` lists them
#: without importing what the commands need).
HELP = {
    "optimize": "eco-driving: the speed profile with the smallest SOC drop",
}


def add_parsers(sub) -> None:
    from evplan.ocp import optimize_lights

    opt = sub.add_parser(
        "optimize",
        help=HELP["optimize"],
        description="Find the speed profile with the smallest SOC drop for a cycle "
        "(same-schedule: every micro-trip keeps distance and duration; same-stops: stops and "
        "dwell times stay, total time at most --trip-time-s), a route file (through its "
        "traffic lights) or a logged trip.",
    )
    opt.add_argument("--vehicle", required=True, help="packaged vehicle name or TOML path")
    opt.add_argument("--cycle", help="packaged cycle name or CSV path")
    opt.add_argument(
        "--route",
        help="packaged route name, route TOML path, or a GPX/CSV log of a trip (its stops, "
        "dwell times and grade; trip time default: the logged one)",
    )
    opt.add_argument(
        "--speed-limits",
        help="with a logged --route: CSV of posted limits (start_m, end_m, limit_kmh); "
        "default: a speed_limit_kmh column of the log, else each stretch's top logged "
        "speed rounded up to 10 km/h",
    )
    opt.add_argument(
        "--mode",
        choices=["same-schedule", "same-stops"],
        help="for --cycle (default: same-schedule)",
    )
    opt.add_argument(
        "--trip-time-s",
        type=common.TRIP_TIME_S,
        help="trip-time limit [s] (same-stops default: the cycle's duration; a logged "
        "--route: the logged time; needed for other routes)",
    )
    lights = common.defaults(optimize_lights)
    opt.add_argument(
        "--margin-s",
        type=common.number_type(lo=0.0, hi=59.0),
        help="routes with traffic lights: pass this far inside every green window [s] "
        f"(default: {lights['margin_s']:g})",
    )
    opt.add_argument(
        "--window-search",
        choices=("bound", "nearest"),
        help="routes with traffic lights: how the green windows are chosen: 'bound', a "
        "best-first branch and bound that proves its choice the best; 'nearest', the "
        f"sequences nearest the lights-blind optimum (default: {lights['window_search']})",
    )
    opt.add_argument(
        "--max-sequences",
        type=common.number_type(lo=1, hi=200, integer=True),
        help="routes with traffic lights, --window-search nearest: solve every "
        "green-window sequence up to this count, else the nearest ones "
        f"(default: {lights['max_sequences']})",
    )
    common.add_ocp_options(opt)
    common.add_precondition_options(opt)
    opt.set_defaults(func=run)


def run(args) -> int:
    from evplan.errors import InputError
    from evplan.ocp import LightsResult, OcpResult, optimize
    from evplan.ocp.inputs import as_route, as_vehicle

    if (args.cycle is None) == (args.route is None):
        raise InputError("give exactly one of --cycle or --route")
    vehicle = as_vehicle(args.vehicle)
    route = as_route(args.route, args.speed_limits) if args.route else None
    lights = route is not None and bool(route.lights)
    for flag, value in (
        ("--margin-s", args.margin_s),
        ("--max-sequences", args.max_sequences),
        ("--window-search", args.window_search),
    ):
        if value is not None and not lights:
            raise InputError(f"{flag} applies to a --route with traffic lights")
    if args.max_sequences is not None and args.window_search != "nearest":
        raise InputError(
            "--max-sequences applies to --window-search nearest (the default branch and "
            "bound solves what it needs)"
        )
    if route is not None and route.lights:
        from evplan.reports.lights import write_lights_report

        out = common.plan_outputs(args, LightsResult, "traffic_lights.pdf")
        what = f"{route.name} ({len(route.lights)} traffic lights)"
        name, writer = "traffic_lights.pdf", write_lights_report
    else:
        from evplan.reports.eco import write_eco_report

        out = common.plan_outputs(args, OcpResult, "eco_driving.pdf")
        what = route.name if route is not None else f"{args.cycle} ({args.mode or 'same-schedule'})"
        name, writer = "eco_driving.pdf", lambda res, p: write_eco_report(res, p, route=route)
    if route is not None and route.logged is not None:
        common.say(args)(f"{route.name}: {route.description}")
    common.say(args)(f"optimising {what} for {vehicle.name}")
    res = optimize(
        vehicle,
        cycle=args.cycle,
        route=route,
        mode=args.mode,
        trip_time_s=args.trip_time_s,
        comfort=common.comfort(args),
        solver=args.solver,
        **{
            k: v
            for k, v in (
                ("margin_s", args.margin_s),
                ("max_sequences", args.max_sequences),
                ("window_search", args.window_search),
            )
            if v is not None
        },
        progress=common.say(args),
        **common.weather_arguments(args),
    )
    return common.deliver(out, res, (name, lambda p: writer(res, p)))
