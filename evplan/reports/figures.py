"""Plot functions: each takes data (DataFrames or dicts) and a matplotlib ``Axes``.

Object-oriented matplotlib only (no ``pyplot`` state). Axis labels come from the
unit-suffixed column names via :func:`evplan.units.label`, so they cannot drift from the
data.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from evplan.units import label, m_to_km

#: A4 portrait and landscape sizes [inch].
A4_PORTRAIT = (8.27, 11.69)
A4_LANDSCAPE = (11.69, 8.27)

COLORS = {
    "speed": "#1f77b4",
    "power": "#d62728",
    "regen": "#2ca02c",
    "soc": "#9467bd",
    "current": "#ff7f0e",
    "paper": "#444444",
    "baseline": "#7f7f7f",
    "optimal": "#1f77b4",
}


def new_figure(size: tuple[float, float] = A4_LANDSCAPE) -> Figure:
    """A new figure (no pyplot), sized for a PDF page [inch]."""
    fig = Figure(figsize=size, layout="constrained")
    return fig


def plot_series(
    ax: Axes,
    frame: pd.DataFrame,
    column: str,
    *,
    x: str = "time_s",
    scale: float = 1.0,
    unit_label: str | None = None,
    color: str | None = None,
    name: str | None = None,
    **kw: Any,
) -> Axes:
    """Plot ``frame[column]`` against ``frame[x]`` with unit-bearing axis labels.

    Parameters
    ----------
    ax : Axes
        Target axes.
    frame : pandas.DataFrame
        Data with unit-suffixed columns.
    column, x : str
        Columns to plot.
    scale : float
        Multiply the values by this (e.g. ``1e-3`` for kW).
    unit_label : str, optional
        Y label to use instead of the one derived from ``column`` (when ``scale`` changes
        the unit).
    color, name : str, optional
        Line colour and legend name.
    """
    ax.plot(frame[x], frame[column] * scale, color=color, label=name, lw=0.9, **kw)
    ax.set_xlabel(label(x))
    ax.set_ylabel(unit_label or label(column))
    ax.grid(True, lw=0.3, alpha=0.6)
    return ax


def mark_level(
    ax: Axes, value: float, text: str, *, color: str = COLORS["paper"], side: str = "right"
) -> None:
    """A dashed horizontal reference line with a note at one end (e.g. a paper's figure)."""
    ax.axhline(value, color=color, ls="--", lw=0.9)
    ax.annotate(
        text,
        xy=(1.0 if side == "right" else 0.0, value),
        xycoords=("axes fraction", "data"),
        xytext=(-3 if side == "right" else 3, 2),
        textcoords="offset points",
        ha=side,
        va="bottom",
        fontsize=7,
        color=color,
    )


def draw_table(
    ax: Axes,
    rows: Sequence[Sequence],
    header: Sequence[str],
    *,
    title: str | None = None,
    col_widths: Sequence[float] | None = None,
    fontsize: float = 8.0,
    highlight: Sequence[int] = (),
) -> None:
    """Render a table of strings into ``ax`` (axis hidden)."""
    ax.axis("off")
    if title:
        ax.set_title(title, loc="left", fontsize=fontsize + 2, fontweight="bold")
    cells = [[str(c) for c in r] for r in rows]
    tab = ax.table(
        cellText=cells,
        colLabels=list(header),
        loc="upper left",
        colWidths=col_widths,
        cellLoc="left",
    )
    tab.auto_set_font_size(False)
    tab.set_fontsize(fontsize)
    tab.scale(1.0, 1.25)
    for (r, _), cell in tab.get_celld().items():
        cell.set_linewidth(0.3)
        if r == 0:
            cell.set_facecolor("#e8e8e8")
            cell.set_text_props(fontweight="bold")
        elif r - 1 in highlight:
            cell.set_facecolor("#fde0dd")


def text_block(ax: Axes, lines: Sequence[str], *, fontsize: float = 9.0, y0: float = 1.0) -> None:
    """Write lines of text top-down into an axis-less ``ax``."""
    ax.axis("off")
    ax.text(
        0.0,
        y0,
        "\n".join(lines),
        va="top",
        ha="left",
        fontsize=fontsize,
        family="DejaVu Sans",
        linespacing=1.45,
        wrap=True,
        transform=ax.transAxes,
    )


#: Energy-audit parts shown as sinks, with display names.
AUDIT_SINKS = (
    ("aero_wh", "aerodynamic drag"),
    ("rolling_wh", "rolling resistance"),
    ("grade_wh", "grade (net)"),
    ("friction_brake_wh", "friction brakes"),
    ("driveline_loss_wh", "driveline losses"),
    ("motor_loss_wh", "motor losses"),
    ("battery_loss_wh", "battery losses (R0 I² + polarisation)"),
    ("auxiliaries_wh", "auxiliaries"),
)
_SINK_COLORS = [
    "#4c72b0",
    "#55a868",
    "#8c8c8c",
    "#c44e52",
    "#dd8452",
    "#8172b3",
    "#937860",
    "#da8bc3",
]


def energy_audit_bars(ax: Axes, audits: dict[str, dict], distances_m: dict[str, float]) -> Axes:
    """Horizontal stacked bars: where each cycle's battery energy goes [Wh/km].

    The stacked sinks add up to the battery's internal energy (``Σ Voc·I·Δt``); the
    regenerated energy, which is returned to the battery and so reduces the net draw, is
    drawn as a separate hatched bar below each cycle.
    """
    names = list(audits)
    y = np.arange(len(names)) * 1.6
    for i, name in enumerate(names):
        a, km = audits[name], m_to_km(distances_m[name])
        left = 0.0
        for j, (key, disp) in enumerate(AUDIT_SINKS):
            w = a[key] / km
            if abs(w) < 1e-9:
                continue
            ax.barh(
                y[i],
                w,
                left=left,
                color=_SINK_COLORS[j],
                edgecolor="white",
                lw=0.5,
                label=disp if i == 0 else None,
                height=0.7,
            )
            if w > 4:
                ax.text(
                    left + w / 2,
                    y[i],
                    f"{w:.0f}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white",
                )
            left += w
        ax.text(  # the one Wh/km of evplan: net energy at the battery terminals
            left + 1,
            y[i],
            f"{a['battery_terminal_wh'] / km:.0f} Wh/km at the terminals "
            f"(+{a['battery_loss_wh'] / km:.0f} inside the battery)",
            va="center",
            fontsize=8,
        )
        r = a["regenerated_wh"] / km
        ax.barh(
            y[i] - 0.55,
            r,
            color="none",
            edgecolor=COLORS["regen"],
            hatch="///",
            height=0.35,
            label="regenerated (returned)" if i == 0 else None,
        )
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xlabel(
        "Energy per distance [Wh/km]: the bars add up to the battery's internal energy "
        "(Voc·I); Wh/km elsewhere in evplan is at the terminals"
    )
    ax.grid(True, axis="x", lw=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=7, ncols=5, frameon=False)
    ax.margins(x=0.12)
    return ax
