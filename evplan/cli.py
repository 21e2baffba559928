"""The ``evplan`` command line: thin wrappers over the library (no physics here).

Exit codes: 0 done; 1 the run could not be completed (solver failure, infeasible
problem, a battery that cannot deliver the power); 2 bad input (a file, an argument,
an output path), reported before anything is computed where it can be; 3 an internal
error (a bug: please report it; ``EVPLAN_DEBUG=1`` shows the traceback); 130 interrupted
(Ctrl-C: nothing is written).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import warnings
from collections.abc import Sequence

from evplan.errors import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EvplanError,
    EvplanWarning,
    InfeasibleError,
    InputError,
)
from evplan.units import m_to_km, mps_to_kmh, s_to_ms, w_to_kw


def _fmt_summary(summary: dict, audit: dict) -> str:
    rows = [
        ("vehicle", summary["vehicle"]),
        (
            "cycle",
            summary["cycle"] + (" (SURROGATE trace)" if summary["cycle_is_surrogate"] else ""),
        ),
        ("distance", f"{m_to_km(summary['distance_m']):.3f} km in {summary['duration_s']:.0f} s"),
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
            f"max {w_to_kw(summary['max_battery_power_w']):.1f} kW, "
            f"min {w_to_kw(summary['min_battery_power_w']):.1f} kW (regen)",
        ),
        (
            "battery current",
            f"max {summary['max_battery_current_a']:.1f} A, "
            f"min {summary['min_battery_current_a']:.1f} A",
        ),
        ("regenerated", f"{audit['regenerated_wh']:.1f} Wh"),
        ("trace misses", f"{summary['trace_miss_steps']} steps"),
    ]
    if summary["depleted"]:
        rows.append(
            (
                "DEPLETED",
                f"SOC reached {summary['min_soc_limit'] * 100:.1f} % at "
                f"t = {summary['depleted_at_s']:.1f} s after {m_to_km(summary['range_m']):.3f} km",
            )
        )
    if summary["time_at_max_soc_s"] > 0:
        rows.append(
            (
                "battery full",
                f"{summary['time_at_max_soc_s']:.0f} s at max_soc, "
                f"{summary['soc_limit_friction_wh']:.1f} Wh to the friction brakes",
            )
        )
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def _warn(lines) -> None:
    for line in lines:
        print(f"evplan: warning: {line}", file=sys.stderr)


def _outputs(args, names):
    """The run's :class:`~evplan.io.OutputSet`, checked now (before computing), or None."""
    from evplan.io import OutputSet

    if args.out is None:
        return None
    return OutputSet(args.out, names)


def _commit(out, files: dict[str, str], pdf=None) -> None:
    """Write ``files`` (and the report ``pdf = (name, writer(path))``) as the output set
    ``out``, and say exactly what was written."""
    if out is None:
        return
    with out:
        for name, text in files.items():
            out.write(name, text)
        if pdf is not None:
            pdf[1](out.path(pdf[0]))
    print(f"  {out.describe()}")


def _cmd_simulate(args) -> int:
    from evplan.cycles import load_cycle
    from evplan.model import load_vehicle, simulate
    from evplan.model.simulate import SIMULATION_FILES

    vehicle = load_vehicle(args.vehicle)
    cycle = load_cycle(args.cycle, elevation_window_m=args.elevation_window_m)
    if args.forward:
        return _simulate_forward(args, vehicle, cycle)
    out = _outputs(args, SIMULATION_FILES)
    result = simulate(vehicle, cycle, initial_soc=args.initial_soc)
    print(_fmt_summary(result.summary, result.audit))
    _warn(result.warnings)
    _commit(out, result.files())
    return 0


def _simulate_forward(args, vehicle, cycle) -> int:
    from evplan.driving import J2951_METRICS, design_driver, simulate_forward
    from evplan.driving.forward import FORWARD_FILES
    from evplan.reports.forward import write_forward_report

    if args.initial_soc is not None:
        vehicle = vehicle.replace(**{"battery.initial_soc": args.initial_soc})
    out = _outputs(args, [*FORWARD_FILES, "forward_report.pdf"])
    design = design_driver(
        vehicle, bandwidth_radps=args.bandwidth_radps, phase_margin_deg=args.phase_margin_deg
    )
    fr = simulate_forward(vehicle, cycle, design)
    print(_fmt_summary(fr.result.summary, fr.result.audit))
    s = fr.summary()
    m = fr.metrics
    print(
        f"  forward vs backward SOC drop: {s['soc_drop_forward'] * 100:.4f} vs "
        f"{s['soc_drop_backward'] * 100:.4f} %-pt ({s['soc_gap_percent']:+.3f} % of the drop)"
    )
    print(
        f"  tracking: max error {mps_to_kmh(s['max_speed_error_mps']):.2f} km/h, "
        f"falls behind in {s['falls_behind_segments']} stretches"
    )
    print("  J2951: " + ", ".join(f"{k} {m[k]:+.3f}" for k in J2951_METRICS))
    mg = design.margins
    print(
        f"  driver: PI + feedforward, phase margin {mg.phase_margin_deg.min():.1f}-"
        f"{mg.phase_margin_deg.max():.1f} deg over {mg.speed_mps.min():g}-"
        f"{mg.speed_mps.max():g} m/s, gain margin {mg.gain_margin.min():g}"
    )
    _warn(fr.warnings)
    _commit(out, fr.files(), pdf=("forward_report.pdf", lambda p: write_forward_report(fr, p)))
    return 0


