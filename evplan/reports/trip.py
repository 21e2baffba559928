"""The PDF of a trip across charges (``evplan trip``): the plan against its baselines,
then SOC and speed along the route."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from evplan.reports import figures as F
from evplan.reports.pdf import now_text, software_versions, write_pdf
from evplan.units import m_to_km, mps_to_kmh

if TYPE_CHECKING:
    from evplan.ocp.charging import Itinerary, TripPlanResult

#: The plans compared, with their colours.
PLANS = {
    "plan": ("evplan plan", F.COLORS["optimal"]),
    "dp": ("dynamic program (bound)", "#9467bd"),
    "rule": ("rule planner (limits, charge to 80 % when needed)", F.COLORS["baseline"]),
    "fixed": ("fixed {kmh:.0f} km/h, minimal charging", "#ff7f0e"),
}


def _plan_label(res: TripPlanResult, key: str) -> str:
    """The legend label of one of :data:`PLANS` (the fixed cruise's speed filled in)."""
    return PLANS[key][0].format(kmh=res.fixed_cruise_kmh)


_PARTS = (("driving", "#4c72b0"), ("charging", "#55a868"), ("overhead", "#c44e52"))


def _h(seconds: float) -> str:
    h, m = divmod(round(seconds / 60), 60)
    return f"{h} h {m:02d} min"


def _itineraries(res: TripPlanResult) -> dict[str, Itinerary]:
    return {k: getattr(res, k) for k in PLANS if getattr(res, k) is not None}


def summary_page(res: TripPlanResult) -> Figure:
    p = res.plan
    fig = F.new_figure(
        F.A4_LANDSCAPE,
        title=f"Trip across charges: {res.route.name} "
        f"({m_to_km(res.route.length_m):.0f} km) for {res.vehicle.name}",
    )
    gs = fig.add_gridspec(2, 1, height_ratios=[1.0, 1.0])
    vers = software_versions()
    s = res.summary()
    goal = "the least total time" if res.objective == "time" else "the least driving energy"
    if res.latest_arrival_s is not None:
        goal += f", arriving within {_h(res.latest_arrival_s)}"
    lines = [
        f"Objective: {goal}.",
        f"Total {_h(p.total_time_s)} ({p.total_time_s / 60:.1f} min): driving "
        f"{p.leg_time_s.sum() / 60:.1f} min, charging {p.charge_s.sum() / 60:.1f} min at "
        f"{p.stops_made} stop{'' if p.stops_made == 1 else 's'}, stop overhead "
        f"{p.overhead_s.sum() / 60:.1f} min; driving energy {p.energy_wh / 1000:.1f} kWh. "
        "Arrival SOC "
        f"{p.arrival_soc[-1] * 100:.1f} % (re-simulated "
        f"{s['resimulated_arrival_soc'] * 100:.1f} %; lowest on the way "
        f"{s['resimulated_min_soc'] * 100:.1f} %, reserve {res.reserve_soc * 100:.0f} %).",
        f"Start SOC {res.initial_soc * 100:.0f} %, charging to at most "
        f"{res.max_charge_soc * 100:.0f} %; cruise speeds up to "
        f"{mps_to_kmh(res.max_speed_mps):.0f} km/h.",
        f"The dynamic program over (charger, SOC in {100 * 0.005:g} %-pt steps) and "
        f"{res.legs[0].speeds_mps.size} cruise speeds per leg finds a plan of "
        f"{_h(res.dp_total_s)} and {res.dp.energy_wh / 1000:.1f} kWh (the best on its grid: "
        "an upper bound on the plan); the plan refines it continuously and is never worse "
        + ("in time." if res.objective == "time" else "in time + λ·energy, arriving in time."),
    ]
    fixed = f"fixed {res.fixed_cruise_kmh:.0f} km/h cruise"
    for name, key in (("rule planner", "rule"), (fixed, "fixed")):
        it = getattr(res, key)
        if it is None:
            lines.append(f"Against the {name}: it cannot finish the trip.")
            continue
        dt = (it.total_time_s - p.total_time_s) / 60
        de = (it.energy_wh - p.energy_wh) / 1000
        lines.append(
            f"Against the {name}: {_h(it.total_time_s)}, {it.energy_wh / 1000:.1f} kWh, "
            f"{it.stops_made} stop{'' if it.stops_made == 1 else 's'}; the plan arrives "
            f"{abs(dt):.1f} min "
            f"{'sooner' if dt >= 0 else 'later'} and uses {abs(de):.1f} kWh "
            f"{'less' if de >= 0 else 'more'}."
        )
    if res.route.synthetic:
        lines.append("The route is invented (synthetic): its chargers and hills are made up.")
    lines += ["", f"Run {now_text()}; evplan {vers['evplan']}, casadi {vers['casadi']}"]
    F.text_block(fig.add_subplot(gs[0]), lines)
    ax = fig.add_subplot(gs[1])
    its = _itineraries(res)
    names = list(its)
    for y, key in enumerate(names):
        it = its[key]
        left = 0.0
        for (part, color), value in zip(
            _PARTS,
            (it.leg_time_s.sum(), it.charge_s.sum(), it.overhead_s.sum()),
            strict=True,
        ):
            hours = value / 3600.0
            ax.barh(y, hours, left=left, color=color, label=part if y == 0 else None)
            left += hours
        ax.text(left + 0.05, y, _h(it.total_time_s), va="center", fontsize=F.NOTE_PT)
    ax.set_yticks(range(len(names)), [_plan_label(res, k) for k in names])
    ax.invert_yaxis()
    ax.set_xlabel("Time [h]")
    ax.margins(x=0.22)
    ax.grid(True, axis="x", lw=0.3)
    F.legend(ax)
    return fig


def stops_page(res: TripPlanResult) -> Figure:
    """The plan stop by stop: where it charges, from and to which SOC, how fast it goes."""
    fig = F.new_figure(F.A4_LANDSCAPE, title=f"{res.route.name}: the plan, stop by stop")
    rows = []
    table = res.plan_table()
    for r in table.itertuples():
        charged = getattr(r, "charge_min", 0.0)
        rows.append(
            [
                r.stop,
                f"{r.position_km:.0f}",
                "" if np.isnan(r.charger_kw) else f"{r.charger_kw:.0f}",
                f"{r.arrival_soc * 100:.0f}",
                f"{r.departure_soc * 100:.0f}"
                if isinstance(r.departure_soc, float) and not np.isnan(r.departure_soc)
                else "",
                f"{charged:.1f}" if isinstance(charged, float) and charged > 0 else "",
                f"{r.cruise_kmh:.0f}"
                if isinstance(r.cruise_kmh, float) and not np.isnan(r.cruise_kmh)
                else "",
                f"{r.leg_mean_kmh:.0f}"
                if isinstance(r.leg_mean_kmh, float) and not np.isnan(r.leg_mean_kmh)
                else "",
            ]
        )
    F.draw_table(
        fig.add_subplot(),
        rows,
        [
            "stop",
            "at [km]",
            "charger [kW]",
            "arrive [% SOC]",
            "leave [% SOC]",
            "charge [min]",
            "next leg: cruise [km/h]",
            "next leg: mean [km/h]",
        ],
        col_widths=[0.2, 0.08, 0.1, 0.11, 0.11, 0.1, 0.15, 0.15],
    )
    return fig


def route_page(res: TripPlanResult) -> Figure:
    fig = F.new_figure(
        F.A4_LANDSCAPE, title=f"{res.route.name}: SOC and speed along the route (re-simulated)"
    )
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True, height_ratios=[1.4, 1.0, 0.6])
    runs = (
        ("plan", res.plan, res.simulations),
        ("rule", res.rule, res.rule_simulations),
        ("fixed", res.fixed, res.fixed_simulations),
    )
    for key, it, sims in runs:
        if not sims:
            continue
        label, color = _plan_label(res, key), PLANS[key][1]
        for i, ((first, _), sim) in enumerate(zip(it.stretches(), sims, strict=True)):
            ts = sim.timeseries
            x = m_to_km(res.stops[first].position_m + ts["distance_m"].to_numpy())
            kw = {"label": label} if i == 0 else {}
            ax1.plot(x, ts["soc"].to_numpy() * 100, color=color, lw=1.0, **kw)
            if key == "plan":
                ax2.plot(x, mps_to_kmh(ts["speed_mps"].to_numpy()), color=color, lw=0.8, **kw)
    s = np.linspace(0, res.route.length_m, 4000)
    ax2.plot(m_to_km(s), mps_to_kmh(res.route.limit_at(s)), "k--", lw=0.8, label="speed limit")
    ax1.axhline(res.reserve_soc * 100, color=F.COLORS["power"], lw=0.8, ls=":")
    F.mark_level(ax1, res.reserve_soc * 100, f"reserve {res.reserve_soc * 100:.0f} %")
    p = res.plan
    for i, st in enumerate(res.stops):
        if st.charger is None:
            continue
        x = m_to_km(st.position_m)
        for ax in (ax1, ax2, ax3):
            ax.axvline(x, color="0.6", lw=0.6, ls=":")
        if p.charge_s[i] > 0:
            kwh = res.charge_checks_at(i)
            mean_kw = kwh / (p.charge_s[i] / 3600.0) if kwh else float("nan")
            ax1.annotate(
                f"{p.charge_s[i] / 60:.0f} min\n{mean_kw:.0f} kW mean",
                (x, p.departure_soc[i] * 100),
                xytext=(3, 2),
                textcoords="offset points",
                fontsize=F.NOTE_PT,
            )
    if len(res.route.elevation_m) > 1:
        ax3.plot(
            m_to_km(np.asarray(res.route.elevation_distance_m)),
            res.route.elevation_m,
            color="#8c564b",
            lw=0.9,
        )
    ax1.set_ylabel("SOC [%]")
    ax2.set_ylabel("Speed [km/h]")
    ax3.set_ylabel("Elevation [m]")
    ax3.set_xlabel(
        "Distance [km]  (dotted: chargers; labels: the plan's charging time and its mean "
        "power from the charger)"
    )
    for ax in (ax1, ax2, ax3):
        ax.grid(True, lw=0.3)
    F.legend(ax1)
    F.legend(ax2)
    return fig


