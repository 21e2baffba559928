"""``evplan trip``: a long route across charges (where to charge, how long, how fast to
drive); the same call as :func:`evplan.plan_trip`."""

from __future__ import annotations

from evplan.cli import common

#: The commands this module adds, with their one-line help (``evplan --help`` lists them
#: without importing what the commands need).
HELP = {
    "trip": "a long trip across charges: where and how long to charge, how fast to drive",
}


def add_parsers(sub) -> None:
    from evplan.ocp.charging import DEFAULT_MAX_CHARGE_SOC, DEFAULT_RESERVE_SOC

    tp = sub.add_parser(
        "trip",
        help=HELP["trip"],
        description="Plan a trip along a route with DC chargers ([[charger]] entries) for a "
        "vehicle with a charging curve ([charging]): which chargers to stop at, the SOC to "
        "charge to, and the cruise speed of every leg, for the least total time (driving, "
        "charging, the overhead of each stop), or the least driving energy that arrives in "
        "time (--objective energy). With --out it writes plan.csv, timeseries.csv, "
        "summary.json and trip.pdf (without it, nothing is written); it compares the plan "
        "with a rule planner and a fixed 100 km/h cruise (or --max-speed-kmh, if lower). "
        "The packaged production vehicles have a charging curve (evplan vehicles show "
        "NAME lists its [charging] table).",
    )
    tp.add_argument("--vehicle", required=True, help="packaged vehicle name or TOML path")
    tp.add_argument("--route", required=True, help="packaged route name or route TOML path")
    tp.add_argument(
        "--reserve-soc",
        type=common.number_type(lo=0.0, hi=0.9),
        help="SOC kept on arrival at every charger and at the destination [-] "
        f"(default: {DEFAULT_RESERVE_SOC:g}, or the vehicle's min_soc when higher)",
    )
    tp.add_argument(
        "--max-charge-soc",
        type=common.number_type(lo=0.0, lo_open=True, hi=1.0),
        help="the highest SOC a stop charges to [-] "
        f"(default: {DEFAULT_MAX_CHARGE_SOC:g}, or the vehicle's max_soc when lower)",
    )
    tp.add_argument(
        "--initial-soc",
        type=common.number_type(lo=0.0, hi=1.0),
        help="SOC at the start [-] (default: the vehicle's initial_soc)",
    )
    tp.add_argument(
        "--max-speed-kmh",
        type=common.number_type(lo=30.0, hi=250.0),
        help="the driver's maximum speed [km/h] (default: the posted limits)",
    )
    tp.add_argument(
        "--objective",
        choices=["time", "energy"],
        default="time",
        help="least total time (default), or least driving energy arriving by --latest-arrival-h",
    )
    tp.add_argument(
        "--latest-arrival-h",
        type=common.number_type(lo=0.0, lo_open=True, hi=720.0),
        help="the latest arrival, as the trip's total time [h] (needed with --objective energy)",
    )
    tp.add_argument("--out", help="output folder (without it nothing is written)")
    tp.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    tp.set_defaults(func=run)


def run(args) -> int:
    from evplan.errors import InputError
    from evplan.ocp.charging import TripPlanResult, plan_trip
    from evplan.reports.trip import write_trip_report
    from evplan.units import h_to_s

    if args.objective == "energy" and args.latest_arrival_h is None:
        raise InputError(
            "--objective energy needs --latest-arrival-h (without a latest arrival the "
            "slowest drive uses the least energy)"
        )
    out = common.plan_outputs(args, TripPlanResult, "trip.pdf")
    res = plan_trip(
        args.vehicle,
        args.route,
        reserve_soc=args.reserve_soc,
        max_charge_soc=args.max_charge_soc,
        initial_soc=args.initial_soc,
        max_speed_kmh=args.max_speed_kmh,
        objective=args.objective,
        latest_arrival_s=None if args.latest_arrival_h is None else h_to_s(args.latest_arrival_h),
        progress=common.say(args),
    )
    return common.deliver(out, res, ("trip.pdf", lambda p: write_trip_report(res, p)))