def _cmd_range(args) -> int:
    from evplan.cycles import load_cycle
    from evplan.model import load_vehicle
    from evplan.model.range import RANGE_FILES, estimate_range

    vehicle = load_vehicle(args.vehicle)
    cycle = load_cycle(args.cycle, elevation_window_m=args.elevation_window_m)
    out = _outputs(args, RANGE_FILES)
    _progress(f"driving {cycle.name} repeatedly with {vehicle.name} until the battery is empty")
    res = estimate_range(vehicle, cycle, initial_soc=args.initial_soc)
    s = res.summary()
    tag = " (SURROGATE trace)" if s["cycle_is_surrogate"] else ""
    print(f"  range on repeated {s['cycle']}{tag}: {s['range_km']:.1f} km")
    print(
        f"  {s['cycles_completed']} complete cycles, SOC {s['initial_soc'] * 100:.1f} % -> "
        f"{s['min_soc_limit'] * 100:.1f} % at t = {s['depleted_at_s']:.0f} s, "
        f"{s['energy_wh_per_km']:.1f} Wh/km"
    )
    _warn(w for w in s["warnings"] if not w.startswith("battery depleted"))
    _commit(out, res.files())
    return 0


def _cmd_sweep(args) -> int:
    from evplan.studies.sweep import read_study, sweep

    study = read_study(args.study)
    client = None
    if args.scheduler:
        from dask.distributed import Client

        try:
            client = Client(args.scheduler, timeout="10s")
        except OSError as exc:
            raise EvplanError(f"cannot reach the Dask scheduler: {exc}") from None
        _say(args)(f"Dask dashboard: {client.dashboard_link}")
    try:
        table = sweep(study, args.out, client=client, fresh=args.fresh, progress=_say(args))
    finally:
        if client is not None:
            client.close()
    ok = int(table["success"].astype(bool).sum())
    print(f"  {study.name}: {len(table)} cases, {ok} succeeded, {len(table) - ok} failed")
    if ok < len(table):
        _warn([f"{len(table) - ok} cases failed; their reasons are in the failure column"])
    return 0 if ok else EXIT_FAILED  # a study of which nothing could be computed failed


def _catalogue(args, kind: str, names, title, load, show) -> int:
    """``list`` (one line per packaged item) or ``show NAME_OR_PATH`` for a kind of input."""
    if args.action == "list":
        for name in names():
            print(f"{name}  {title(name)}")
        return 0
    if not args.name:
        raise EvplanError(f"{kind}s {args.action} needs a {kind} name or path")
    show(load(args.name))
    return 0


def _cmd_cycles(args) -> int:
    from evplan.cycles import available_cycles, load_cycle, manifest

    def show(cycle) -> None:
        print(repr(cycle))
        if cycle.provenance:
            print(f"  provenance: {cycle.provenance}")
        for k, v in cycle.stats().to_dict().items():
            print(f"  {k:<32} {v:.6g}" if isinstance(v, float) else f"  {k:<32} {v}")

    title = lambda name: manifest()[name]["title"]  # noqa: E731
    return _catalogue(args, "cycle", available_cycles, title, load_cycle, show)


def _cmd_vehicles(args) -> int:
    from evplan.model import available_vehicles, load_vehicle
    from evplan.model.params import vehicle_template

    if args.action == "import-fastsim":
        return _import_fastsim(args)
    given = [k for k in _IMPORT_OPTIONS if getattr(args, k) is not None]
    if given:
        flag = "--" + given[0].replace("_", "-")
        raise InputError("applies to vehicles import-fastsim only", source=flag)
    if args.action == "template":
        target = _file_output(args.out, ".toml")
        text = vehicle_template(
            args.name or "nissan_leaf_30kwh", name=target[1].stem if target else "my_vehicle"
        )
        if target is None:
            print(text, end="")
            return 0
        _commit_file(target, text)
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
        raise EvplanError("vehicles import-fastsim needs the FASTSim vehicle file (YAML)")
    target = _file_output(args.out, ".toml")
    result = import_fastsim(
        args.name,
        name=args.vehicle_name or (target[1].stem if target else None),
        gear_ratio=args.gear_ratio,
        peak_torque_nm=args.peak_torque_nm,
        max_speed_rpm=args.max_speed_rpm,
        pack_voltage_v=args.pack_voltage_v,
        cells_in_series=args.cells_in_series,
    )
    for line in result.report().splitlines():
        _progress(line)
    if target is None:
        print(result.toml(), end="")
        return 0
    _commit_file(target, result.toml())
    print(f"  check it with: evplan vehicles show {args.out}")
    return 0


