"""PDF pages for eco-driving results (single solves and Pareto fronts)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from evplan.ocp.result import bounds_text
from evplan.reports import figures as F
from evplan.reports.pdf import now_text, software_versions
from evplan.units import m_to_km, mps_to_kmh, w_to_kw

if TYPE_CHECKING:
    from evplan.ocp import OcpResult, ParetoResult
    from evplan.routes import Route


_SIGNALS = (
    ("speed_mps", mps_to_kmh(1.0), "Speed [km/h]"),
    ("battery_power_w", w_to_kw(1.0), "Battery power [kW]"),
    ("battery_current_a", 1.0, "Battery current [A]"),
    ("soc", 100.0, "SOC [%]"),
)


def _ref_label(res: OcpResult) -> str:
    """What the optimum is compared with: the cycle, a route's reference or logged drive."""
    return res.baseline_name


def _stats_lines(res) -> list[str]:
    s = res.summary()
    b = s.get("bounds") or {}
    lines = [
        f"Mode: {res.mode}   vehicle: {res.vehicle.name}   trip: {res.name}",
        f"Solver: {res.solver}, {s['status']}, {s['iterations']} iterations, "
        f"solve {s['solve_time_s']:.2f} s (NLP build {s['build_time_s']:.2f} s)",
        f"Start: {res.initial_guess}",
        f"Trip time {s['duration_s']:.1f} s, distance {m_to_km(s['distance_m']):.3f} km",
        f"SOC drop: optimal (predicted) {s['predicted_soc_drop'] * 100:.4f} %-pt, re-simulated "
        f"{(s['soc_drop'] or 0) * 100:.4f} %-pt (mismatch "
        f"{(s['mismatch_percent'] or 0):+.3f} % of the drop)",
    ]
    if s["baseline_soc_drop"] is not None:
        ref = res.baseline.cycle
        what = ref.provenance if res.mode == "route" else f"the cycle {ref.name} as driven"
        lines.append(f"Reference: {what}")
        lines += ["  " + line for line in res.baseline_lines()]
    if b:
        lines.append(f"Lower bounds: {bounds_text(b)}")
    lines += res.hvac_lines()
    if s.get("precondition_grid_energy_wh") is not None:
        lines.append(
            f"Preconditioned {s['precondition_min']:g} min at up to {s['precondition_kw']:g} kW "
            f"before departure: {s['precondition_grid_energy_wh']:.0f} Wh from the grid (not "
            "the battery)"
        )
    lines.append(
        f"Comfort weight: {res.comfort_weight:g}"
        + (f" (term {res.comfort_term:.4g} in the objective)" if res.comfort_weight else " (off)")
    )
    return lines


def summary_page(res: OcpResult, title: str, route: Route | None = None) -> Figure:
    fig = F.new_figure(F.A4_LANDSCAPE, title=title)
    gs = fig.add_gridspec(2, 1, height_ratios=[1, 1.4])
    ax = fig.add_subplot(gs[0])
    vers = software_versions()
    F.text_block(
        ax,
        [
            *(_stats_lines(res) if res.success else [f"FAILED: {res.message or res.status}"]),
            *(f"Route: {note}" for note in (route.notes if route is not None else ())),
            "",
            f"Run {now_text()}; evplan {vers['evplan']}, casadi {vers['casadi']}",
        ],
        fontsize=9,
    )
    if res.success and res.baseline is not None:
        comp = res.comparison()
        same = "same_time_baseline" in comp.index
        ref = _ref_label(res)
        if not res.same_time_as_baseline:
            ref += f" ({comp.loc['baseline', 'trip_time_s']:.0f} s: another trip time)"
        short = " - battery run down: a shorter drive"  # no saving quoted (the text says)
        header = [
            "",
            ref + (short if res.baseline.summary["depleted"] else ""),
            "optimal",
            "change [%]",
        ]
        if same:
            header += [
                f"reference at the optimum's trip time "
                f"({comp.loc['same_time_baseline', 'trip_time_s']:.0f} s)"
                + (short if res.same_time_baseline.summary["depleted"] else ""),
                "change [%]",
            ]
        rows = []
        for col, (name, scale, digits) in _COMPARISON_ROWS.items():
            b, o = comp.loc["baseline", col] * scale, comp.loc["optimal", col] * scale
            row = [name, _fmt(b, digits), _fmt(o, digits), _fmt(_change(o, b), 1, signed=True)]
            if same:
                r = comp.loc["same_time_baseline", col] * scale
                row += [_fmt(r, digits), _fmt(_change(o, r), 1, signed=True)]
            rows.append(row)
        F.draw_table(
            fig.add_subplot(gs[1]),
            rows,
            header,
            fontsize=F.BODY_PT,
            col_widths=[0.28, 0.17, 0.12, 0.1, 0.23, 0.1] if same else [0.34, 0.26, 0.2, 0.2],
            title="Reference vs optimal: change [%] = (optimal − reference)/|reference|, "
            "negative: less",
        )
    return fig


