"""The PDF of a study (``evplan sweep``): the figures people look at first."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from evplan.reports import figures as F
from evplan.reports.pdf import write_pdf

#: The figure plotted per job, with its label.
_METRIC = {
    "simulate": ("energy_wh_per_km", "Energy at the battery terminals [Wh/km]"),
    "range": ("range_km", "Range on the repeated cycle [km]"),
    "optimize": ("saving_percent", "Eco-driving saving vs the reference [%]"),
    "forward": ("energy_wh_per_km", "Energy at the battery terminals, driven [Wh/km]"),
}


def _parameter_pages(table: pd.DataFrame, params: list[str], metric: str, ylabel: str):
    ok = table[table["success"].astype(bool)]
    for p in params:
        fig = F.new_figure(F.A4_LANDSCAPE)
        cycles = list(dict.fromkeys(ok["cycle"]))
        axes = np.atleast_1d(fig.subplots(1, len(cycles), sharey=True, squeeze=False)[0])
        for ax, cyc in zip(axes, cycles, strict=True):
            sub = ok[ok["cycle"] == cyc]
            for veh, g in sub.groupby("vehicle", sort=False):
                mean = g.groupby(p)[metric].mean()  # averaged over the other parameters
                ax.plot(mean.index, mean.to_numpy(), "o-", ms=3, label=veh)
            ax.set_title(cyc, loc="left", fontsize=10)
            ax.set_xlabel(F.label(p.split(".")[-1]))
            ax.grid(True, lw=0.3)
        axes[0].set_ylabel(ylabel)
        axes[0].legend(fontsize=7)
        fig.suptitle(
            f"{ylabel.split(' [')[0]} against {p} (mean over the other parameters)",
            fontsize=11,
            fontweight="bold",
        )
        yield fig


def _heat_map(table: pd.DataFrame, metric: str, ylabel: str) -> Figure:
    ok = table[table["success"].astype(bool)]
    grid = ok.pivot_table(index="vehicle", columns="cycle", values=metric, aggfunc="mean")
    fig = F.new_figure(F.A4_LANDSCAPE)
    ax = fig.add_subplot()
    im = ax.imshow(grid.to_numpy(), cmap="viridis", aspect="auto")
    ax.set_xticks(range(grid.shape[1]), grid.columns)
    ax.set_yticks(range(grid.shape[0]), grid.index)
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            x = grid.to_numpy()[i, j]
            ax.text(
                j,
                i,
                "–" if np.isnan(x) else f"{x:.3g}",
                ha="center",
                va="center",
                color="white",
                fontsize=9,
            )
    fig.colorbar(im, ax=ax, label=ylabel)
    n_fail = int((~table["success"].astype(bool)).sum())
    ax.set_title(
        f"{ylabel}: vehicle × cycle (mean over the parameter grid; {n_fail} failed "
        "cases left out, see results.csv)",
        loc="left",
        fontsize=10,
    )
    return fig


def write_sweep_report(table: pd.DataFrame, study, path: str | Path) -> int:
    """PDF: the metric against each varied parameter per cycle, then a vehicle × cycle map."""
    metric, ylabel = _METRIC[study.job]

    def pages():
        yield _heat_map(table, metric, ylabel)
        yield from _parameter_pages(table, list(study.grid), metric, ylabel)

    footer = f"study {study.name} · job {study.job} · {len(table)} cases"
    return write_pdf(path, pages(), title=f"evplan study {study.name}", footer=footer)
