"""A page's layout, checked: the defects a reader sees, found from matplotlib's extents.

:func:`check_page` draws a finished page and lists, one line each:

* text outside the printable area (:data:`PRINT_MARGIN_IN` from every edge of the page);
* text wider or taller than its table cell (clipped or overflowing);
* two texts that overlap;
* a legend that covers plotted data (a data point of its axes inside the legend box);
* text smaller than :data:`MIN_BODY_PT` (footers: :data:`MIN_FOOTER_PT`);
* a page without a title (a text with ``gid="title"``, bold, at least :data:`MIN_TITLE_PT`).

:func:`evplan.reports.pdf.write_pdf` runs it on every page when ``EVPLAN_LAYOUT_CHECK=1``
(the tests set it for every report the CLI makes) and stops with the list.
"""

from __future__ import annotations

import itertools

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.table import Table
from matplotlib.text import Text
from matplotlib.transforms import Bbox

#: Nothing closer to the page edge than this [inch].
PRINT_MARGIN_IN = 0.2
#: Smallest fonts: body text, footers, the page title [pt].
MIN_BODY_PT = 8.0
MIN_FOOTER_PT = 7.0
MIN_TITLE_PT = 12.0
#: Overlaps smaller than this are rounding of the extents [pixel].
SLACK_PX = 1.0


def _undrawn_tick_labels(fig: Figure) -> set[int]:
    """The tick labels matplotlib keeps but does not draw (ticks outside the view)."""
    out = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            shown = ax.axison and axis.get_visible()
            drawn = {id(t) for t in axis._update_ticks()} if shown else set()
            for tick in (*axis.get_major_ticks(), *axis.get_minor_ticks()):
                if id(tick) not in drawn:
                    out.update((id(tick.label1), id(tick.label2)))
    return out


def _texts(fig: Figure) -> list[Text]:
    out = []
    undrawn = _undrawn_tick_labels(fig)
    cell_texts = [c.get_text() for c in _cells(fig)]  # not children of the table: added here
    for t in [*fig.findobj(Text), *cell_texts]:
        if not t.get_visible() or not t.get_text().strip() or id(t) in undrawn:
            continue
        if t.axes is not None and not t.axes.get_visible():
            continue
        out.append(t)
    return out


def _cells(fig: Figure) -> list:
    return [c for tab in fig.findobj(Table) for c in tab.get_celld().values()]


def _label(t: Text) -> str:
    s = " ".join(t.get_text().split())
    return repr(s if len(s) <= 40 else s[:37] + "...")


def _inside(a: Bbox, box: Bbox) -> bool:
    """Whether ``a`` lies within ``box`` (to the rounding of the extents)."""
    return (
        a.x0 >= box.x0 - SLACK_PX
        and a.x1 <= box.x1 + SLACK_PX
        and a.y0 >= box.y0 - SLACK_PX
        and a.y1 <= box.y1 + SLACK_PX
    )


def _overlap(a: Bbox, b: Bbox) -> bool:
    return (
        min(a.x1, b.x1) - max(a.x0, b.x0) > SLACK_PX
        and min(a.y1, b.y1) - max(a.y0, b.y0) > SLACK_PX
    )


def check_page(fig: Figure, page: str = "page") -> list[str]:
    """The layout defects of a finished page (see the module docstring), one line each."""
    canvas = FigureCanvasAgg(fig)  # the extents are those of the drawn page
    canvas.draw()
    renderer = canvas.get_renderer()
    dpi = fig.dpi
    w, h = fig.get_size_inches() * dpi
    m = PRINT_MARGIN_IN * dpi
    area = Bbox.from_extents(m, m, w - m, h - m)
    out = []
    texts = _texts(fig)
    boxes = {id(t): t.get_window_extent(renderer) for t in texts}
    cell_of = {}
    for cell in _cells(fig):
        cell_of[id(cell.get_text())] = cell
    for t in texts:
        b = boxes[id(t)]
        if not _inside(b, area):
            out.append(f"{page}: {_label(t)} leaves the printable area")
        footer = t.get_gid() == "footer"
        size = t.get_fontsize()
        floor = MIN_FOOTER_PT if footer else MIN_BODY_PT
        if size < floor - 1e-9:
            out.append(f"{page}: {_label(t)} is {size:g} pt (at least {floor:g})")
        cell = cell_of.get(id(t))
        if cell is not None and not _inside(b, cell.get_window_extent(renderer)):
            out.append(f"{page}: {_label(t)} does not fit its table cell")
    # overlapping texts (a cell's text against its own cell's neighbours is enough)
    for a, b in itertools.combinations(texts, 2):
        if _overlap(boxes[id(a)], boxes[id(b)]):
            out.append(f"{page}: {_label(a)} overlaps {_label(b)}")
    out += _legends_over_data(fig, renderer, page)
    titles = [t for t in texts if t.get_gid() == "title"]
    if not titles:
        out.append(f"{page}: no title")
    for t in titles:
        bold = str(t.get_fontweight()) in ("bold", "heavy", "700", "800", "900")
        if t.get_fontsize() < MIN_TITLE_PT or not bold:
            out.append(f"{page}: the title {_label(t)} is not bold and ≥ {MIN_TITLE_PT:g} pt")
    return out


def _legends_over_data(fig: Figure, renderer, page: str) -> list[str]:
    """Every legend (of an axes or of the page) against the lines of every axes."""
    legends = [ax.get_legend() for ax in fig.axes] + list(fig.legends)
    out = []
    for legend in legends:
        if not isinstance(legend, Legend) or not legend.get_visible():
            continue
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            name = _covered(ax, box)
            if name is not None:
                out.append(f"{page}: the legend covers data of {name!r}")
                break
    return out


def _covered(ax, box: Bbox) -> str | None:
    """The name of a line of ``ax`` with a point inside ``box`` (None: none)."""
    view = ax.bbox
    for line in ax.get_lines():
        if not line.get_visible() or not isinstance(line, Line2D):
            continue
        xy = np.column_stack(line.get_data(orig=False)).astype(float)
        if xy.size == 0:
            continue
        pts = _dense(line.get_transform().transform(xy))
        ok = np.isfinite(pts).all(axis=1)
        ok &= (pts[:, 0] >= view.x0) & (pts[:, 0] <= view.x1)
        ok &= (pts[:, 1] >= view.y0) & (pts[:, 1] <= view.y1)
        pts = pts[ok]
        inside = (
            (pts[:, 0] > box.x0 + SLACK_PX)
            & (pts[:, 0] < box.x1 - SLACK_PX)
            & (pts[:, 1] > box.y0 + SLACK_PX)
            & (pts[:, 1] < box.y1 - SLACK_PX)
        )
        if inside.any():
            name = line.get_label()
            return name if name and not name.startswith("_") else "a line"
    return None


def _dense(pts: np.ndarray, step_px: float = 2.0) -> np.ndarray:
    """The points of a polyline every ``step_px`` along it (a long straight segment, e.g. a
    limit line, crosses a legend between its two ends)."""
    if len(pts) < 2 or not np.isfinite(pts).all():
        return pts
    seg = np.hypot(*np.diff(pts, axis=0).T)
    n = np.maximum(1, np.ceil(seg / step_px).astype(int))
    if n.sum() > 200_000:  # a dense trace already: its own points
        return pts
    parts = [
        a + (b - a) * np.linspace(0, 1, k, endpoint=False)[:, None]
        for a, b, k in zip(pts[:-1], pts[1:], n, strict=True)
    ]
    return np.vstack([*parts, pts[-1:]])


__all__ = ["check_page"]