def _cmd_routes(args) -> int:
    from evplan.ocp.route import available_routes, load_route

    title = lambda name: load_route(name).description  # noqa: E731
    return _catalogue(
        args, "route", available_routes, title, load_route, lambda r: print(r.describe())
    )


def _file_output(out: str | None, suffix: str):
    """``(OutputSet, path)`` of a one-file output (``--out FILE``), checked now, or None."""
    from pathlib import Path

    from evplan.errors import OutputError
    from evplan.io import OutputSet

    if out is None:
        return None
    path = Path(out)
    if not out.strip() or path.is_dir() or out.endswith(("/", "\\")):
        raise OutputError(f"give the path of the {suffix} file to write", source="--out")
    return OutputSet(path.parent, [path.name]), path


def _commit_file(target, text: str) -> None:
    """Write the one file of ``target`` (from :func:`_file_output`) and say so."""
    out_set, path = target
    with out_set:
        out_set.write(path.name, text)
    print(f"wrote {path}")


def _progress(msg: str) -> None:
    print(f"  {msg}", file=sys.stderr, flush=True)


def _say(args):
    """The progress reporter of a command: stderr lines, or silence with ``--quiet``."""
    return (lambda _msg: None) if getattr(args, "quiet", False) else _progress


def _cmd_calibrate(args) -> int:
    import evplan.calibration as cal
    from evplan.cycles import load_cycle
    from evplan.model import load_vehicle
    from evplan.studies import urazel_keskin as paper

    reference = load_vehicle(args.reference)
    if args.constant_ocv:
        reference = cal.constant_ocv(reference)
    targets, _ = cal.load_targets(args.targets)
    target = _file_output(args.out, ".toml")
    keys = args.cycles.split(",") if args.cycles else sorted({t.cycle for t in targets})
    sources = dict(paper.CYCLE_ALIASES)
    for item in args.cycle or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise EvplanError(f"--cycle takes KEY=NAME_OR_PATH, got {item!r}")
        sources[key] = value
    cycles = {k: load_cycle(sources.get(k, k)).resample(args.dt_s) for k in keys}
    targets = [t for t in targets if t.cycle in cycles]
    params = tuple(args.parameters.split(",")) if args.parameters else cal.DEFAULT_PARAMETERS
    _progress(
        f"calibrating {len(params)} parameters of {reference.name} to {len(targets)} "
        f"figures on {', '.join(keys)} (time step {args.dt_s:g} s)"
    )
    result = cal.calibrate(
        reference,
        targets,
        cycles,
        parameters=params,
        objective=args.objective,
        progress=_progress,
    )
    print(result.report())
    if target is not None:
        command = "evplan " + shlex.join(args.argv)
        text = cal.calibrated_vehicle_toml(
            result,
            reference,
            name=args.name or target[1].stem,
            description=args.description,
            command=command,
            targets_source=args.targets,
            time_step_s=args.dt_s,
        )
        _commit_file(target, text)
    return 0 if result.success else 1


def _cmd_reproduce(args) -> int:
    from evplan.studies.urazel_keskin import reproduce

    rep = reproduce(
        args.out,
        vehicle=args.vehicle,
        nrel_class3=args.nrel_class3,
        progress=_progress,
    )
    print(f"paper vs evplan ({rep.vehicle.name}):")
    for r in rep.comparison.itertuples():
        note = "  (surrogate trace)" if r.cycle.endswith("surrogate") else ""
        print(
            f"  {r.cycle:<22} {r.figure:<24} paper {r.paper:>10.4g}  evplan {r.evplan:>10.4g}"
            f"  {r.deviation_percent:+6.1f} %{note}"
        )
    print("deviation per figure under each calibration [%]:")
    f = rep.fits
    fits = list(dict.fromkeys(zip(f["objective"], f["ocv"], strict=True)))
    names = {"least squares": "LSQ", "minimax": "minimax"}
    heads = [f"{names[o]}, {v.split()[0]} Voc" for o, v in fits]
    print("  " + " " * 44 + "".join(f"{h:>24}" for h in heads))
    for (cyc, fig), g in f.groupby(["cycle", "figure"], sort=False):
        print(f"  {cyc:<6}{fig:<38}" + "".join(f"{x:>+24.1f}" for x in g.deviation_percent))
    print(
        f"wrote into {args.out}/: " + ", ".join(str(p.relative_to(args.out)) for p in rep.written)
    )
    return 0