def _change(new: float, old: float) -> float:
    """(new − old)/|old| [%] (NaN for a zero reference)."""
    return 100 * (new - old) / abs(old) if old else float("nan")


#: The comparison table: column of OcpResult.comparison -> (label with unit, scale, digits).
_COMPARISON_ROWS = {
    "trip_time_s": ("trip time [s]", 1.0, 0),
    "distance_m": ("distance [km]", 1e-3, 3),
    "soc_drop": ("SOC drop [%-pt]", 100.0, 3),
    "energy_wh_per_km": ("energy, battery terminals [Wh/km]", 1.0, 1),
    "max_battery_power_w": ("peak battery power [kW]", 1e-3, 1),
    "max_battery_current_a": ("peak discharge current [A]", 1.0, 1),
    "min_battery_current_a": ("peak charge current [A]", -1.0, 1),  # as a magnitude
}


def _fmt(x: float, digits: int, *, signed: bool = False) -> str:
    """A number for a table: fixed digits, no "−0.0"."""
    if not np.isfinite(x):
        return "–"
    text = f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"
    return text.replace("+0.0", "0.0").replace("-0.0", "0.0") if float(text) == 0 else text


def overlay_page(res: OcpResult) -> Figure:
    what = f"{_ref_label(res)} vs eco-driving optimum" if res.baseline else "eco-driving optimum"
    fig = F.new_figure(F.A4_LANDSCAPE, title=f"{res.name}: {what}, against time")
    axes = fig.subplots(len(_SIGNALS), 1, sharex=True)
    for ax, (col, scale, lab) in zip(axes, _SIGNALS, strict=True):
        if res.baseline is not None:
            F.plot_series(
                ax,
                res.baseline.timeseries,
                col,
                scale=scale,
                unit_label=lab,
                color=F.COLORS["baseline"],
                name=_ref_label(res),
            )
        F.plot_series(
            ax,
            res.simulation.timeseries,
            col,
            scale=scale,
            unit_label=lab,
            color=F.COLORS["optimal"],
            name="optimal",
        )
        ax.label_outer()
    F.legend(axes[0])
    return fig


