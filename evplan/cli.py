"""The ``evplan`` command line: thin wrappers over the library (no physics here)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from evplan.errors import EvplanError


def _fmt_summary(summary: dict, audit: dict) -> str:
    rows = [
        ("vehicle", summary["vehicle"]),
        (
            "cycle",
            summary["cycle"] + (" (SURROGATE trace)" if summary["cycle_is_surrogate"] else ""),
        ),
        ("distance", f"{summary['distance_m'] / 1000:.3f} km in {summary['duration_s']:.0f} s"),
        (
            "SOC",
            f"{summary['initial_soc'] * 100:.2f} % -> {summary['final_soc'] * 100:.2f} % "
            f"(drop {summary['soc_drop'] * 100:.2f} %-points)",
        ),
        (
            "battery energy",
            f"{summary['battery_energy_wh']:.1f} Wh, {summary['energy_wh_per_km']:.1f} Wh/km",
        ),
        (
            "battery power",
            f"max {summary['max_battery_power_w'] / 1000:.1f} kW, "
            f"min {summary['min_battery_power_w'] / 1000:.1f} kW (regen)",
        ),
        (
            "battery current",
            f"max {summary['max_battery_current_a']:.1f} A, "
            f"min {summary['min_battery_current_a']:.1f} A",
        ),
        ("regenerated", f"{audit['regenerated_wh']:.1f} Wh"),
        ("trace misses", f"{summary['trace_miss_steps']} steps"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def _cmd_simulate(args) -> int:
    from evplan import load_cycle, load_vehicle, simulate

    vehicle = load_vehicle(args.vehicle)
    cycle = load_cycle(args.cycle)
    result = simulate(vehicle, cycle, initial_soc=args.initial_soc)
    print(_fmt_summary(result.summary, result.audit))
    if result.summary["trace_miss_steps"]:
        d = result.trace_misses
        print(
            f"  warning: the vehicle cannot follow the trace at {len(d)} steps (first at "
            f"t = {d['time_s'].iloc[0]:g} s); see trace_miss in timeseries.csv",
            file=sys.stderr,
        )
    if args.out:
        out = result.write(args.out)
        print(f"  wrote {out / 'timeseries.csv'} and {out / 'summary.json'}")
    return 0


def _cmd_cycles(args) -> int:
    from evplan.cycles import available, load_cycle, manifest

    if args.action == "list":
        for name in available():
            entry = manifest()[name]
            print(f"{name}  {entry['title']}")
        return 0
    if not args.name:
        raise EvplanError("cycles show needs a cycle name or CSV path")
    cycle = load_cycle(args.name)
    s = cycle.stats()
    print(repr(cycle))
    if cycle.provenance:
        print(f"  provenance: {cycle.provenance}")
    for k, v in s.to_dict().items():
        print(f"  {k:<32} {v:.6g}" if isinstance(v, float) else f"  {k:<32} {v}")
    return 0


def _cmd_vehicles(args) -> int:
    from evplan.model import available_vehicles, load_vehicle

    if args.action == "list":
        for name in available_vehicles():
            print(f"{name}  {load_vehicle(name).meta.get('description', '')}")
        return 0
    if not args.name:
        raise EvplanError("vehicles show needs a vehicle name or TOML path")
    vehicle = load_vehicle(args.name)
    print(vehicle.describe())
    sources = vehicle.meta.get("sources", {})
    d = vehicle.to_dict()
    for sec, table in d.items():
        if sec == "meta":
            continue
        print(f"[{sec}]")
        for k, v in table.items():
            src = sources.get(f"{sec}.{k}", "")
            print(f"  {k:<40} {v!s:<24} {src}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``evplan`` command."""
    parser = argparse.ArgumentParser(
        prog="evplan",
        description="Battery-electric vehicle energy simulation and eco-driving planning.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser(
        "simulate",
        help="simulate a vehicle following a drive cycle (backward-facing)",
        description="Simulate a vehicle following a drive cycle and write timeseries.csv "
        "and summary.json.",
    )
    sim.add_argument("--vehicle", required=True, help="packaged vehicle name or TOML path")
    sim.add_argument("--cycle", required=True, help="packaged cycle name or CSV path")
    sim.add_argument("--out", help="output folder for timeseries.csv and summary.json")
    sim.add_argument(
        "--initial-soc",
        type=float,
        default=None,
        help="SOC at the start, 0-1 (default: from the vehicle file)",
    )
    sim.set_defaults(func=_cmd_simulate)

    cyc = sub.add_parser("cycles", help="list or inspect drive cycles")
    cyc.add_argument("action", choices=["list", "show"])
    cyc.add_argument("name", nargs="?", help="cycle name or CSV path (for show)")
    cyc.set_defaults(func=_cmd_cycles)

    veh = sub.add_parser("vehicles", help="list or inspect vehicles")
    veh.add_argument("action", choices=["list", "show"])
    veh.add_argument("name", nargs="?", help="vehicle name or TOML path (for show)")
    veh.set_defaults(func=_cmd_vehicles)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except EvplanError as exc:
        msg = " ".join(str(exc).split())
        print(f"evplan: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("evplan: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