def _comfort(args):
    from evplan.ocp import Comfort

    return Comfort(
        max_acceleration_mps2=args.max_acceleration_mps2,
        max_deceleration_mps2=args.max_deceleration_mps2,
        max_jerk_mps3=None if args.max_jerk_mps3 <= 0 else args.max_jerk_mps3,
        weight=args.comfort_weight,
    )


def _print_ocp(res) -> None:
    s = res.summary()
    if not res.success:
        return
    print(
        f"  {res.name} ({res.mode}): trip {s['duration_s']:.0f} s, "
        f"{m_to_km(s['distance_m']):.3f} km"
    )
    print(
        f"  SOC drop: optimal {s['predicted_soc_drop'] * 100:.4f} %-pt (re-simulated "
        f"{s['soc_drop'] * 100:.4f}, mismatch {s['mismatch_percent']:+.3f} %)"
    )
    if s["baseline_soc_drop"] is not None:
        print(
            f"  {s['baseline']} {s['baseline_soc_drop'] * 100:.4f} %-pt, saving "
            f"{s['saving_percent']:.2f} %"
        )
    b = s["bounds"]
    print(
        f"  lower bounds: same-stops {b['same_stops_soc_drop'] * 100:.4f}, no-stop "
        f"{b['no_stop_soc_drop'] * 100:.4f} %-pt"
    )
    print(
        f"  solver {s['solver']}: {s['status']}, {s['iterations']} iterations, "
        f"{s['solve_time_s']:.2f} s (+ {s['build_time_s']:.2f} s to build the NLP)"
    )