def distance_page(res: OcpResult, route: Route | None = None) -> Figure:
    """Speed, acceleration and jerk against distance, stops marked, comfort bounds drawn."""
    fig = F.new_figure(F.A4_LANDSCAPE, title=f"{res.name}: the drive against distance")
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    runs = [("optimal", res.simulation, F.COLORS["optimal"])]
    if res.baseline is not None:
        runs.insert(0, (_ref_label(res), res.baseline, F.COLORS["baseline"]))
    for name, run, color in runs:
        ts = run.timeseries
        d, v = m_to_km(ts["distance_m"].to_numpy()), ts["speed_mps"].to_numpy()
        a = ts["acceleration_mps2"].to_numpy()
        t = ts["time_s"].to_numpy()
        jerk = np.r_[0.0, np.diff(a) / np.maximum(np.diff(t), 1e-9)]
        ax1.plot(d, mps_to_kmh(v), color=color, lw=1, label=name)
        ax2.plot(d, a, color=color, lw=0.8, label=name)
        ax3.plot(d, jerk, color=color, lw=0.6, label=name)
    stops = _stop_positions_km(res, route)
    for ax in (ax1, ax2, ax3):
        for x in stops:
            ax.axvline(x, color=F.COLORS["power"], lw=0.6, ls=":")
        ax.grid(True, lw=0.3)
    if route is not None:
        s = np.linspace(0, route.length_m, 2000)
        ax1.plot(
            m_to_km(s),
            mps_to_kmh(route.limit_at(s)),
            color="k",
            ls="--",
            lw=0.8,
            label=route.limit_label,
        )
    c = res.comfort
    F.mark_level(ax2, c.max_acceleration_mps2, f"+{c.max_acceleration_mps2:g} m/s² bound")
    F.mark_level(ax2, -c.max_deceleration_mps2, f"−{c.max_deceleration_mps2:g} m/s² bound")
    if c.max_jerk_mps3 is not None:
        F.mark_level(ax3, c.max_jerk_mps3, f"±{c.max_jerk_mps3:g} m/s³ bound (within a drive)")
        F.mark_level(ax3, -c.max_jerk_mps3, "")
    ax1.set_ylabel("Speed [km/h]")
    ax2.set_ylabel("Acceleration [m/s²]")
    ax3.set_ylabel("Jerk [m/s³]")
    ax3.set_xlabel("Distance [km]  (dotted: stops)")
    F.legend(ax1)
    ax3.text(
        0.0,
        -0.42,
        "The jerk bound holds between consecutive intervals of one drive; at a stop the "
        "acceleration steps to zero (the vehicle is held), which is not bounded, so the jerk "
        "spikes there.",
        transform=ax3.transAxes,
        fontsize=8,
        va="top",
    )
    for ax in (ax2, ax3):
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))  # headroom for the labels
    return fig


def _stop_positions_km(res: OcpResult, route: Route | None) -> list[float]:
    if route is not None:
        return [m_to_km(x) for x, _ in route.stops]
    prof = res.simulation.cycle
    d = prof.distance_m
    return [m_to_km(d[s]) for s, _ in prof.microtrip_bounds()[1:]]


def route_page(res: OcpResult, route: Route) -> Figure:
    fig = F.new_figure(F.A4_LANDSCAPE, title=f"Route {route.name}: speed and elevation")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ts = res.simulation.timeseries
    d = ts["distance_m"].to_numpy()
    ax1.plot(d, mps_to_kmh(ts["speed_mps"]), color=F.COLORS["optimal"], label="optimal speed")
    s = np.linspace(0, route.length_m, 2000)
    ax1.plot(s, mps_to_kmh(route.limit_at(s)), color="k", ls="--", lw=0.8, label=route.limit_label)
    for x, _ in route.stops:
        ax1.axvline(x, color=F.COLORS["power"], lw=0.8, ls=":")
    ax1.set_ylabel("Speed [km/h]")
    F.legend(ax1)
    ax1.grid(True, lw=0.3)
    ax1.set_title("Speed along the route (dotted: stops)", loc="left", fontsize=F.PANEL_PT)
    if route.elevation_m:
        ax2.plot(route.elevation_distance_m, route.elevation_m, color="#8c564b")
    ax2.set_ylabel("Elevation [m]")
    ax2.set_xlabel("Distance [m]")
    ax2.grid(True, lw=0.3)
    return fig


