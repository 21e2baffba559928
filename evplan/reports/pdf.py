"""Writing multi-page PDFs from matplotlib figures, atomically."""

from __future__ import annotations

import datetime as _dt
import io
import os
import platform
import re
from collections.abc import Iterable
from pathlib import Path

from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from evplan.io import atomic_write

#: Typographic points per inch; the mean width of a 7-pt footer character [pt].
POINTS_PER_INCH = 72.0
FOOTER_CHAR_WIDTH_PT = 3.6


def software_versions() -> dict[str, str]:
    """Versions of evplan, Python and the libraries behind a result (read from the
    installed distributions: nothing is imported to learn its version)."""
    from importlib.metadata import PackageNotFoundError, version

    from evplan import __version__

    out = {"evplan": __version__, "python": platform.python_version()}
    for name, dist in (
        ("casadi", "casadi"),
        ("numpy", "numpy"),
        ("pandas", "pandas"),
        ("matplotlib", "matplotlib"),
        ("control", "control"),
    ):
        try:
            out[name] = version(dist)
        except PackageNotFoundError:  # pragma: no cover - a source tree without it installed
            out[name] = "not installed"
    return out


#: Print margins of every page: left/right, bottom (above the footer), top [inch].
MARGINS_IN = (0.55, 0.6, 0.45)


def write_pdf(path: str | Path, figures: Iterable[Figure], *, title: str, footer: str = "") -> int:
    """Write ``figures`` as pages of one PDF; return the page count.

    Every page gets print margins (:data:`MARGINS_IN`) and a footer line: ``footer``
    (what the report is about: vehicle, cycle or route, a SURROGATE flag), the evplan
    version, the run date and "page x/y". The pages are rendered in memory and the file
    written atomically (:func:`evplan.io.atomic_write`), so a failure never leaves a
    half-written PDF. ``SOURCE_DATE_EPOCH`` is honoured for the timestamp.
    """
    from evplan import __version__

    pages = list(figures)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    stamp = f"evplan {__version__} · {now_text()}"
    check = os.environ.get("EVPLAN_LAYOUT_CHECK", "") == "1"
    problems = []
    with PdfPages(buf, metadata={"Title": title, "Creator": "evplan"}) as pdf:
        for i, fig in enumerate(pages, start=1):
            _furnish(fig, [x for x in (footer, stamp) if x], f"page {i}/{len(pages)}")
            _freeze_layout(fig)
            if check:
                from evplan.reports.layout import check_page

                problems += check_page(fig, f"{path.name} page {i}")
            pdf.savefig(fig)
    if problems:  # EVPLAN_LAYOUT_CHECK=1 (the tests): a page a reader would reject
        raise AssertionError("layout:\n" + "\n".join(problems))
    atomic_write(path, buf.getvalue())
    return len(pages)


def _freeze_layout(fig: Figure) -> None:
    """Lay the page out once and keep it: matplotlib would otherwise run the constrained
    layout again in every draw (the check's and the PDF's), each a pass over every text."""
    engine = fig.get_layout_engine()
    if engine is not None and hasattr(engine, "execute"):
        engine.execute(fig)
        fig.set_layout_engine("none")


def _furnish(fig: Figure, left: list[str], right: str) -> None:
    """Margins and the footer of one page: ``left`` parts on one line when the page is
    wide enough (about 1.4 characters per point of width at 7 pt), else one per line."""
    from evplan.reports.figures import wrap

    w, h = fig.get_size_inches()
    side, bottom, top = MARGINS_IN
    for title in [t for t in fig.texts if t.get_gid() == "title"][:1]:
        size = title.get_fontsize()
        title.set_text(wrap(title.get_text(), w - 2 * side, size, bold=True))
        title.set_position((side / w, 1 - top / h))
        title.set_in_layout(False)
        lines = title.get_text().count("\n") + 1
        top += (lines * 1.25 * size + 8) / POINTS_PER_INCH  # and a gap below it
    engine = fig.get_layout_engine()
    if engine is not None and hasattr(engine, "set"):
        engine.set(rect=(side / w, bottom / h, 1 - 2 * side / w, 1 - (bottom + top) / h))
    one_line = " · ".join(left)
    fits = len(one_line) + len(right) + 6 < (w - 2 * side) * POINTS_PER_INCH / FOOTER_CHAR_WIDTH_PT
    text = one_line if fits else "\n".join(left)
    y = 0.22 / h
    kw = {"fontsize": 7, "color": "#555555", "va": "bottom", "gid": "footer"}
    fig.text(side / w, y, text, ha="left", **kw)
    fig.text(1 - side / w, y, right, ha="right", **kw)


def count_pages(path: str | Path) -> int:
    """Number of pages of a PDF written by :func:`write_pdf` (reads the page tree)."""
    data = Path(path).read_bytes()
    return len(re.findall(rb"/Type\s*/Page[^s]", data))


def now_text() -> str:
    """Current date and time for report title pages (UTC, honours SOURCE_DATE_EPOCH)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    t = _dt.datetime.fromtimestamp(int(epoch), _dt.UTC) if epoch else _dt.datetime.now(_dt.UTC)
    return t.strftime("%Y-%m-%d %H:%M UTC")
