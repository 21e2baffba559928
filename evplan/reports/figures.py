"""Plot functions: each takes data (DataFrames or dicts) and a matplotlib ``Axes``.

Object-oriented matplotlib only (no ``pyplot`` state). Axis labels come from the
unit-suffixed column names via :func:`evplan.units.label`, so they cannot drift from the
data.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.table import Cell, Table
from matplotlib.text import Text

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


#: Type sizes [pt]: the page title (bold), panel titles, body text, notes (annotations,
#: legends, dense tables: the smallest body text :mod:`evplan.reports.layout` accepts).
TITLE_PT = 13.0
PANEL_PT = 10.0
BODY_PT = 9.0
NOTE_PT = 8.0


def new_figure(size: tuple[float, float] = A4_LANDSCAPE, *, title: str) -> Figure:
    """A new page (no pyplot) [inch] with its title: bold, :data:`TITLE_PT`, wrapped to the
    page width; :func:`evplan.reports.pdf.write_pdf` places it inside the print margins
    and lays the page out below it."""
    fig = Figure(figsize=size, layout="constrained")
    # zorder below the axes: drawn first, so the PDF text (and a screen reader) starts with it
    fig.text(0, 1, title, fontsize=TITLE_PT, fontweight="bold", gid="title", va="top", zorder=-1)
    return fig


def wrap(text: str, width_in: float, fontsize: float, *, bold: bool = False) -> str:
    """``text`` wrapped (each of its lines) at word boundaries to ``width_in`` at
    ``fontsize`` [inch, pt], measured with the font's own metrics. A word longer than the
    width (a list, a path) is broken after its commas and slashes, never inside a name."""
    import re

    limit_pt = 0.98 * width_in * 72.0  # kerning across words is not measured: a margin
    space = _word_width_pt(" ", fontsize, bold)
    out = []
    for line in text.split("\n"):
        indent = line[: len(line) - len(line.lstrip(" "))]
        pieces = []  # (text, joined to the previous piece without a space)
        for word in line.split():
            if _word_width_pt(word, fontsize, bold) <= limit_pt:
                pieces.append((word, False))
            else:
                parts = [p for p in re.split(r"(?<=[,/])", word) if p]
                pieces += [(p, k > 0) for k, p in enumerate(parts)]
        current, used = "", 0.0
        for piece, joined in pieces:
            w = _word_width_pt(piece, fontsize, bold)
            if not current:
                current, used = indent + piece, len(indent) * space + w
                continue
            extra = w if joined else space + w
            if used + extra > limit_pt:
                out.append(current)
                current, used = indent + piece, len(indent) * space + w
            else:
                current += piece if joined else " " + piece
                used += extra
        out.append(current)
    return "\n".join(out)


def text_width_pt(text: str, fontsize: float, *, bold: bool = False) -> float:
    """The width of one line of text in the report font [pt] (words measured once)."""
    space = _word_width_pt(" ", fontsize, bold)
    words = text.split(" ")
    return sum(_word_width_pt(w, fontsize, bold) for w in words) + space * (len(words) - 1)


@functools.lru_cache(maxsize=65536)
def _word_width_pt(word: str, fontsize: float, bold: bool) -> float:
    from matplotlib.backends.backend_agg import RendererAgg
    from matplotlib.font_manager import FontProperties

    global _MEASURE
    if _MEASURE is None:
        _MEASURE = RendererAgg(1, 1, 72.0)  # at 72 dpi a pixel is a point
    if word == " ":  # the advance of a space: the difference it makes between two letters
        return _word_width_pt("a a", fontsize, bold) - _word_width_pt("aa", fontsize, bold)
    prop = FontProperties(family="DejaVu Sans", size=fontsize, weight="bold" if bold else "normal")
    w, _, _ = _MEASURE.get_text_width_height_descent(word, prop, ismath=False)
    return float(w)


_MEASURE = None


def legend(ax: Axes, **kw: Any):
    """The legend of ``ax`` beside it (right of the frame), where it cannot cover data."""
    kw = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "fontsize": NOTE_PT, **kw}
    return ax.legend(borderaxespad=0.0, frameon=False, **kw)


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
        fontsize=NOTE_PT,
        color=color,
    )


def draw_table(
    ax: Axes,
    rows: Sequence[Sequence],
    header: Sequence[str],
    *,
    title: str | None = None,
    col_widths: Sequence[float] | None = None,
    fontsize: float = NOTE_PT,
    highlight: Sequence[int] = (),
) -> None:
    """Render a table of strings into ``ax`` (axis hidden).

    When the page is drawn, every cell's text is wrapped to its column (``col_widths``:
    fractions of the axes width; default equal) and each row made as tall as its longest
    cell, so nothing is cut: a table longer than its axes runs past it (and
    :mod:`evplan.reports.layout` reports it).
    """
    ax.axis("off")
    if title:
        size = fontsize + 2
        width_in = ax.get_position().width * ax.get_figure().get_size_inches()[0]
        ax.set_title(
            wrap(title, 0.9 * width_in, size, bold=True),
            loc="left",
            fontsize=size,
            fontweight="bold",
        )
    widths = list(col_widths) if col_widths is not None else [1.0 / len(header)] * len(header)
    tab = _SizedTable(ax, loc="upper left")
    for r, row in enumerate([list(header), *rows]):
        for c, text in enumerate(row):
            cell = tab.add_cell(r, c, width=widths[c], height=0.05, text=str(text), loc="left")
            cell.set_linewidth(0.3)
            if r == 0:
                cell.set_facecolor("#e8e8e8")
                cell.set_text_props(fontweight="bold")
            elif r - 1 in highlight:
                cell.set_facecolor("#fde0dd")
    tab.raw = {k: cell.get_text().get_text() for k, cell in tab.get_celld().items()}
    tab.auto_set_font_size(False)
    tab.set_fontsize(fontsize)
    tab.set_in_layout(False)  # it fills its axes; its rows are sized when drawn
    ax.add_table(tab)


def table_pages(
    title: str,
    rows: Sequence[Sequence],
    header: Sequence[str],
    *,
    size: tuple[float, float] = A4_PORTRAIT,
    col_widths: Sequence[float] | None = None,
    fontsize: float = NOTE_PT,
    highlight: Sequence[int] = (),
    room_in: float = 1.6,
):
    """A table on as many pages as its rows need (``title``, with "(k/n)" when it takes
    more than one); ``room_in`` is the page height kept for margins, title and footer
    [inch]."""
    from evplan.reports.pdf import MARGINS_IN

    side = MARGINS_IN[0]
    width_in = 0.8 * (size[0] - 2 * side)  # as draw_table wraps: before the layout
    widths = list(col_widths) if col_widths is not None else [1.0 / len(header)] * len(header)

    def height(row: Sequence, bold: bool = False) -> float:
        cells = [
            wrap(str(c), width_in * w * (1 - 2 * Cell.PAD), fontsize, bold=bold)
            for c, w in zip(row, widths, strict=True)
        ]
        return row_height_in(cells, fontsize)

    free = size[1] - room_in - height(header, bold=True)
    chunks, start, used = [], 0, 0.0
    for i, row in enumerate(rows):
        h = height(row)
        if used + h > free and i > start:
            chunks.append((start, i))
            start, used = i, 0.0
        used += h
    chunks.append((start, len(rows)))
    for k, (a, b) in enumerate(chunks, start=1):
        part = f" ({k}/{len(chunks)})" if len(chunks) > 1 else ""
        fig = new_figure(size, title=title + part)
        draw_table(
            fig.add_subplot(),
            rows[a:b],
            header,
            col_widths=widths,
            fontsize=fontsize,
            highlight=[i - a for i in highlight if a <= i < b],
        )
        yield fig


def row_height_in(row: Sequence[str], fontsize: float) -> float:
    """The height of a table row whose cells hold ``row`` (wrapped text) [inch]."""
    lines = max(str(t).count("\n") + 1 for t in row)
    return (lines * 1.25 + 0.9) * fontsize / 72.0


class _SizedTable(Table):
    """A table wrapped and sized when it is drawn, from its axes' final size: each cell's
    text (:attr:`raw`) wrapped to its column, each row as tall as its longest cell."""

    raw: dict = {}  # noqa: RUF012 - set per instance by draw_table

    def draw(self, renderer) -> None:
        dpi = self.figure.dpi
        ax_w_in, ax_h_in = self.axes.bbox.width / dpi, self.axes.bbox.height / dpi
        cells = self.get_celld()
        lines: dict[int, int] = {}
        for (r, c), cell in cells.items():
            text = cell.get_text()
            bold = str(text.get_fontweight()) == "bold"
            width_in = cell.get_width() * ax_w_in * (1 - 2 * Cell.PAD)
            text.set_text(wrap(self.raw[(r, c)], width_in, text.get_fontsize(), bold=bold))
            lines[r] = max(lines.get(r, 1), text.get_text().count("\n") + 1)
        for (r, _), cell in cells.items():
            size = cell.get_text().get_fontsize()
            cell.set_height(row_height_in(["\n" * (lines[r] - 1)], size) / max(ax_h_in, 1e-3))
        super().draw(renderer)


class _WrappedText(Text):
    """Text wrapped to the width of its axes when it is drawn (:attr:`raw` lines)."""

    raw: tuple[str, ...] = ()

    def draw(self, renderer) -> None:
        width_in = self.axes.bbox.width / self.figure.dpi
        size = self.get_fontsize()
        self.set_text("\n".join(wrap(line, width_in, size) for line in self.raw))
        super().draw(renderer)


def text_block(
    ax: Axes, lines: Sequence[str], *, fontsize: float = BODY_PT, y0: float = 1.0
) -> None:
    """Write lines of text top-down into an axis-less ``ax``, each wrapped to its width
    when the page is drawn."""
    ax.axis("off")
    text = _WrappedText(
        0.0,
        y0,
        "\n".join(lines),
        va="top",
        ha="left",
        fontsize=fontsize,
        family="DejaVu Sans",
        linespacing=1.45,
        transform=ax.transAxes,
    )
    text.raw = tuple(lines)
    text.set_in_layout(False)
    ax._add_text(text)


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
    ("hvac_wh", "HVAC (heating, cooling)"),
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
    "#17becf",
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
            w = a.get(key, 0.0) / km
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
                    fontsize=NOTE_PT,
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
    ax.legend(
        loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=NOTE_PT, ncols=5, frameon=False
    )
    ax.margins(x=0.12)
    return ax