def audit_page(res: OcpResult) -> Figure:
    fig = F.new_figure(
        F.A4_LANDSCAPE,
        title=f"{res.name}: energy audit side by side, where the saving comes from"
        if res.baseline is not None
        else f"{res.name}: energy audit of the optimum",
    )
    gs = fig.add_gridspec(2, 1, height_ratios=[1, 1.1])
    audits, dists = {}, {}
    ref = _ref_label(res)
    if res.baseline is not None:
        audits[ref], dists[ref] = (res.baseline.audit, res.baseline.summary["distance_m"])
    audits["optimal"], dists["optimal"] = res.simulation.audit, res.simulation.summary["distance_m"]
    ax = fig.add_subplot(gs[0])
    F.energy_audit_bars(ax, audits, dists)
    if res.baseline is not None:
        rows = []
        for key, name in (
            *F.AUDIT_SINKS,
            ("regenerated_wh", "regenerated"),
            ("battery_internal_wh", "battery (Voc·I)"),
        ):
            b, o = res.baseline.audit[key], res.simulation.audit[key]
            rows.append([name, _fmt(b, 1), _fmt(o, 1), _fmt(o - b, 1, signed=True)])
        F.draw_table(
            fig.add_subplot(gs[1]),
            rows,
            ["energy [Wh]", ref, "optimal", "change [Wh]"],
            fontsize=8,
        )
    return fig


def climate_page(res: OcpResult) -> Figure:
    """A thermal vehicle: cabin and pack temperature and the HVAC's electrical power over
    the trip, the plan against the thermostat on the same speed profile (at its set point
    and holding the band's edge, when the plan chose the HVAC) or against the reference,
    the cabin band shaded."""
    from evplan.model.params import thermal_start

    v = res.vehicle
    planned = res.thermostat_simulation is not None
    cab0, pack0 = thermal_start(v)
    fig = F.new_figure(
        F.A4_LANDSCAPE,
        title=f"{res.name}: cabin climate at {v.environment.ambient_temp_c:g} °C (start: cabin "
        f"{cab0:.1f} °C, pack {pack0:.1f} °C), "
        + ("the planned HVAC against the thermostat" if planned else "thermostat HVAC"),
    )
    gs = fig.add_gridspec(4, 1, height_ratios=[1.0, 1.0, 0.8, 0.5])
    axes = [fig.add_subplot(gs[i]) for i in range(3)]
    runs = [("optimal" + (" (planned HVAC)" if planned else ""), res.simulation, "optimal", "-")]
    if planned:
        runs.append(("thermostat, same speeds", res.thermostat_simulation, "baseline", "--"))
        if res.edge_thermostat_simulation is not None:
            runs.append(
                (
                    "thermostat at the band's edge, same speeds",
                    res.edge_thermostat_simulation,
                    "paper",
                    ":",
                )
            )
    elif res.baseline is not None:
        runs.append((_ref_label(res), res.baseline, "baseline", "-"))
    for name, sim, color, ls in runs:
        ts = sim.timeseries
        kw = {"color": F.COLORS[color], "name": name, "ls": ls}
        F.plot_series(axes[0], ts, "cabin_temp_c", unit_label="Cabin [°C]", **kw)
        F.plot_series(
            axes[1],
            ts,
            "hvac_power_w",
            scale=w_to_kw(1.0),
            unit_label="HVAC, electrical [kW]",
            **kw,
        )
        F.plot_series(axes[2], ts, "pack_temp_c", unit_label="Pack [°C]", **kw)
    ts = res.simulation.timeseries
    axes[1].plot(
        ts["time_s"],
        w_to_kw(ts["pack_hvac_heat_w"]),
        color="#8c564b",
        lw=0.8,
        label="of it: pack conditioning heat (optimal)",
    )
    c = res.comfort
    if c.cabin_band_k is not None:
        t_end = ts["time_s"].iloc[-1]
        lo, hi = v.hvac.set_point_c - c.cabin_band_k, v.hvac.set_point_c + c.cabin_band_k
        axes[0].fill_between(
            [c.cabin_warmup_s, t_end],
            lo,
            hi,
            color="#2ca02c",
            alpha=0.15,
            lw=0,
            label=f"cabin band {lo:g}–{hi:g} °C from {c.cabin_warmup_s:g} s",
        )
    for ax in axes[:2]:
        ax.label_outer()
    F.legend(axes[0])
    F.legend(axes[1])
    s = res.summary()
    lines = [
        f"HVAC electrical energy: optimal {s['hvac_energy_wh']:.0f} Wh of "
        f"{res.simulation.summary['battery_energy_wh']:.0f} Wh from the battery."
    ]
    if planned:
        lines.append(
            f"The thermostat on the same speed profile: SOC drop "
            f"{s['thermostat_soc_drop'] * 100:.3f} %-pt, HVAC {s['thermostat_hvac_energy_wh']:.0f} "
            f"Wh: planning the HVAC {_saves_text(s['heating_saving_percent'])} of the SOC drop. "
            f"A thermostat holding the band's edge: {s['edge_thermostat_soc_drop'] * 100:.3f} "
            f"%-pt: the planned timing {_saves_text(s['heating_saving_vs_edge_percent'])} (the "
            "rest is the lower cabin temperature the band allows). The cabin stays inside its "
            "band on the re-simulated drive (checked)."
        )
    F.text_block(fig.add_subplot(gs[3]), lines)
    return fig


