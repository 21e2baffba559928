"""``evplan pareto``: SOC drop against trip time on a cycle (same stops); the same call as
:func:`evplan.pareto`."""

from __future__ import annotations

from evplan.cli import common

#: The commands this module adds, with their one-line help (``evplan --help`` lists them
#: without importing what the commands need).
HELP = {
    "pareto": "SOC drop vs trip time (same stops), warm-started sweep",
}


def add_parsers(sub) -> None:
    from evplan.ocp.pareto import MAX_POINTS, pareto

    par = sub.add_parser(
        "pareto",
        help=HELP["pareto"],
        description="Solve the same-stops problem for a range of trip-time limits.",
    )
    par.add_argument("--vehicle", required=True, help="packaged vehicle name or TOML path")
    par.add_argument("--cycle", required=True, help="packaged cycle name or CSV path")
    par.add_argument(
        "--points",
        type=common.number_type(lo=2, hi=MAX_POINTS, integer=True),
        help=f"number of trip-time limits (default: {common.defaults(pareto)['points']}; "
        "not with --trip-times-s)",
    )
    par.add_argument(
        "--trip-times-s",
        help="comma-separated limits [s] (default: a range "
        "from just above the fastest feasible time to 1.3 x the cycle)",
    )
    common.add_ocp_options(par)
    par.set_defaults(func=run)


def run(args) -> int:
    from evplan.errors import InputError
    from evplan.ocp import ParetoResult, pareto
    from evplan.reports.eco import write_pareto_report

    times = None
    if args.trip_times_s is not None and args.points is not None:
        raise InputError("--points applies without --trip-times-s (the limits are given)")
    if args.trip_times_s is not None:
        try:
            times = [float(x) for x in args.trip_times_s.split(",")]
        except ValueError:
            raise InputError(
                f"takes numbers separated by commas, got {args.trip_times_s!r}",
                source="trip_times_s",
            ) from None
    out = common.plan_outputs(args, ParetoResult, "pareto.pdf")
    res = pareto(
        args.vehicle,
        args.cycle,
        times,
        **({"points": args.points} if args.points is not None else {}),
        comfort=common.comfort(args),
        **common.weather_arguments(args),
        solver=args.solver,
        progress=common.say(args),
    )
    return common.deliver(out, res, ("pareto.pdf", lambda p: write_pareto_report(res, p)))
