"""PDF pages for eco-driving through traffic lights (and for receding-horizon replanning)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from evplan.reports import figures as F
from evplan.reports.eco import audit_page, eco_footer, summary_page
from evplan.reports.pdf import now_text, software_versions
from evplan.units import mps_to_kmh, s_to_ms, w_to_kw

if TYPE_CHECKING:
    from evplan.ocp.lights import LightsResult
    from evplan.routes import Route

#: Signal colours of the distance-time bands.
SIGNAL = {"green": "#2ca02c", "amber": "#ffbf00", "red": "#d62728"}
#: Drive name -> short name for tables.
SHORT = {
    "optimal": "eco optimum",
    "stop_at_red": "rule driver",
    "lights_blind": "lights-blind optimum",
}
#: Drive name -> (label, colour).
DRIVES = {
    "optimal": ("eco optimum through the lights", F.COLORS["optimal"]),
    "stop_at_red": ("rule driver: at the limit, stops at red", F.COLORS["baseline"]),
    "lights_blind": ("lights-blind optimum, stopping at red", "#9467bd"),
    "closed_loop": ("receding-horizon closed loop", "#e377c2"),
    "hindsight": ("hindsight optimum (disturbances known)", "#ff7f0e"),
    "plan": ("full-horizon plan", F.COLORS["optimal"]),
}


def signal_bands(ax, route: Route, t_max_s: float, *, km: bool = False) -> None:
    """Each light's phases as a coloured bar at its position on a time (x) - distance (y)
    plane; green windows a thick green bar, amber and red thinner."""
    scale = 1e-3 if km else 1.0
    for lt in route.lights:
        y = lt.position_m * scale
        k0 = math.floor(-lt.offset_s / lt.cycle_s) - 1
        k = k0
        while lt.offset_s + k * lt.cycle_s < t_max_s:
            t0 = lt.offset_s + k * lt.cycle_s
            for name, dur, lw in (
                ("green", lt.green_s, 5),
                ("amber", lt.amber_s, 3),
                ("red", lt.red_s, 3),
            ):
                a, b = max(t0, 0.0), min(t0 + dur, t_max_s)
                if b > a:
                    ax.plot([a, b], [y, y], color=SIGNAL[name], lw=lw, solid_capstyle="butt")
                t0 += dur
            k += 1
        ax.annotate(
            lt.label(),
            (t_max_s, y),
            xytext=(3, 0),
            textcoords="offset points",
            fontsize=F.NOTE_PT,
            va="center",
        )


def _drives(res: LightsResult) -> list[tuple[str, object]]:
    out = [("stop_at_red", res.rule)]
    if res.blind is not None and res.blind.success:
        out.append(("lights_blind", res.blind.simulation))
    if res.success:
        out.append(("optimal", res.optimum.simulation))
    return out


def distance_time_page(res: LightsResult) -> Figure:
    """The drives on the distance-time plane through the signal phases."""
    fig = F.new_figure(
        F.A4_LANDSCAPE, title=f"{res.route.name}: the drives through the signal phases"
    )
    ax = fig.subplots()
    drives = _drives(res)
    t_max = max([s.summary["duration_s"] for _, s in drives] + [res.trip_time_limit_s]) * 1.03
    signal_bands(ax, res.route, t_max)
    for name, sim in drives:
        label, color = DRIVES[name]
        ax.plot(
            sim.timeseries["time_s"],
            sim.timeseries["distance_m"],
            color=color,
            lw=1.2,
            label=f"{label} ({sim.summary['duration_s']:.0f} s)",
        )
    for lo, hi in res.windows:  # the chosen windows, margins applied
        ax.axvspan(lo, hi, color=SIGNAL["green"], alpha=0.06, lw=0)
    ax.axvline(res.trip_time_limit_s, color="k", ls="--", lw=0.8)
    ax.annotate(  # left of the line: the limit may be the right edge of the axes
        f"trip-time limit {res.trip_time_limit_s:.0f} s",
        (res.trip_time_limit_s, 0),
        xytext=(-3, 3),
        textcoords="offset points",
        fontsize=8,
        ha="right",
    )
    ax.set_xlim(0, t_max)
    ax.set_ylim(0, res.route.length_m * 1.02)
    ax.set_xlabel("Time [s]")
    ax.set_ylabel("Distance [m]")
    ax.grid(True, lw=0.3)
    F.legend(ax)
    ax.set_title(
        "Bars at each light: green, amber, red; pale columns: the chosen passing windows "
        f"(green, {res.margin_s:g} s margins, cut to what the trip can reach)",
        loc="left",
        fontsize=F.PANEL_PT,
    )
    return fig


def speed_distance_page(res: LightsResult) -> Figure:
    """Speed against distance for the three drives, lights and limits marked."""
    fig = F.new_figure(
        F.A4_LANDSCAPE, title=f"{res.route.name}: speed and battery power along the route"
    )
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    route = res.route
    s = np.linspace(0, route.length_m, 2000)
    ax1.plot(s, mps_to_kmh(route.limit_at(s)), color="k", ls="--", lw=0.8, label=route.limit_label)
    for name, sim in _drives(res):
        label, color = DRIVES[name]
        ts = sim.timeseries
        ax1.plot(ts["distance_m"], mps_to_kmh(ts["speed_mps"]), color=color, lw=1, label=label)
        ax2.plot(ts["distance_m"], w_to_kw(ts["battery_power_w"]), color=color, lw=0.8)
    for ax in (ax1, ax2):
        for lt in route.lights:
            ax.axvline(lt.position_m, color=SIGNAL["red"], lw=0.6, ls=":")
        for x, _ in route.stops:
            ax.axvline(x, color="k", lw=0.6, ls=":")
        ax.grid(True, lw=0.3)
    ax1.set_ylabel("Speed [km/h]")
    ax2.set_ylabel("Battery power [kW]")
    ax2.set_xlabel("Distance [m]  (red dotted: lights; black dotted: stops)")
    F.legend(ax1)
    return fig


def lights_summary_page(res: LightsResult) -> Figure:
    """What was compared: the three drives, the window choice and the sequences tried."""
    fig = F.new_figure(
        F.A4_LANDSCAPE,
        title=f"Eco-driving through traffic lights: {res.route.name}, {res.vehicle.name}, "
        f"trip-time limit {res.trip_time_limit_s:.0f} s",
    )
    gs = fig.add_gridspec(3, 1, height_ratios=[0.75, 0.8, 1.65])
    s = res.summary()
    vers = software_versions()
    head = [
        f"Window choice: {res.method}.",
        f"Each light is passed only while green, {res.margin_s:g} s from either end of the "
        "window (amber counts as red); the re-simulated drive is checked at every light.",
    ]
    if res.success:
        head.append(
            "Saving of the optimum (its SOC drop, re-simulated, in "
            f"{s['duration_s']:.0f} s): "
            + "; ".join(
                _against(s, name, what, stops)
                for name, what, stops in (
                    ("stop_at_red", "the rule driver", res.rule_stops),
                    ("lights_blind", "the lights-blind optimum", res.blind_stops),
                )
                if s[f"{name}_soc_drop"] is not None
            )
            + f"; the optimum stops at {int(s['optimal_red_light_stops'])} lights."
        )
    else:
        head.append(f"FAILED: {res.optimum.message}")
    head += ["", f"Run {now_text()}; evplan {vers['evplan']}, casadi {vers['casadi']}"]
    F.text_block(fig.add_subplot(gs[0]), head, fontsize=9)
    comp = res.comparison()
    rows = []
    for name in comp.index:
        r = comp.loc[name]
        rows.append(
            [
                SHORT[name],
                f"{r['trip_time_s']:.0f}",
                f"{r['soc_drop'] * 100:.4f}",
                f"{r['energy_wh_per_km']:.1f}",
                f"{int(r['red_light_stops'])}",
                f"{round(-r['saving_of_optimal_percent'], 1) + 0.0:+.1f}",  # no "-0.0"
            ]
        )
    F.draw_table(
        fig.add_subplot(gs[1]),
        rows,
        [
            "drive",
            "trip time [s]",
            "SOC drop [%-pt]",
            "energy [Wh/km]",
            "red-light stops",
            "the optimum's SOC drop against it: change [%] (negative: less)",
        ],
        fontsize=8,
        title="The three drives (SOC drops re-simulated)",
    )
    cand = res.candidates
    wcols = [c for c in cand.columns if c.startswith("window_")]
    best = None
    if res.success and len(cand):
        best = int(cand["soc_drop"].idxmin())
    rows = []
    for i, r in _shown(cand, best, SHOWN_ROWS).iterrows():
        mark = " ◀ chosen" if i == best else ""
        relaxed = r.get("role") == "relaxation"
        if not r["success"]:
            drop = f"failed: {r['status']}"
        elif relaxed:  # a node of the branch and bound: its NLP optimum, a lower bound
            drop = f"≥ {r['predicted_soc_drop'] * 100:.4f} (bound)"
        elif r.get("search_soc_drop") == r.get("search_soc_drop") and mark:  # not nan
            # on the search's footing (the smoothed NLP) too, to compare with the bounds
            drop = f"{r['soc_drop'] * 100:.4f}{mark} (NLP {r['search_soc_drop'] * 100:.4f})"
        else:
            drop = f"{r['soc_drop'] * 100:.4f}{mark}"
        rows.append(
            [
                *[str(r[c]) for c in wcols],
                drop,
                f"{int(r['iterations'])}",
                f"{r['solve_time_s']:.2f}",
            ]
        )
    if rows:
        names = [lt.label() for lt in res.route.lights]
        searched = "role" in cand and (cand["role"] == "relaxation").any()
        what = (
            f"NLP solves of the window search ({len(cand)}; {res.n_sequences} feasible "
            "sequences; 'free': that light not bounded; bounds and 'NLP' on the smoothed "
            "model, the chosen drop re-simulated"
            if searched
            else f"Window sequences solved ({len(cand)} of {res.n_sequences} feasible"
        )
        F.draw_table(
            fig.add_subplot(gs[2]),
            rows,
            [f"{n}: pass in [s]" for n in names] + ["SOC drop [%-pt]", "iterations", "solve [s]"],
            fontsize=F.NOTE_PT,
            title=what
            + (f", {len(rows)} shown with the chosen)" if len(cand) > SHOWN_ROWS else ")"),
        )
    return fig


#: Rows of the window table on the first page (the chosen one always among them).
SHOWN_ROWS = 12


def _shown(cand, best, n: int):
    """The first ``n`` rows of ``cand``, the chosen row ``best`` always among them."""
    if len(cand) <= n or best is None or best < n:
        return cand.head(n)
    return pd.concat([cand.head(n - 1), cand.loc[[best]]])


def _against(s: dict, name: str, what: str, stops: int) -> str:
    """The optimum's saving against one baseline, with the baseline's trip time (a time
    other than the optimum's is said), or why no saving is quoted."""
    t, t_opt = s[f"{name}_trip_time_s"], s["duration_s"]
    when = f"{t:.0f} s" + (
        "" if abs(t - t_opt) <= max(0.5, 0.005 * t_opt) else ", another trip time"
    )
    if s[f"saving_vs_{name}_percent"] is None:
        return f"none quoted against {what} ({when}): it breaks a rule"
    return (
        f"{round(s[f'saving_vs_{name}_percent'], 1) + 0.0:.1f} % against {what} ({when}, "
        f"{stops} red-light stops)"
    )


def write_lights_report(res: LightsResult, path: str | Path) -> int:
    """PDF of a traffic-light solve: comparison, distance-time plane, speed against
    distance, then the optimum's summary and energy audit."""
    from evplan.reports.pdf import write_pdf

    def pages():
        yield lights_summary_page(res)
        yield distance_time_page(res)
        yield speed_distance_page(res)
        if res.success:
            yield summary_page(res.optimum, f"The optimum in detail: {res.route.name}", res.route)
            yield audit_page(res.optimum)

    return write_pdf(
        path,
        pages(),
        title=f"evplan traffic lights {res.route.name}",
        footer=eco_footer(res.optimum, res.route) + " · traffic lights",
    )


# ---------------------------------------------------------------- replanning
def replan_summary_page(res) -> Figure:
    """The closed loop against the full-horizon plan, and the per-replan solve times."""
    fig = F.new_figure(
        F.A4_LANDSCAPE,
        title=f"Receding-horizon replanning: {res.route.name}, {res.vehicle.name}, "
        f"trip-time limit {res.trip_time_limit_s:.0f} s",
    )
    gs = fig.add_gridspec(2, 2, height_ratios=[1, 1.2])
    s = res.summary()
    vers = software_versions()
    dist = s["disturbances"] or ["none"]
    lines = [
        f"Horizon {res.horizon_s:g} s at {res.step_s:g} s steps, re-solved every step from "
        "the measured state, warm-started from the previous plan shifted by one step.",
        "Terminal condition: on the full-horizon plan (position and speed equal; "
        "L1-softened), at the horizon end or the plan's arrival.",
        "Disturbances (unknown to the planner): " + "; ".join(dist),
        "",
    ]
    if res.success:
        lines += [
            f"Closed loop: SOC drop {s['soc_drop'] * 100:.4f} %-pt in {s['duration_s']:.0f} s; "
            f"full-horizon plan {s['plan_soc_drop'] * 100:.4f} %-pt in "
            f"{s['plan_duration_s']:.0f} s: energy gap {s['energy_gap_percent']:+.2f} %",
            f"Replans: {s['replans']} ({s['replans_failed']} failed, each then drove on the "
            f"previous plan); solve time median {s_to_ms(s['solve_time_median_s']):.1f} ms, 95th "
            f"percentile {s_to_ms(s['solve_time_p95_s']):.1f} ms, max "
            f"{s_to_ms(s['solve_time_max_s']):.1f} ms; {s['iterations_median']:.0f} solver "
            "iterations (median)",
        ]
        if res.grid_reserve_s > 0:
            lines.append(
                f"The plan ends {res.grid_reserve_s:g} s inside the limit: what the "
                f"{res.step_s:g}-s grid can cost (a sample's wait and the dwell rounded up to "
                "whole steps at each stop sign, the wait for a sample at the end)."
            )
        if res.resolve_lag_m is not None:
            rs = (
                f"{s['resolves']} re-solve{'s' if s['resolves'] > 1 else ''} "
                f"({s['resolves_succeeded']} succeeded), "
                f"median {s_to_ms(s['resolve_time_median_s']):.0f} ms, max "
                f"{s_to_ms(s['resolve_time_max_s']):.0f} ms, build included"
                if s["resolves"]
                else "none was needed"
            )
            lines.append(
                f"Rest of the trip re-solved from the measured state when {res.resolve_lag_m:g} m "
                f"off the tracked plan or a light ahead changed its timing: {rs}."
            )
        hs, ref = res.hindsight, res.hindsight_plan
        if hs is not None:
            lines.append(
                f"Hindsight optimum (the disturbances known; {hs.green_phases}, "
                f"stop times and trip time kept, the lowest of the loop's, the plan's and their "
                f"neighbouring green phases): "
                f"{hs.soc_drop * 100:.4f} %-pt, against "
                f"{ref.soc_drop * 100:.4f} for the undisturbed plan solved the same way. Of "
                f"that: not knowing cost {res.cost_of_not_knowing_percent:+.2f} %, the "
                f"disturbances {res.cost_of_disturbances_percent:+.2f} %."
                if res.cost_of_not_knowing_percent == res.cost_of_not_knowing_percent
                else f"Hindsight optimum: {hs.message or ref.message}."
            )
        if s["lights_passed_on_green"] is not None:
            lines.append(
                "Every light passed on green."
                if s["lights_passed_on_green"]
                else "A LIGHT WAS PASSED ON RED OR AMBER (see crossings)."
            )
    else:
        why = "the battery was depleted" if s["depleted"] else "it did not reach the end"
        lines.append(f"FAILED: {why}.")
    lines += ["", f"Run {now_text()}; evplan {vers['evplan']}, casadi {vers['casadi']}"]
    F.text_block(fig.add_subplot(gs[0, :]), lines, fontsize=9)
    tr = res.trace
    ax = fig.add_subplot(gs[1, 0])
    ax.plot(tr["time_s"], s_to_ms(tr["solve_time_s"]), color=F.COLORS["speed"], lw=0.8)
    bad = tr[~tr["success"]]
    if len(bad):  # (no legend entry for failures that did not happen)
        ax.plot(
            bad["time_s"],
            s_to_ms(bad["solve_time_s"]),
            "x",
            color=F.COLORS["power"],
            label="failed replan",
        )
    if "resolve_time_s" in tr:
        rs = tr[tr["resolve_time_s"] > 0]
        if len(rs):
            ax.plot(
                rs["time_s"],
                s_to_ms(rs["resolve_time_s"]),
                "o",
                ms=3,
                color=F.COLORS["soc"],
                label="re-solve of the rest of the trip",
            )
    ax.axhline(100, color="k", ls="--", lw=0.8)
    ax.annotate("100 ms goal", (0, 100), xytext=(3, -10), textcoords="offset points", fontsize=8)
    ax.set_ylim(0, max(ax.get_ylim()[1], 115))
    ax.set_xlabel("Time [s]")
    ax.set_ylabel("Solve time per replan [ms]")
    ax.grid(True, lw=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax2 = fig.add_subplot(gs[1, 1])
    ax2.hist(s_to_ms(tr["solve_time_s"]), bins=40, color=F.COLORS["speed"])
    ax2.set_xlabel("Solve time per replan [ms]")
    ax2.set_ylabel("Replans")
    ax2.grid(True, lw=0.3)
    return fig


def replan_drive_page(res) -> Figure:
    """Distance-time plane (signal bands) and speed: closed loop against the plan."""
    fig = F.new_figure(
        F.A4_LANDSCAPE, title=f"{res.route.name}: the closed loop against the full-horizon plan"
    )
    ax1, ax2 = fig.subplots(1, 2)
    plan = res.plan.simulation.timeseries
    runs = [("plan", plan)]
    if res.simulation is not None:
        runs.append(("closed_loop", res.simulation.timeseries))
    if res.hindsight is not None and res.hindsight.success:
        runs.append(("hindsight", res.hindsight.simulation.timeseries))
    t_max = max(float(r["time_s"].iloc[-1]) for _, r in runs) * 1.03
    if res.route.lights:  # as known at the end: timing shifts applied
        signal_bands(ax1, res.final_route, t_max)
    for name, ts in runs:
        label, color = DRIVES[name]
        ax1.plot(ts["time_s"], ts["distance_m"], color=color, lw=1.1, label=label)
        ax2.plot(ts["time_s"], mps_to_kmh(ts["speed_mps"]), color=color, lw=1, label=label)
    for d in res.disturbances:
        if d.kind != "light":
            for ax in (ax1, ax2):
                ax.axvspan(d.start_s, d.end_s, color="0.5", alpha=0.15, lw=0)
        else:
            ax1.axvline(d.start_s, color="0.4", ls=":", lw=0.8)
            ax1.annotate(
                f"light {d.light} {d.value:+g} s",
                (d.start_s, 0.02),
                xycoords=("data", "axes fraction"),
                xytext=(2, 0),
                textcoords="offset points",
                fontsize=F.NOTE_PT,
                color="0.3",
            )
    ax1.set_xlim(0, t_max)
    ax1.set_xlabel("Time [s]")
    ax1.set_ylabel("Distance [m]")
    ax1.set_title("Distance-time plane (grey: disturbances)", loc="left", fontsize=10)
    ax2.set_xlabel("Time [s]")
    ax2.set_ylabel("Speed [km/h]")
    ax2.set_title("Speed", loc="left", fontsize=10)
    for ax in (ax1, ax2):
        ax.grid(True, lw=0.3)
    F.legend(ax2)  # one legend for both panels (the same drives, the same colours)
    return fig


def write_replan_report(res, path: str | Path) -> int:
    """PDF of a receding-horizon run: summary with solve times, then the drive."""
    from evplan.reports.pdf import write_pdf

    def pages():
        yield replan_summary_page(res)
        yield replan_drive_page(res)

    footer = eco_footer(res.plan, res.route) + " · receding horizon"
    return write_pdf(path, pages(), title=f"evplan replanning {res.route.name}", footer=footer)
