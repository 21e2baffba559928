"""The PDF of a study (``evplan sweep``): what was run, then the figures people look at
first (a vehicle × cycle map, the metric against each varied parameter)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from evplan.model.params import parameter_title
from evplan.reports import figures as F
from evplan.reports.pdf import write_pdf

#: The figure plotted per job, with its label.
_METRIC = {
    "simulate": ("energy_wh_per_km", "Energy at the battery terminals [Wh/km]"),
    "range": ("range_km", "Range on the repeated cycle [km]"),
    "optimize": ("saving_percent", "Eco-driving saving vs the reference [%] (positive: less)"),
    "forward": ("energy_wh_per_km", "Energy at the battery terminals, driven [Wh/km]"),
}


def _order(table: pd.DataFrame, column: str, declared: tuple[str, ...]) -> list[str]:
    """The values of ``column`` in the study file's order (one order on every page)."""
    seen = list(dict.fromkeys(table[column]))
    return [x for x in declared if x in seen] + [x for x in seen if x not in declared]


def _study_page(table: pd.DataFrame, study, provenance: dict) -> Figure:
    """What the study ran: job, vehicles, cycles, grid, cases, and where it ran."""
    fig = F.new_figure(F.A4_LANDSCAPE, title=f"Study {study.name}: what was run")
    gs = fig.add_gridspec(2, 1, height_ratios=[1, 1.2])
    n_fail = int((~table["success"].astype(bool)).sum())
    lines = [
        f"Job: {study.job}"
        + (
            f" ({study.mode}, trip-time factors {list(study.trip_time_factors)})"
            if study.job == "optimize"
            else ""
        ),
        "Vehicles: " + ", ".join(study.vehicles),
        "Cycles: " + ", ".join(study.cycles),
        f"Grid ({study.combine} of the values below): {len(table)} cases, {n_fail} failed "
        "(results.csv says why)",
        "",
        f"Run {provenance.get('date', '')} on {provenance.get('scheduler', '')} with evplan "
        f"{provenance.get('evplan', '')}, Python {provenance.get('python', '')}; "
        "the study file is copied to study.toml, every case is a row of results.csv.",
    ]
    F.text_block(fig.add_subplot(gs[0]), lines)
    rows = [
        [key, parameter_title(key), ", ".join(f"{x:g}" for x in values)]
        for key, values in study.grid.items()
    ]
    if rows:
        F.draw_table(
            fig.add_subplot(gs[1]),
            rows,
            ["key", "parameter", "values"],
            col_widths=[0.22, 0.38, 0.4],
            title="The parameter grid",
        )
    return fig


def _heat_map(table: pd.DataFrame, study, metric: str, ylabel: str) -> Figure:
    ok = table[table["success"].astype(bool)]
    grid = ok.pivot_table(index="vehicle", columns="cycle", values=metric, aggfunc="mean")
    grid = grid.reindex(
        index=_order(ok, "vehicle", study.vehicles), columns=_order(ok, "cycle", study.cycles)
    )
    n_fail = int((~table["success"].astype(bool)).sum())
    fig = F.new_figure(
        F.A4_LANDSCAPE,
        title=f"{ylabel.split(' [')[0]}: vehicle × cycle (mean over the parameter grid"
        + (f"; {n_fail} failed cases left out, see results.csv)" if n_fail else ")"),
    )
    ax = fig.add_subplot()
    values = grid.to_numpy(dtype=float)
    finite = values[np.isfinite(values)]
    # the colour scale starts at zero (or spans it): a 105-130 spread looks like what it is
    lo = min(0.0, float(finite.min())) if finite.size else 0.0
    hi = max(0.0, float(finite.max())) if finite.size else 1.0
    norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    cmap = "RdBu" if lo < 0 < hi else "Blues"
    if lo < 0 < hi:
        m = max(-lo, hi)
        norm = Normalize(-m, m)
    im = ax.imshow(values, cmap=cmap, norm=norm, aspect="auto")
    ax.set_xticks(range(grid.shape[1]), grid.columns)
    ax.set_yticks(range(grid.shape[0]), grid.index)
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            x = values[i, j]
            r, g, b, _ = im.cmap(norm(x)) if np.isfinite(x) else (1, 1, 1, 1)
            dark = 0.299 * r + 0.587 * g + 0.114 * b < 0.5  # light text on dark cells only
            ax.text(
                j,
                i,
                "–" if np.isnan(x) else f"{x:.4g}",
                ha="center",
                va="center",
                color="white" if dark else "black",
                fontsize=F.BODY_PT + 1,
            )
    fig.colorbar(im, ax=ax, label=ylabel)
    ax.set_xlabel("Cycle")
    ax.set_ylabel("Vehicle")
    return fig


def _parameter_pages(table: pd.DataFrame, study, metric: str, ylabel: str):
    ok = table[table["success"].astype(bool)]
    cycles = _order(ok, "cycle", study.cycles)
    vehicles = _order(ok, "vehicle", study.vehicles)
    for p in study.grid:
        name = parameter_title(p)
        fig = F.new_figure(
            F.A4_LANDSCAPE,
            title=f"{ylabel.split(' [')[0]} against {name} (mean over the other parameters)",
        )
        axes = np.atleast_1d(fig.subplots(1, len(cycles), sharey=True, squeeze=False)[0])
        for ax, cyc in zip(axes, cycles, strict=True):
            sub = ok[ok["cycle"] == cyc]
            for k, veh in enumerate(vehicles):
                g = sub[sub["vehicle"] == veh]
                if g.empty:
                    continue
                mean = g.groupby(p)[metric].mean()
                ax.plot(mean.index, mean.to_numpy(), "o-", ms=3, color=f"C{k}", label=veh)
            ax.set_title(cyc, loc="left", fontsize=F.PANEL_PT)
            ax.set_xlabel(name.split(": ", 1)[-1])
            ax.grid(True, lw=0.3)
        axes[0].set_ylabel(ylabel)
        F.legend(axes[-1])
        yield fig


def write_sweep_report(
    table: pd.DataFrame, study, path: str | Path, *, provenance: dict | None = None
) -> int:
    """PDF: what was run, a vehicle × cycle map, then the metric against each varied
    parameter per cycle (vehicles and cycles in the study file's order on every page)."""
    metric, ylabel = _METRIC[study.job]

    def pages():
        yield _study_page(table, study, provenance or {})
        yield _heat_map(table, study, metric, ylabel)
        yield from _parameter_pages(table, study, metric, ylabel)

    footer = f"study {study.name} · job {study.job} · {len(table)} cases"
    return write_pdf(path, pages(), title=f"evplan study {study.name}", footer=footer)
