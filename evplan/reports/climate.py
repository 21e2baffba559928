"""The PDF of ``evplan range --vs-ambient``: range against the ambient temperature, per
heat source, and where the energy goes."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from evplan.reports import figures as F
from evplan.reports.pdf import write_pdf

#: Temperatures the table shows (those of the curve nearest them) [°C].
TABLE_TEMPS_C = (-20.0, -10.0, 0.0, 10.0, 22.0, 35.0)
_STYLE = {"resistance": ("resistance heater", "#c44e52"), "heat_pump": ("heat pump", "#4c72b0")}


def range_page(table: pd.DataFrame, vehicle: str, cycle: str) -> Figure:
    fig = F.new_figure(
        F.A4_LANDSCAPE, title=f"Range against ambient temperature: {vehicle} on {cycle}, repeated"
    )
    gs = fig.add_gridspec(3, 2, height_ratios=[1.0, 0.15, 0.85], width_ratios=[1.0, 1.0])
    ax_r, ax_h = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1])
    for source, g in table.groupby("heat_source", sort=False):
        name, color = _STYLE[source]
        own = bool(g["own"].iloc[0])
        kw = {"color": color, "ls": "-" if own else "--", "marker": "o", "ms": 2.5, "lw": 1.0}
        label = name + (" (the vehicle's own)" if own else "")
        ax_r.plot(g["ambient_temp_c"], g["range_km"], label=label, **kw)
        ax_h.plot(g["ambient_temp_c"], 100 * g["hvac_share"], label=label, **kw)
    ax_r.set_xlabel("Ambient temperature [°C]")
    ax_r.set_ylabel("Range [km]")
    ax_h.set_xlabel("Ambient temperature [°C]")
    ax_h.set_ylabel("HVAC share of the battery energy [%]")
    for ax in (ax_r, ax_h):
        ax.grid(True, lw=0.3, alpha=0.6)
        ax.set_ylim(bottom=0)
    F.legend(ax_h)
    rows = []
    for t in TABLE_TEMPS_C:
        cells = [f"{t:g}"]
        for source in _STYLE:
            g = table[table["heat_source"] == source]
            if g.empty:
                cells += ["–", "–"]
                continue
            r = g.iloc[int((g["ambient_temp_c"] - t).abs().to_numpy().argmin())]
            cells += [
                f"{r['range_km']:.0f} ({r['range_vs_own_22c_percent']:+.0f} %)",
                f"{r['mean_hvac_power_w'] / 1000:.2f}",
            ]
        rows.append(cells)
    F.draw_table(
        fig.add_subplot(gs[2, :]),
        rows,
        [
            "ambient [°C]",
            "range, resistance heater [km] (vs own at 22 °C)",
            "mean HVAC, resistance [kW]",
            "range, heat pump [km] (vs own at 22 °C)",
            "mean HVAC, heat pump [kW]",
        ],
        fontsize=9,
    )
    return fig


def write_range_ambient_report(
    table: pd.DataFrame, vehicle: str, cycle: str, path: str | Path
) -> int:
    """One page: the curves and the heat-source table (see :func:`range_page`)."""
    footer = f"vehicle {vehicle} · cycle {cycle}"
    return write_pdf(
        path,
        [range_page(table, vehicle, cycle)],
        title="evplan range against ambient",
        footer=footer,
    )
