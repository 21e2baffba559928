"""``evplan simulate`` (backward-facing, or ``--forward`` with a driver) and ``evplan range``."""

from __future__ import annotations

from evplan.cli import common
from evplan.errors import InputError

#: The commands this module adds, with their one-line help (``evplan --help`` lists them
#: without importing what the commands need).
HELP = {
    "simulate": "simulate a vehicle following a drive cycle (backward-facing)",
    "range": "driving range: repeat a cycle until the battery reaches min_soc",
}


def add_parsers(sub) -> None:
    from evplan.driving.driver import design_driver

    sim = sub.add_parser(
        "simulate",
        help=HELP["simulate"],
        description="Simulate a vehicle following a drive cycle and write timeseries.csv "
        "and summary.json.",
    )
    common.add_run_inputs(sim)
    common.add_precondition_options(sim)
    sim.add_argument("--out", help="output folder for timeseries.csv and summary.json")
    sim.add_argument(
        "--forward",
        action="store_true",
        help="forward-facing: a PI + feedforward driver (designed with python-control) "
        "commands the vehicle; adds tracking, J2951 metrics, stability margins",
    )
    driver = common.defaults(design_driver)
    sim.add_argument(
        "--bandwidth-radps",
        type=common.number_type(lo=0.0, lo_open=True, hi=100.0),
        help="driver loop crossover [rad/s] (with --forward; default: "
        f"{driver['bandwidth_radps']:g})",
    )
    sim.add_argument(
        "--phase-margin-deg",
        type=common.number_type(lo=0.0, lo_open=True, hi=89.0),
        help=f"driver phase margin [deg] (with --forward; default: {driver['phase_margin_deg']:g})",
    )
    sim.set_defaults(func=run_simulate)

    rng = sub.add_parser(
        "range",
        help=HELP["range"],
        description="Drive a cycle back to back (SAE J1634 multi-cycle style) from the start "
        "SOC until the battery reaches its lower limit (min_soc) and report the range in km "
        "and the SOC trace.",
    )
    common.add_run_inputs(rng)
    common.add_precondition_options(rng)
    rng.add_argument("--out", help="folder for summary.json, per_cycle.csv, soc_trace.csv")
    rng.add_argument(
        "--vs-ambient",
        action="store_true",
        help="a thermal vehicle: the range from -30 to 45 °C, with a resistance heater and "
        "a heat pump (range_vs_ambient.csv, summary.json, range_vs_ambient.pdf)",
    )
    rng.set_defaults(func=run_range)


def _inputs(args):
    from evplan.cycles import load_cycle
    from evplan.model import load_vehicle

    vehicle = load_vehicle(args.vehicle)
    return vehicle, load_cycle(args.cycle, elevation_window_m=args.elevation_window_m)


def run_simulate(args) -> int:
    from evplan.model import simulate
    from evplan.model.simulate import SIMULATION_FILES

    given = [
        f
        for f, v in (
            ("--bandwidth-radps", args.bandwidth_radps),
            ("--phase-margin-deg", args.phase_margin_deg),
        )
        if v is not None
    ]
    if given and not args.forward:
        raise InputError(f"{given[0]} applies to simulate --forward (the driver model)")
    vehicle, cycle = _inputs(args)
    if args.forward:
        return _forward(args, vehicle, cycle)
    out = common.outputs(args, SIMULATION_FILES)
    result = simulate(
        vehicle, cycle, initial_soc=args.initial_soc, **common.weather_arguments(args)
    )
    print(result.report())
    common.warn(result.warnings)
    common.commit(out, result.files())
    return 0


def _forward(args, vehicle, cycle) -> int:
    from evplan.driving import design_driver, simulate_forward
    from evplan.driving.forward import FORWARD_FILES
    from evplan.reports.forward import write_forward_report

    if args.initial_soc is not None:
        vehicle = vehicle.replace(**{"battery.initial_soc": args.initial_soc})
    out = common.outputs(args, [*FORWARD_FILES, "forward_report.pdf"])
    tuning = {"bandwidth_radps": args.bandwidth_radps, "phase_margin_deg": args.phase_margin_deg}
    design = design_driver(vehicle, **{k: v for k, v in tuning.items() if v is not None})
    fr = simulate_forward(vehicle, cycle, design, **common.weather_arguments(args))
    print(fr.report())
    common.warn(fr.warnings)
    common.commit(
        out, fr.files(), pdf=("forward_report.pdf", lambda p: write_forward_report(fr, p))
    )
    return 0


def run_range(args) -> int:
    from evplan.model.range import RANGE_FILES, estimate_range

    vehicle, cycle = _inputs(args)
    if args.vs_ambient:
        return _range_vs_ambient(args, vehicle, cycle)
    out = common.outputs(args, RANGE_FILES)
    common.progress(
        f"driving {cycle.name} repeatedly with {vehicle.name} until the battery is empty"
    )
    res = estimate_range(
        vehicle, cycle, initial_soc=args.initial_soc, **common.weather_arguments(args)
    )
    print(res.report())
    common.warn(w for w in res.summary()["warnings"] if not w.startswith("battery depleted"))
    common.commit(out, res.files())
    return 0


def _range_vs_ambient(args, vehicle, cycle) -> int:
    from evplan.io import to_json
    from evplan.model.range import RANGE_AMBIENT_FILES, range_vs_ambient
    from evplan.reports.climate import write_range_ambient_report

    if args.ambient_c is not None:
        raise InputError(
            "--ambient-c and --vs-ambient exclude each other (the curve spans -30 to 45 °C)"
        )
    given = (args.precondition_min, args.precondition_kw, args.cabin_start_c, args.pack_start_c)
    if any(x is not None for x in given):
        raise InputError(
            "--vs-ambient starts soaked at every temperature; preconditioning and start "
            "temperatures apply to one --ambient-c"
        )
    out = common.outputs(args, [*RANGE_AMBIENT_FILES, "range_vs_ambient.pdf"])
    table = range_vs_ambient(vehicle, cycle, initial_soc=args.initial_soc, progress=common.progress)
    for source, g in table.groupby("heat_source", sort=False):
        own = " (the vehicle's own)" if bool(g["own"].iloc[0]) else ""
        print(f"  {source.replace('_', ' ')}{own}:")
        for r in g.itertuples():
            print(
                f"  {r.ambient_temp_c:6.1f} °C: {r.range_km:6.1f} km "
                f"({r.range_vs_own_22c_percent:+5.1f} % against 22 °C), "
                f"HVAC {100 * r.hvac_share:4.1f} % of the energy"
            )
    summary = {"vehicle": vehicle.name, "cycle": cycle.name, "rows": table.to_dict("records")}
    files = {"range_vs_ambient.csv": table.to_csv(index=False), "summary.json": to_json(summary)}
    common.commit(
        out,
        files,
        pdf=(
            "range_vs_ambient.pdf",
            lambda p: write_range_ambient_report(table, vehicle.name, cycle.name, p),
        ),
    )
    return 0