def _saves_text(pct: float) -> str:
    return f"saves {pct:.2f} %" if pct >= 0 else f"uses {-pct:.2f} % more"


def pareto_page(
    results: list[OcpResult],
    title: str,
    *,
    fastest_trip_time_s: float | None = None,
    same_schedule: OcpResult | None = None,
) -> Figure:
    fig = F.new_figure(F.A4_LANDSCAPE, title=title)
    table_in = F.row_height_in(["\n\n\n"], F.NOTE_PT) + len(results) * F.row_height_in(
        [""], F.NOTE_PT
    )
    # the table's share of the page from its rows (the plot keeps what its labels need)
    gs = fig.add_gridspec(2, 1, height_ratios=[max(2.5, 6.0 - table_in), 1.2 * table_in + 0.4])
    ax = fig.add_subplot(gs[0])
    ok = [r for r in results if r.success]
    t = np.array([r.duration_s for r in ok])
    ax.plot(
        t,
        [r.predicted_soc_drop * 100 for r in ok],
        "o-",
        color=F.COLORS["optimal"],
        label="optimum (predicted)",
    )
    ax.plot(
        t, [r.resimulated_soc_drop * 100 for r in ok], "x", color="k", label="optimum re-simulated"
    )
    ax.plot(
        t,
        [r.bounds["same_stops_soc_drop"] * 100 for r in ok],
        "--",
        color="#2ca02c",
        label="same-stops lower bound",
    )
    ax.plot(
        t,
        [r.bounds["no_stop_soc_drop"] * 100 for r in ok],
        ":",
        color="#9467bd",
        label="no-stop lower bound",
    )
    if ok and ok[0].baseline is not None:
        base = ok[0].baseline.summary
        ax.plot(
            [base["duration_s"]],
            [base["soc_drop"] * 100],
            "s",
            color=F.COLORS["power"],
            label=f"reference cycle ({base['soc_drop'] * 100:.3f} %-pt)",
        )
    if same_schedule is not None and same_schedule.success:
        ax.plot(
            [same_schedule.duration_s],
            [same_schedule.resimulated_soc_drop * 100],
            "D",
            color="#ff7f0e",
            label=f"same-schedule optimum ({same_schedule.resimulated_soc_drop * 100:.3f} %-pt)",
        )
    if fastest_trip_time_s is not None:
        ax.axvline(fastest_trip_time_s, color="k", lw=0.8, ls="-.")
        ax.annotate(
            f"fastest feasible trip {fastest_trip_time_s:.0f} s",
            xy=(fastest_trip_time_s, 0.0),
            xycoords=("data", "axes fraction"),
            xytext=(4, 4),
            textcoords="offset points",
            fontsize=F.NOTE_PT,
        )
    ax.set_xlabel("Trip time [s]")
    ax.set_ylabel("SOC drop [%-pt]")
    ax.grid(True, lw=0.3)
    F.legend(ax)
    rows = [
        [
            f"{r.trip_time_limit_s or r.duration_s:.0f}",
            "converged" if r.success else (r.failure or "failed"),
            _fmt(r.resimulated_soc_drop * 100, 4) if r.success else "–",
            _fmt(r.simulation.summary["energy_wh_per_km"], 1) if r.success else "–",
            _fmt(-r.saving_percent, 1, signed=True) if r.success else "–",
            _fmt(r.mismatch_percent, 3, signed=True) if r.success else "–",
            str(r.iterations),
            f"{r.solve_time_s:.2f}",
        ]
        for r in results
    ]
    ref_change = "SOC drop change vs the reference [%] (negative: less)"
    if ok and ok[0].baseline is not None:
        ref_change = (
            "SOC drop change [%] vs the reference cycle "
            f"({ok[0].baseline.summary['duration_s']:.0f} s; negative: less)"
        )
    F.draw_table(
        fig.add_subplot(gs[1]),
        rows,
        [
            "time limit [s]",
            "status",
            "SOC drop [%-pt]",
            "energy [Wh/km]",
            ref_change,
            "mismatch [%]",
            "iterations",
            "solve [s]",
        ],
        col_widths=[0.1, 0.12, 0.1, 0.1, 0.24, 0.1, 0.1, 0.1],
        fontsize=F.NOTE_PT,
    )
    return fig


