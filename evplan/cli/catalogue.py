"""``evplan cycles|vehicles|routes list|show`` and the vehicle template and FASTSim import."""

from __future__ import annotations

from evplan.cli.common import POSITIVE, commit_file, file_output, number_type, progress
from evplan.errors import InputError

#: The commands this module adds, with their one-line help (``evplan --help`` lists them
#: without importing what the commands need).
HELP = {
    "cycles": "list or inspect drive cycles",
    "vehicles": "list, inspect or start vehicles",
    "routes": "list or inspect eco-driving routes",
}


def add_parsers(sub) -> None:
    cyc = sub.add_parser("cycles", help=HELP["cycles"])
    cyc.add_argument("action", choices=["list", "show"])
    cyc.add_argument("name", nargs="?", help="cycle name or CSV path (for show)")
    cyc.set_defaults(func=run_cycles)

    veh = sub.add_parser(
        "vehicles",
        help=HELP["vehicles"],
        description="list: packaged vehicles; show NAME_OR_PATH: every parameter with its "
        "source; template [NAME] --out FILE: a commented vehicle file to start from (the "
        "values of NAME, default nissan_leaf_30kwh); import-fastsim FILE.yaml --out FILE: "
        "translate a FASTSim 3 BEV file (mapped exactly where the models agree; the motor "
        "losses and a C-rate battery efficiency fitted, with the fit error printed).",
    )
    veh.add_argument("action", choices=["list", "show", "template", "import-fastsim"])
    veh.add_argument(
        "name", nargs="?", help="vehicle name or TOML path (show, template); YAML (import)"
    )
    veh.add_argument(
        "--out", help="template, import-fastsim: the .toml file to write (default: print it)"
    )
    imp = veh.add_argument_group("import-fastsim (numbers FASTSim does not have)")
    imp.add_argument("--vehicle-name", help="name in [meta] (default: the --out file's stem)")
    imp.add_argument("--gear-ratio", type=POSITIVE, help="single-speed reduction ratio (default 9)")
    imp.add_argument(
        "--peak-torque-nm",
        type=POSITIVE,
        help="motor peak torque [N m] (default: peak power at a third of the maximum speed)",
    )
    imp.add_argument(
        "--max-speed-rpm", type=POSITIVE, help="motor maximum speed [rpm] (default 12000)"
    )
    imp.add_argument(
        "--pack-voltage-v", type=POSITIVE, help="nominal pack voltage [V] (default 360)"
    )
    imp.add_argument(
        "--cells-in-series",
        type=number_type(lo=1, hi=400, integer=True),
        help="cells in series (default 96)",
    )
    imp.add_argument(
        "--no-thermal",
        action="store_true",
        help="leave out the cabin, HVAC and battery thermal model of a 'thrml' file (the "
        "vehicle at one temperature)",
    )
    veh.set_defaults(func=run_vehicles)

    rou = sub.add_parser("routes", help=HELP["routes"])
    rou.add_argument("action", choices=["list", "show"])
    rou.add_argument("name", nargs="?", help="route name or TOML path (for show)")
    rou.set_defaults(func=run_routes)


def _catalogue(args, kind: str, names, title, load, show) -> int:
    """``list`` (one line per packaged item) or ``show NAME_OR_PATH`` for a kind of input."""
    if args.action == "list":
        if args.name:
            raise InputError(f"{kind}s list takes no name (got {args.name!r}); use {kind}s show")
        for name in names():
            print(f"{name}  {title(name)}")
        return 0
    if not args.name:
        raise InputError(f"{kind}s {args.action} needs a {kind} name or path")
    show(load(args.name))
    return 0


def run_cycles(args) -> int:
    from evplan.cycles import available_cycles, load_cycle, manifest

    def show(cycle) -> None:
        print(repr(cycle))
        if cycle.provenance:
            print(f"  provenance: {cycle.provenance}")
        for k, v in cycle.stats().to_dict().items():
            print(f"  {k:<32} {v:.6g}" if isinstance(v, float) else f"  {k:<32} {v}")

    title = lambda name: manifest()[name]["title"]  # noqa: E731
    return _catalogue(args, "cycle", available_cycles, title, load_cycle, show)


def run_vehicles(args) -> int:
    from evplan.model import available_vehicles, load_vehicle
    from evplan.model.params import vehicle_template

    if args.action == "import-fastsim":
        return _import_fastsim(args)
    if args.out is not None and args.action in ("list", "show"):
        raise InputError(
            f"--out applies to vehicles template and import-fastsim, not {args.action}"
        )
    given = [k for k in _IMPORT_OPTIONS if getattr(args, k) is not None]
    if given:
        flag = "--" + given[0].replace("_", "-")
        raise InputError("applies to vehicles import-fastsim only", source=flag)
    if args.action == "template":
        target = file_output(args.out, ".toml")
        text = vehicle_template(
            args.name or "nissan_leaf_30kwh", name=target[1].stem if target else "my_vehicle"
        )
        if target is None:
            print(text, end="")
            return 0
        commit_file(target, text)
        print(f"  check it with: evplan vehicles show {args.out}")
        return 0

    def show(vehicle) -> None:
        print(vehicle.describe())
        sources = vehicle.meta.get("sources", {})
        for sec, table in vehicle.to_dict().items():
            if sec == "meta":
                continue
            print(f"[{sec}]")
            for k, v in table.items():
                src = sources.get(f"{sec}.{k}", "")
                if isinstance(v, list) and len(v) > 8:  # a table: its size and range
                    v = f"<{len(v)} values, {min(v):g} … {max(v):g}>"
                print(f"  {k:<40} {v!s:<24} {src}")

    title = lambda name: load_vehicle(name).meta.get("description", "")  # noqa: E731
    return _catalogue(args, "vehicle", available_vehicles, title, load_vehicle, show)


_IMPORT_OPTIONS = (
    "vehicle_name",
    "gear_ratio",
    "peak_torque_nm",
    "max_speed_rpm",
    "pack_voltage_v",
    "cells_in_series",
)


def _import_fastsim(args) -> int:
    from evplan.importers.fastsim import import_fastsim

    if not args.name:
        raise InputError("vehicles import-fastsim needs the FASTSim vehicle file (YAML)")
    target = file_output(args.out, ".toml")
    result = import_fastsim(
        args.name,
        name=args.vehicle_name or (target[1].stem if target else None),
        gear_ratio=args.gear_ratio,
        peak_torque_nm=args.peak_torque_nm,
        max_speed_rpm=args.max_speed_rpm,
        pack_voltage_v=args.pack_voltage_v,
        cells_in_series=args.cells_in_series,
        thermal=not args.no_thermal,
    )
    for line in result.report().splitlines():
        progress(line)
    if target is None:
        print(result.toml(), end="")
        return 0
    commit_file(target, result.toml())
    print(f"  check it with: evplan vehicles show {args.out}")
    return 0


def run_routes(args) -> int:
    from evplan.routes import available_routes, load_route

    title = lambda name: load_route(name).description  # noqa: E731
    return _catalogue(
        args, "route", available_routes, title, load_route, lambda r: print(r.describe())
    )