def front_page(res: TripPlanResult) -> Figure:
    """Total time against driving energy: the DP's trade-off, the plan, the baselines."""
    fig = F.new_figure(F.A4_LANDSCAPE, title=f"{res.route.name}: total time against driving energy")
    ax = fig.add_subplot()
    front = sorted(res.front, key=lambda f: f["total_time_s"])
    if front:
        ax.plot(
            [f["total_time_s"] / 3600 for f in front],
            [f["energy_wh"] / 1000 for f in front],
            "o-",
            color="#9467bd",
            label="least energy for each arrival time (dynamic program)",
        )
    for key, marker in (("plan", "*"), ("rule", "s"), ("fixed", "D")):
        it = getattr(res, key)
        if it is not None:
            label, color = _plan_label(res, key), PLANS[key][1]
            ax.plot(
                [it.total_time_s / 3600],
                [it.energy_wh / 1000],
                marker,
                ms=10 if key == "plan" else 7,
                color=color,
                label=label,
            )
    if res.latest_arrival_s is not None:
        ax.axvline(res.latest_arrival_s / 3600, color="k", ls="--", lw=0.8)
        ax.annotate(
            "latest arrival",
            (res.latest_arrival_s / 3600, 0.0),
            xycoords=("data", "axes fraction"),
            xytext=(3, 4),
            textcoords="offset points",
            fontsize=F.NOTE_PT,
        )
    ax.set_xlabel("Total time: driving, charging, stop overhead [h]")
    ax.set_ylabel("Driving energy at the battery terminals [kWh]")
    ax.grid(True, lw=0.3)
    F.legend(ax)
    return fig


def write_trip_report(res: TripPlanResult, path: str | Path) -> int:
    """PDF of a trip across charges: the plan against its baselines, then the route."""

    def pages():
        yield summary_page(res)
        yield stops_page(res)
        yield route_page(res)
        yield front_page(res)

    footer = f"vehicle {res.vehicle.name} · route {res.route.name}" + (
        " (invented route)" if res.route.synthetic else ""
    )
    return write_pdf(path, pages(), title=f"evplan trip {res.route.name}", footer=footer)