def write_eco_report(res: OcpResult, path: str | Path, *, route: Route | None = None) -> int:
    """PDF of one eco-driving solve: summary, overlays (or route view), energy audit."""
    from evplan.reports.pdf import write_pdf

    def pages():
        yield summary_page(res, f"Eco-driving: {res.name} ({res.mode})", route)
        if res.success:
            if res.mode != "same-schedule":  # the stops are kept: show it against distance
                yield distance_page(res, route)
            yield overlay_page(res)
            if route is not None:
                yield route_page(res, route)
            if res.vehicle.thermal:
                yield climate_page(res)
            yield audit_page(res)

    return write_pdf(
        path, pages(), title=f"evplan eco-driving {res.name}", footer=eco_footer(res, route)
    )


def write_pareto_report(front: ParetoResult, path: str | Path) -> int:
    """PDF of a Pareto study: the front with bounds (and, when known, the fastest feasible
    trip and the same-schedule optimum), then the tightest and loosest solves."""
    from evplan.reports.pdf import write_pdf

    results = front.points
    fastest_trip_time_s, same_schedule = front.fastest_trip_time_s, front.same_schedule
    ok = [r for r in results if r.success]

    def pages():
        name = results[0].name if results else ""
        yield pareto_page(
            results,
            f"SOC drop vs trip time, same stops: {name} (SOC drops re-simulated; "
            "energy at the battery terminals)",
            fastest_trip_time_s=fastest_trip_time_s,
            same_schedule=same_schedule,
        )
        for r in (ok[:1] + ok[-1:]) if ok else []:
            yield summary_page(
                r,
                f"Pareto point: trip-time limit {r.trip_time_limit_s or r.duration_s:.0f} s "
                "(detail pages: the tightest and the loosest converged points)",
            )
            yield distance_page(r)
            yield overlay_page(r)

    footer = eco_footer(results[0], None) if results else ""
    return write_pdf(path, pages(), title="evplan Pareto front", footer=footer)


def eco_footer(res: OcpResult, route: Route | None) -> str:
    """What a page of an eco-driving report is about (vehicle, trip, flags)."""
    trip = res.name
    if route is not None:
        trip = f"route {route.name}" + (" (invented route)" if route.synthetic else "")
    elif res.baseline is not None:
        trip = f"cycle {res.baseline.cycle.name}"
        trip += " (SURROGATE trace)" if res.baseline.cycle.surrogate else ""
    return f"vehicle {res.vehicle.name} · {trip} · {res.mode}"