def _cmd_optimize(args) -> int:
    from evplan.cycles import load_cycle
    from evplan.errors import InputError
    from evplan.model import load_vehicle
    from evplan.ocp import optimize
    from evplan.ocp.eco import OCP_FILES
    from evplan.ocp.logged import is_log, load_logged_route
    from evplan.ocp.route import load_route
    from evplan.reports.eco import write_eco_report

    if (args.cycle is None) == (args.route is None):
        raise InputError("give exactly one of --cycle or --route")
    vehicle = load_vehicle(args.vehicle)
    comfort = _comfort(args)
    route = None
    if args.speed_limits and not (args.route and is_log(args.route)):
        raise InputError("--speed-limits applies to --route with a GPX or CSV log")
    if args.route:
        if is_log(args.route):
            route = load_logged_route(args.route, speed_limits=args.speed_limits)
        else:
            route = load_route(args.route)
        if args.trip_time_s is None and route.logged is None:
            raise InputError("--route needs --trip-time-s (the trip-time limit)")
        if args.mode:
            raise InputError("--mode applies to --cycle; a route always has free timing")
    else:
        cycle = load_cycle(args.cycle)
    if args.trip_time_s is not None and not 0 < args.trip_time_s < float("inf"):
        raise InputError(f"--trip-time-s must be positive, got {args.trip_time_s:g}")
    if route is not None and route.lights:
        return _optimize_lights(args, vehicle, route, comfort)
    derived = route is not None and route.logged is not None
    out = _outputs(args, [*OCP_FILES, "eco_driving.pdf", *(["route.toml"] if derived else [])])
    if route is not None:
        limit_s = args.trip_time_s or route.logged.duration_s
        if derived:
            _say(args)(f"{route.name}: {route.description}")
        _say(args)(f"optimising {route.name} for {vehicle.name} within {limit_s:g} s")
        res = optimize(
            vehicle,
            route=route,
            trip_time_s=limit_s,
            comfort=comfort,
            solver=args.solver,
            progress=_say(args),
        )
    else:
        mode = args.mode or "same-schedule"
        _say(args)(f"optimising {cycle.name} ({mode}) for {vehicle.name}")
        res = optimize(
            vehicle,
            cycle=cycle,
            mode=mode,
            trip_time_s=args.trip_time_s,
            comfort=comfort,
            solver=args.solver,
            progress=_say(args),
        )
    _print_ocp(res)
    report = ("eco_driving.pdf", lambda p: write_eco_report(res, p, route=route))
    files = res.files()
    if derived and res.success:
        files["route.toml"] = route.toml
    _commit(out, files, pdf=report if res.success else None)
    if not res.success:
        print(f"evplan: error: {res.message or res.status}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _optimize_lights(args, vehicle, route, comfort) -> int:
    """``optimize --route`` for a route with traffic lights (see evplan.ocp.lights)."""
    from evplan.ocp.lights import LIGHTS_FILES, optimize_lights
    from evplan.reports.lights import write_lights_report

    out = _outputs(args, [*LIGHTS_FILES, "traffic_lights.pdf"])
    _say(args)(
        f"optimising {route.name} ({len(route.lights)} traffic lights) for {vehicle.name} "
        f"within {args.trip_time_s:g} s"
    )
    res = optimize_lights(
        vehicle,
        route,
        args.trip_time_s,
        comfort=comfort,
        margin_s=args.margin_s,
        max_sequences=args.max_sequences,
        progress=_say(args),
    )
    s = res.summary()
    print(f"{route.name}: {len(route.lights)} lights, {res.method}")
    if res.success:
        passing = res.crossings().query("drive == 'optimal'")["passing_time_s"]
        for lt, t in zip(route.lights, passing, strict=True):
            lo, hi = lt.green_at(t)
            print(f"  {lt.label()}: passed at {t:.1f} s, green {lo:.0f}-{hi:.0f} s")
        print(
            f"  SOC drop {s['soc_drop'] * 100:.4f} %-pt in {s['duration_s']:.0f} s "
            f"(predicted {s['predicted_soc_drop'] * 100:.4f})"
        )
    print(
        f"  rule driver (stops at red): {s['stop_at_red_soc_drop'] * 100:.4f} %-pt in "
        f"{s['stop_at_red_trip_time_s']:.0f} s, {s['stop_at_red_stops']} red-light stops"
        + (f"; the optimum saves {s['saving_vs_stop_at_red_percent']:.1f} %" if res.success else "")
    )
    if s["lights_blind_soc_drop"] is not None:
        print(
            f"  lights-blind optimum: {s['lights_blind_soc_drop'] * 100:.4f} %-pt in "
            f"{s['lights_blind_trip_time_s']:.0f} s, {s['lights_blind_stops']} red-light stops"
            + (
                f"; the optimum saves {s['saving_vs_lights_blind_percent']:.1f} %"
                if res.success
                else ""
            )
        )
    _commit(out, res.files(), pdf=("traffic_lights.pdf", lambda p: write_lights_report(res, p)))
    if not res.success:
        print(f"evplan: error: {res.optimum.message}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _cmd_replan(args) -> int:
    from evplan.model import load_vehicle
    from evplan.ocp.replan import REPLAN_FILES, parse_disturbance, replan
    from evplan.ocp.route import load_route
    from evplan.reports.lights import write_replan_report

    vehicle = load_vehicle(args.vehicle)
    route = load_route(args.route)
    if not 0 < args.trip_time_s < float("inf"):
        raise EvplanError(f"--trip-time-s must be positive, got {args.trip_time_s:g}")
    disturbances = [
        parse_disturbance(kind, text)
        for kind in ("gust", "lead", "light")
        for text in getattr(args, kind) or []
    ]
    out = _outputs(args, [*REPLAN_FILES, "replan.pdf"])
    _say(args)(
        f"replanning {route.name} for {vehicle.name}: {args.horizon_s:g} s horizon every "
        f"{args.step_s:g} s, trip-time limit {args.trip_time_s:g} s"
    )
    res = replan(
        vehicle,
        route,
        args.trip_time_s,
        horizon_s=args.horizon_s,
        step_s=args.step_s,
        disturbances=disturbances,
        comfort=_comfort(args),
        margin_s=args.margin_s,
        progress=_say(args),
    )
    s = res.summary()
    print(f"{route.name}: {s['replans']} replans of {args.horizon_s:g} s")
    if res.success:
        print(
            f"  closed loop {s['soc_drop'] * 100:.4f} %-pt in {s['duration_s']:.0f} s; plan "
            f"{s['plan_soc_drop'] * 100:.4f} %-pt in {s['plan_duration_s']:.0f} s; energy gap "
            f"{s['energy_gap_percent']:+.2f} %"
        )
    print(
        f"  solve time per replan: median {s_to_ms(s['solve_time_median_s']):.1f} ms, max "
        f"{s_to_ms(s['solve_time_max_s']):.1f} ms; {s['replans_failed']} failed replans"
    )
    if s["lights_passed_on_green"] is False:
        print("  WARNING: a light was passed on amber or red", file=sys.stderr)
    _commit(out, res.files(), pdf=("replan.pdf", lambda p: write_replan_report(res, p)))
    if not res.success:
        why = "the battery was depleted" if s["depleted"] else "it did not reach the end"
        print(f"evplan: error: the closed loop failed: {why}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _cmd_pareto(args) -> int:
    from evplan.cycles import load_cycle
    from evplan.model import load_vehicle
    from evplan.ocp import default_pareto_times, optimize, pareto, pareto_table
    from evplan.ocp.eco import PARETO_FILES, pareto_files
    from evplan.reports.eco import write_pareto_report

    vehicle = load_vehicle(args.vehicle)
    cycle = load_cycle(args.cycle)
    comfort = _comfort(args)
    if args.points < 2:
        raise EvplanError(f"--points must be at least 2, got {args.points}")
    out = _outputs(args, [*PARETO_FILES, "pareto.pdf"])
    t_min = None
    if args.trip_times_s:
        try:
            times = [float(x) for x in args.trip_times_s.split(",")]
        except ValueError:
            raise EvplanError(
                f"--trip-times-s takes numbers separated by commas, got {args.trip_times_s!r}"
            ) from None
        if not all(t > 0 and t < float("inf") for t in times):
            raise EvplanError(f"--trip-times-s must be positive, got {args.trip_times_s!r}")
    else:
        times, t_min = default_pareto_times(vehicle, cycle, args.points, comfort)
        _say(args)(f"fastest feasible trip: {t_min:.0f} s (cycle: {cycle.duration_s:.0f} s)")
    results = pareto(
        vehicle, cycle, times, comfort=comfort, solver=args.solver, progress=_say(args)
    )
    print(pareto_table(results).to_string(index=False))
    fixed = None
    if out is not None:  # the same-schedule optimum, marked on the front in the report
        fixed = optimize(vehicle, cycle=cycle, comfort=comfort, solver=args.solver)
    report = (
        "pareto.pdf",
        lambda p: write_pareto_report(results, p, fastest_trip_time_s=t_min, same_schedule=fixed),
    )
    _commit(out, pareto_files(results), pdf=report)
    return 0 if all(r.success for r in results) else EXIT_FAILED


def _defaults(fn) -> dict:
    """Keyword defaults of a library function: the CLI shows them, never restates them."""
    import inspect

    return {
        k: v.default
        for k, v in inspect.signature(fn).parameters.items()
        if v.default is not inspect.Parameter.empty
    }


def _add_ocp_options(p) -> None:
    from evplan.ocp import Comfort, optimize
    from evplan.ocp.problem import SOLVERS

    c = Comfort()
    p.add_argument(
        "--solver",
        choices=SOLVERS,
        default=_defaults(optimize)["solver"],
        help="NLP solver (default: %(default)s; FATROP rejects this formulation)",
    )
    p.add_argument(
        "--max-acceleration-mps2",
        type=float,
        default=c.max_acceleration_mps2,
        help="comfort bound on acceleration [m/s²] (default: %(default)s)",
    )
    p.add_argument(
        "--max-deceleration-mps2",
        type=float,
        default=c.max_deceleration_mps2,
        help="comfort bound on deceleration, positive [m/s²] (default: %(default)s)",
    )
    p.add_argument(
        "--max-jerk-mps3",
        type=float,
        default=c.max_jerk_mps3 or 0.0,
        help="bound on the change of acceleration [m/s³]; 0: no bound (default: %(default)s)",
    )
    p.add_argument(
        "--comfort-weight",
        type=float,
        default=c.weight,
        help="weight on the integral of acceleration squared; 0: off (default: %(default)s)",
    )
    p.add_argument("--out", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr while solving")


def _add_run_inputs(p) -> None:
    """Vehicle, cycle, start SOC and elevation smoothing: the inputs of one run."""
    from evplan.cycles.road import DEFAULT_ELEVATION_WINDOW_M

    p.add_argument("--vehicle", required=True, help="packaged vehicle name or TOML path")
    p.add_argument("--cycle", required=True, help="packaged cycle name or CSV path")
    p.add_argument(
        "--initial-soc",
        type=float,
        default=None,
        help="SOC at the start, 0-1 (default: from the vehicle file)",
    )
    p.add_argument(
        "--elevation-window-m",
        type=float,
        default=None,
        help="smoothing window for an elevation column [m]; 0: none "
        f"(default: {DEFAULT_ELEVATION_WINDOW_M:g})",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``evplan`` command (defaults read from the library)."""
    from evplan import __version__
    from evplan.driving.driver import design_driver
    from evplan.ocp import default_pareto_times, optimize_lights
    from evplan.ocp.replan import replan
    from evplan.studies import urazel_keskin as paper

    parser = argparse.ArgumentParser(
        prog="evplan",
        description="Battery-electric vehicle energy simulation and eco-driving planning.",
        epilog="Exit codes: 0 done; 1 solver failure or infeasible run; 2 bad input; "
        "3 internal error.",
    )
    parser.add_argument("--version", action="version", version=f"evplan {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser(
        "simulate",
        help="simulate a vehicle following a drive cycle (backward-facing)",
        description="Simulate a vehicle following a drive cycle and write timeseries.csv "
        "and summary.json.",
    )
    _add_run_inputs(sim)
    sim.add_argument("--out", help="output folder for timeseries.csv and summary.json")
    sim.add_argument(
        "--forward",
        action="store_true",
        help="forward-facing: a PI + feedforward driver (designed with python-control) "
        "commands the vehicle; adds tracking, J2951 metrics, stability margins",
    )
    driver = _defaults(design_driver)
    sim.add_argument(
        "--bandwidth-radps",
        type=float,
        default=driver["bandwidth_radps"],
        help="driver loop crossover [rad/s] (with --forward; default: %(default)s)",
    )
    sim.add_argument(
        "--phase-margin-deg",
        type=float,
        default=driver["phase_margin_deg"],
        help="driver phase margin [deg] (with --forward; default: %(default)s)",
    )
    sim.set_defaults(func=_cmd_simulate)

    rng = sub.add_parser(
        "range",
        help="driving range: repeat a cycle until the battery reaches min_soc",
        description="Drive a cycle back to back (SAE J1634 multi-cycle style) from the start "
        "SOC until the battery reaches its lower limit (min_soc) and report the range in km "
        "and the SOC trace.",
    )
    _add_run_inputs(rng)
    rng.add_argument("--out", help="folder for summary.json, per_cycle.csv, soc_trace.csv")
    rng.set_defaults(func=_cmd_range)

    opt = sub.add_parser(
        "optimize",
        help="eco-driving: the speed profile with the smallest SOC drop",
        description="Find the speed profile with the smallest SOC drop for a cycle "
        "(same-schedule: every micro-trip keeps distance and duration; same-stops: stops and "
        "dwell times stay, total time at most --trip-time-s) or a route file.",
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
        type=float,
        help="trip-time limit [s] (same-stops default: the cycle's duration; a logged "
        "--route: the logged time; needed for other routes)",
    )
    lights = _defaults(optimize_lights)
    opt.add_argument(
        "--margin-s",
        type=float,
        default=lights["margin_s"],
        help="routes with traffic lights: pass this far inside every green window [s] "
        "(default: %(default)s)",
    )
    opt.add_argument(
        "--max-sequences",
        type=int,
        default=lights["max_sequences"],
        help="routes with traffic lights: solve every green-window sequence up to this "
        "count, else the nearest ones (default: %(default)s)",
    )
    _add_ocp_options(opt)
    opt.set_defaults(func=_cmd_optimize)

    rp = sub.add_parser(
        "replan",
        help="receding-horizon replanning along a route, with optional disturbances",
        description="Plan the whole route (through its traffic lights), then drive it in "
        "closed loop: every --step-s re-solve a --horizon-s horizon from the measured state "
        "(terminal condition on the full plan), apply its first step to the plant, repeat. "
        "Writes closed_loop.csv (state, command and solve time per step), timeseries.csv, "
        "summary.json and replan.pdf.",
    )
    rp.add_argument(
        "--vehicle",
        default="nissan_leaf_30kwh",
        help="packaged vehicle name or TOML path (default: %(default)s)",
    )
    rp.add_argument("--route", required=True, help="packaged route name or route TOML path")
    rp.add_argument("--trip-time-s", type=float, required=True, help="trip-time limit [s]")
    rdef = _defaults(replan)
    rp.add_argument(
        "--horizon-s",
        type=float,
        default=rdef["horizon_s"],
        help="length of the moving horizon [s] (default: %(default)s)",
    )
    rp.add_argument(
        "--step-s",
        type=float,
        default=rdef["step_s"],
        help="replanning period and horizon interval [s] (default: %(default)s)",
    )
    rp.add_argument(
        "--margin-s",
        type=float,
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
        help="light number LIGHT (1, 2, ...) shifts its timing by SHIFT_S at AT_S (repeatable)",
    )
    _add_ocp_options(rp)
    rp.set_defaults(func=_cmd_replan)

    par = sub.add_parser(
        "pareto",
        help="SOC drop vs trip time (same stops), warm-started sweep",
        description="Solve the same-stops problem for a range of trip-time limits.",
    )
    par.add_argument("--vehicle", required=True, help="packaged vehicle name or TOML path")
    par.add_argument("--cycle", required=True, help="packaged cycle name or CSV path")
    par.add_argument(
        "--points",
        type=int,
        default=_defaults(default_pareto_times)["points"],
        help="number of trip-time limits (default: %(default)s)",
    )
    par.add_argument(
        "--trip-times-s",
        help="comma-separated limits [s] (default: a range "
        "from just above the fastest feasible time to 1.3 x the cycle)",
    )
    _add_ocp_options(par)
    par.set_defaults(func=_cmd_pareto)

    rep = sub.add_parser(
        "reproduce",
        help="reproduce Urazel & Keskin: three cycles, CSV/JSON and a PDF report",
        description="Simulate the paper vehicle on NEDC, UDDS and the NREL Class 3 cycle "
        "(the packaged surrogate unless --nrel-class3 gives the real DriveCAT CSV) and write "
        "paper_reproduction.pdf, comparison.csv and <cycle>/timeseries.csv + summary.json.",
    )
    rep.add_argument("--out", required=True, help="output folder")
    rep.add_argument(
        "--nrel-class3", metavar="PATH", help="the real NREL DriveCAT 'Class 3' cycle as CSV"
    )
    rep.add_argument(
        "--vehicle",
        default=paper.PAPER_VEHICLE,
        help="paper vehicle, name or TOML path (default: %(default)s)",
    )
    rep.set_defaults(func=_cmd_reproduce)

    cal = sub.add_parser(
        "calibrate",
        help="estimate vehicle parameters from reported figures",
        description="Estimate vehicle parameters from target figures (peak powers, currents, "
        "SOC drop per cycle) by a CasADi/IPOPT fit over the simulation model, with a "
        "reference vehicle as prior and plausible bounds. Prints the fit per target and the "
        "identifiability of each parameter.",
    )
    cal.add_argument(
        "--reference",
        default="nissan_leaf_30kwh",
        help="prior vehicle, name or TOML path (default: %(default)s)",
    )
    cal.add_argument(
        "--targets",
        default=paper.PAPER_TARGETS,
        help="target figures: packaged name or TOML path (default: %(default)s)",
    )
    cal.add_argument("--cycles", help="comma-separated target cycles to use (default: all)")
    cal.add_argument(
        "--cycle",
        action="append",
        metavar="KEY=NAME_OR_PATH",
        help="trace to use for a target cycle key (repeatable)",
    )
    cal.add_argument("--parameters", help="comma-separated dotted parameter names to estimate")
    cal.add_argument(
        "--objective",
        choices=["least-squares", "minimax"],
        default="least-squares",
        help="least squares with the prior, or the largest relative miss (default: %(default)s)",
    )
    cal.add_argument(
        "--constant-ocv",
        action="store_true",
        help="hold the open-circuit voltage constant (its mean over SOC), as the paper does",
    )
    cal.add_argument(
        "--dt-s",
        type=float,
        default=paper.PAPER_TIME_STEP_S,
        help="time step the cycles are resampled to [s] (default: the paper study's, %(default)s)",
    )
    cal.add_argument("--name", help="name of the calibrated vehicle (default: file stem)")
    cal.add_argument(
        "--description",
        default="calibrated vehicle",
        help="description in the file's [meta] (default: %(default)s)",
    )
    cal.add_argument("--out", help="write the calibrated vehicle TOML here")
    cal.set_defaults(func=_cmd_calibrate)

    cyc = sub.add_parser("cycles", help="list or inspect drive cycles")
    cyc.add_argument("action", choices=["list", "show"])
    cyc.add_argument("name", nargs="?", help="cycle name or CSV path (for show)")
    cyc.set_defaults(func=_cmd_cycles)

    veh = sub.add_parser(
        "vehicles",
        help="list, inspect or start vehicles",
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
    imp.add_argument("--gear-ratio", type=float, help="single-speed reduction ratio (default 9)")
    imp.add_argument(
        "--peak-torque-nm",
        type=float,
        help="motor peak torque [N m] (default: peak power at a third of the maximum speed)",
    )
    imp.add_argument(
        "--max-speed-rpm", type=float, help="motor maximum speed [rpm] (default 12000)"
    )
    imp.add_argument("--pack-voltage-v", type=float, help="nominal pack voltage [V] (default 360)")
    imp.add_argument("--cells-in-series", type=int, help="cells in series (default 96)")
    veh.set_defaults(func=_cmd_vehicles)

    swp = sub.add_parser(
        "sweep",
        help="run a study file (vehicles x cycles x parameter grid) on Dask",
        description="Run a study (TOML; see evplan.studies.sweep) on a local Dask cluster "
        "(one worker process per core) or an existing one (--scheduler). Writes "
        "results.csv/.parquet, the study file and provenance; a re-run into the same folder "
        "skips what is done.",
    )
    swp.add_argument("study", help="the study TOML file")
    swp.add_argument("--out", required=True, help="output folder")
    swp.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://HOST:8786)")
    swp.add_argument("--fresh", action="store_true", help="forget earlier results, run all")
    swp.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    swp.set_defaults(func=_cmd_sweep)

    rou = sub.add_parser("routes", help="list or inspect eco-driving routes")
    rou.add_argument("action", choices=["list", "show"])
    rou.add_argument("name", nargs="?", help="route name or TOML path (for show)")
    rou.set_defaults(func=_cmd_routes)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (see the module docstring)."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", EvplanWarning)
            code = int(args.func(args) or 0)
        _warn(" ".join(str(w.message).split()) for w in caught)
        return code
    except EvplanError as exc:
        msg = " ".join(str(exc).split())
        print(f"evplan: error: {msg}", file=sys.stderr)
        return EXIT_FAILED if isinstance(exc, InfeasibleError) else EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("evplan: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the output was piped into a reader that closed (e.g. head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:  # a bug: one line, not a traceback (EVPLAN_DEBUG=1 shows it)
        if os.environ.get("EVPLAN_DEBUG"):
            raise
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:500]
        print(
            f"evplan: internal error (please report it; EVPLAN_DEBUG=1 shows details): {msg}",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
