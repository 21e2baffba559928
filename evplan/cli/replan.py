"""``evplan replan``: a route driven in closed loop, a moving horizon re-solved every step;
the same call as :func:`evplan.replan`."""

from __future__ import annotations

from evplan.cli import common

#: The commands this module adds, with their one-line help (``evplan --help`` lists them
#: without importing what the commands need).
HELP = {
    "replan": "receding-horizon replanning along a route, with optional disturbances",
}


def add_parsers(sub) -> None:
    from evplan.ocp.replan import replan

    rp = sub.add_parser(
        "replan",
        help=HELP["replan"],
        description="Plan the whole route (through its traffic lights), then drive it in "
        "closed loop: every --step-s re-solve a --horizon-s horizon from the measured state "
        "(terminal condition on the full plan), apply its first step to the plant, repeat; "
        "re-solve the rest of the trip when the vehicle falls off the plan; with disturbances, "
        "compare against the hindsight optimum. "
        "Writes closed_loop.csv (state, command and solve time per step), timeseries.csv, "
        "summary.json and replan.pdf.",
    )
    rp.add_argument(
        "--vehicle",
        default="nissan_leaf_30kwh",
        help="packaged vehicle name or TOML path (default: %(default)s)",
    )
    rp.add_argument("--route", required=True, help="packaged route name or route TOML path")
    rp.add_argument(
        "--trip-time-s", type=common.TRIP_TIME_S, required=True, help="trip-time limit [s]"
    )
    rdef = common.defaults(replan)
    rp.add_argument(
        "--horizon-s",
        type=common.number_type(lo=0.0, lo_open=True, hi=3600.0),
        default=rdef["horizon_s"],
        help="length of the moving horizon [s] (default: %(default)s)",
    )
    rp.add_argument(
        "--step-s",
        type=common.number_type(lo=0.05, hi=10.0),
        default=rdef["step_s"],
        help="replanning period and horizon interval [s]; the plan ends inside the limit by "
        "what this grid can cost at stop signs and the end (default: %(default)s)",
    )
    rp.add_argument(
        "--margin-s",
        type=common.number_type(lo=0.0, hi=59.0),
        default=rdef["margin_s"],
        help="the plan passes this far inside every green window [s] (default: %(default)s)",
    )
    rp.add_argument(
        "--gust",
        action="append",
        metavar="START_S,END_S,WIND_MPS",
        help="head-wind gust unknown to the planner (repeatable)",
    )
    rp.add_argument(
        "--lead",
        action="append",
        metavar="START_S,END_S,SPEED_KMH",
        help="a slower vehicle ahead caps the speed (repeatable)",
    )
    rp.add_argument(
        "--light",
        action="append",
        metavar="LIGHT,AT_S,SHIFT_S",
        help="light number LIGHT (1, 2, ...) shifts its timing by SHIFT_S at AT_S (positive: "
        "later; it applies to crossings from AT_S on; repeatable)",
    )
    rp.add_argument(
        "--resolve-lag-m",
        type=common.number_type(lo=0.0, lo_open=True, hi=10000.0),
        help="re-solve the rest of the trip from the measured state when the vehicle is "
        "this far behind or ahead of the tracked plan [m], in (0, 10000], or when a light "
        f"ahead changes its timing (default: {rdef['resolve_lag_m']:g})",
    )
    rp.add_argument(
        "--no-resolve",
        action="store_true",
        help="never re-solve the rest of the trip (the horizon alone rejoins the first plan)",
    )
    rp.add_argument(
        "--no-hindsight",
        action="store_true",
        help="skip the hindsight optimum (the whole trip solved knowing the disturbances, "
        "with the closed loop's green phases, stop times and trip time kept)",
    )
    common.add_ocp_options(rp)
    rp.set_defaults(func=run)


def run(args) -> int:
    from evplan.errors import InputError
    from evplan.ocp import ReplanResult, replan
    from evplan.ocp.inputs import as_route, as_vehicle
    from evplan.ocp.replan import check_disturbances, parse_disturbance
    from evplan.reports.lights import write_replan_report

    vehicle, route = as_vehicle(args.vehicle), as_route(args.route)
    disturbances = [
        parse_disturbance(kind, text)
        for kind in ("gust", "lead", "light")
        for text in getattr(args, kind) or []
    ]
    if args.no_resolve and args.resolve_lag_m is not None:
        raise InputError("give --resolve-lag-m or --no-resolve, not both")
    lag = (
        common.defaults(replan)["resolve_lag_m"]
        if args.resolve_lag_m is None
        else args.resolve_lag_m
    )
    lag = None if args.no_resolve else lag
    # before any output: a light that does not exist, a disturbance after the trip
    check_disturbances(route, disturbances, args.trip_time_s)
    out = common.plan_outputs(args, ReplanResult, "replan.pdf")
    common.say(args)(
        f"replanning {route.name} for {vehicle.name}: {args.horizon_s:g} s horizon every "
        f"{args.step_s:g} s, trip-time limit {args.trip_time_s:g} s (up to "
        f"{args.trip_time_s / args.step_s:.0f} replans of "
        f"{args.horizon_s / args.step_s:.0f} intervals each)"
    )
    res = replan(
        vehicle,
        route,
        args.trip_time_s,
        horizon_s=args.horizon_s,
        step_s=args.step_s,
        disturbances=disturbances,
        comfort=common.comfort(args),
        **common.weather_arguments(args),
        margin_s=args.margin_s,
        resolve_lag_m=lag,
        hindsight=not args.no_hindsight,
        progress=common.say(args),
        solver=args.solver,
    )
    return common.deliver(out, res, ("replan.pdf", lambda p: write_replan_report(res, p)))
