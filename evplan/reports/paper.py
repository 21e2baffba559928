"""Reproduce Urazel & Keskin: three cycles, their figures, and a paper-vs-ours PDF.

:func:`reproduce` is the main job of evplan (``evplan reproduce --out DIR``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from evplan.cycles import DriveCycle, load_cycle, read_csv
from evplan.errors import InputError
from evplan.io import OutputSet
from evplan.model import SimulationResult, Vehicle, load_vehicle, simulate
from evplan.model.calibrate import (
    CYCLE_ALIASES,
    PAPER_TIME_STEP_S,
    Target,
    implied_battery_model,
    load_targets,
)
from evplan.model.simulate import SIMULATION_FILES
from evplan.reports import figures as F
from evplan.reports.pdf import count_pages, now_text, software_versions, write_pdf

PAPER_VEHICLE = "urazel_keskin_calibrated"
PDF_NAME = "paper_reproduction.pdf"
CYCLE_TITLES = {"nedc": "NEDC", "udds": "UDDS", "nrel_class3": "NREL Class 3"}


@dataclass(frozen=True, eq=False)
class Reproduction:
    """Results of :func:`run_paper`.

    Attributes
    ----------
    vehicle : Vehicle
        The paper vehicle used.
    results : dict of str to SimulationResult
        Keyed by output folder name (``nedc``, ``udds``, ``nrel_class3_surrogate`` or
        ``nrel_class3`` when the real DriveCAT file was given).
    comparison : pandas.DataFrame
        ``cycle``, ``figure``, ``paper``, ``evplan``, ``deviation_percent`` for every
        figure the paper reports (SOC as ``soc_drop``; its deviation is relative to the
        drop).
    targets : list of Target
        The paper's figures.
    citation : str
    nrel_is_surrogate : bool
    time_step_s : float
    """

    vehicle: Vehicle
    results: dict[str, SimulationResult]
    comparison: pd.DataFrame
    targets: list[Target]
    citation: str
    nrel_is_surrogate: bool
    time_step_s: float
    written: list = field(default_factory=list)


def _paper_cycles(nrel_class3: str | Path | None) -> dict[str, tuple[str, DriveCycle]]:
    """Target key -> (output folder name, cycle). Reads (and validates) the NREL file first."""
    if nrel_class3 is not None:
        nrel = read_csv(nrel_class3, name="nrel_class3")
        nrel_folder = "nrel_class3"
    else:
        nrel = load_cycle(CYCLE_ALIASES["nrel_class3"])
        nrel_folder = nrel.name
    return {
        "nedc": ("nedc", load_cycle("nedc")),
        "udds": ("udds", load_cycle("udds")),
        "nrel_class3": (nrel_folder, nrel),
    }


def run_paper(
    vehicle: Vehicle | str = PAPER_VEHICLE,
    *,
    nrel_class3: str | Path | None = None,
    time_step_s: float = PAPER_TIME_STEP_S,
    progress: Callable[[str], None] | None = None,
) -> Reproduction:
    """Simulate the paper's three cycles and compare with its figures (writes nothing).

    Parameters
    ----------
    vehicle : Vehicle or str
        The paper vehicle (default: the packaged calibrated one).
    nrel_class3 : path, optional
        The real NREL DriveCAT "Class 3" CSV; without it the packaged surrogate is used.
    time_step_s : float
        The cycles are resampled to this step [s], see
        :data:`evplan.model.calibrate.PAPER_TIME_STEP_S`.
    progress : callable, optional
        Called with a short message per step.
    """
    veh = load_vehicle(vehicle) if isinstance(vehicle, str | Path) else vehicle
    return _run(veh, _paper_cycles(nrel_class3), time_step_s, progress)


def _run(veh, cycles, time_step_s, progress) -> Reproduction:
    say = progress or (lambda _msg: None)
    if not (isinstance(time_step_s, int | float) and 0 < time_step_s <= 10):
        raise InputError(f"must be in (0, 10] s, got {time_step_s!r}", source="time_step_s")
    targets, meta = load_targets("urazel_keskin")
    results: dict[str, SimulationResult] = {}
    folder_of = {}
    for key, (folder, cycle) in cycles.items():
        say(f"simulating {CYCLE_TITLES[key]} ({folder}) at {time_step_s:g} s steps")
        results[folder] = simulate(veh, cycle.resample(time_step_s))
        folder_of[key] = folder
    rows = []
    for t in targets:
        ours = results[folder_of[t.cycle]].summary[t.metric]
        rows.append({
            "cycle": folder_of[t.cycle],
            "figure": t.metric,
            "paper": t.value,
            "evplan": ours,
            "deviation_percent": 100 * (ours - t.value) / abs(t.value),
        })  # fmt: skip
    return Reproduction(
        vehicle=veh,
        results=results,
        comparison=pd.DataFrame(rows),
        targets=targets,
        citation=meta.get("citation", ""),
        nrel_is_surrogate=cycles["nrel_class3"][1].surrogate,
        time_step_s=time_step_s,
    )


def reproduce(
    out_dir: str | Path,
    *,
    vehicle: Vehicle | str = PAPER_VEHICLE,
    nrel_class3: str | Path | None = None,
    time_step_s: float = PAPER_TIME_STEP_S,
    progress: Callable[[str], None] | None = None,
) -> Reproduction:
    """Run the paper's study and write ``out_dir``.

    Writes ``paper_reproduction.pdf``, ``comparison.csv`` and, per cycle,
    ``<cycle>/timeseries.csv`` and ``<cycle>/summary.json`` as one
    :class:`evplan.io.OutputSet`: the inputs and the output folder are checked before
    anything is computed, files evplan did not write are never touched, and the set is
    written together at the end or not at all.

    Parameters are those of :func:`run_paper`.
    """
    say = progress or (lambda _msg: None)
    veh = load_vehicle(vehicle) if isinstance(vehicle, str | Path) else vehicle
    cycles = _paper_cycles(nrel_class3)
    names = [PDF_NAME, "comparison.csv"]
    names += [f"{folder}/{n}" for folder, _ in cycles.values() for n in SIMULATION_FILES]
    out = OutputSet(out_dir, names)
    rep = _run(veh, cycles, time_step_s, say)
    with out:
        for folder, res in rep.results.items():
            for name, text in res.files().items():
                out.write(f"{folder}/{name}", text)
        out.write("comparison.csv", rep.comparison.to_csv(index=False))
        say("writing the PDF report")
        n = write_pdf(
            out.path(PDF_NAME), report_pages(rep), title="evplan: Urazel & Keskin reproduction"
        )
        say(f"{n} pages")
    object.__setattr__(rep, "written", out.written)
    return rep


# --------------------------------------------------------------------- pages
def _key_of(rep: Reproduction, folder: str) -> str:
    return "nrel_class3" if folder.startswith("nrel_class3") else folder


def _title(rep: Reproduction, folder: str) -> str:
    t = CYCLE_TITLES[_key_of(rep, folder)]
    if folder.startswith("nrel_class3") and rep.nrel_is_surrogate:
        t += " — SURROGATE trace (real DriveCAT cycle not available)"
    return t


def _paper_value(rep: Reproduction, folder: str, metric: str) -> float | None:
    key = _key_of(rep, folder)
    for t in rep.targets:
        if t.cycle == key and t.metric == metric:
            return t.value
    return None


def report_pages(rep: Reproduction):
    """Yield the report's figures, page by page."""
    yield _title_page(rep)
    yield _signal_page(
        rep,
        "speed_mps",
        3.6,
        "Speed [km/h]",
        F.COLORS["speed"],
        "Vehicle speed (cf. paper Figs 6 and 9)",
        None,
    )
    yield _signal_page(
        rep,
        "battery_power_w",
        1e-3,
        "Battery power [kW]",
        F.COLORS["power"],
        "Battery power, motoring positive, regeneration negative (cf. paper Figs 7 and 10a)",
        (("max_battery_power_w", "paper peak"), ("min_battery_power_w", "paper peak regen")),
    )
    yield _signal_page(
        rep,
        "soc",
        100,
        "SOC [%]",
        F.COLORS["soc"],
        "Battery state of charge (cf. paper Figs 8 and 10b)",
        "soc",
    )
    yield _signal_page(
        rep,
        "battery_current_a",
        1.0,
        "Battery current [A]",
        F.COLORS["current"],
        "Battery current, discharge positive (cf. paper Fig 11)",
        (("max_battery_current_a", "paper max"), ("min_battery_current_a", "paper min")),
    )
    yield _tables_page(rep)
    yield _audit_page(rep)
    if "calibration" in rep.vehicle.meta:
        yield _calibration_page(rep)


def _title_page(rep: Reproduction):
    fig = F.new_figure(F.A4_PORTRAIT)
    gs = fig.add_gridspec(2, 1, height_ratios=[1.0, 2.3])
    v = rep.vehicle
    vers = software_versions()
    lines = [
        "Reproduction of Urazel & Keskin,",
        "“Electric Drive Vehicle Model and Simulation with MATLAB”",
        "",
        f"Run: {now_text()} with evplan {vers['evplan']}",
        "Cycles: " + ", ".join(rep.results) + f"; time step {rep.time_step_s:g} s "
        "(continuous-time peaks as in the paper's model)",
        f"Vehicle: {v.name} — {v.meta.get('description', '')}",
        f"Status: {v.meta.get('status', '')}",
        "",
        "NREL Class 3: "
        + (
            "SURROGATE — the DriveCAT trace is not available offline; a "
            "synthetic cycle matching the paper's description (11 km, 11 km/h) "
            "stands in. Its figures are NOT a comparison with the paper."
            if rep.nrel_is_surrogate
            else "real DriveCAT file given by the user"
        ),
        "",
        "Software: " + ", ".join(f"{k} {x}" for k, x in vers.items()),
    ]
    ax = fig.add_subplot(gs[0])
    ax.axis("off")
    ax.text(
        0,
        1,
        lines[0] + "\n" + lines[1],
        va="top",
        fontsize=15,
        fontweight="bold",
        transform=ax.transAxes,
    )
    ax.text(
        0,
        0.62,
        "\n".join(lines[3:]),
        va="top",
        fontsize=8.5,
        wrap=True,
        transform=ax.transAxes,
        linespacing=1.5,
    )
    rows = []
    sources = v.meta.get("sources", {})
    for sec, table in v.to_dict().items():
        if sec == "meta":
            continue
        for k, val in table.items():
            if k.startswith("map_") or k.startswith("cell_ocv"):
                continue
            src = sources.get(f"{sec}.{k}", "")
            rows.append(
                [
                    f"{sec}.{k}",
                    f"{val:.6g}" if isinstance(val, float) else str(val),
                    src[:95] + ("…" if len(src) > 95 else ""),
                ]
            )
    tax = fig.add_subplot(gs[1])
    calibrated = [i for i, r in enumerate(rows) if sources.get(r[0], "").startswith("CALIBRATED")]
    F.draw_table(
        tax,
        rows,
        ["parameter", "value", "source"],
        col_widths=[0.27, 0.09, 0.64],
        fontsize=5.6,
        title="Vehicle parameters and their provenance (calibrated ones shaded)",
        highlight=calibrated,
    )
    return fig


def _signal_page(rep, column, scale, ylabel, color, title, paper):
    fig = F.new_figure(F.A4_LANDSCAPE)
    axes = fig.subplots(len(rep.results), 1, sharex=False)
    fig.suptitle(title, fontsize=12, fontweight="bold")
    for ax, (folder, res) in zip(axes, rep.results.items(), strict=True):
        ts = res.timeseries
        F.plot_series(ax, ts, column, scale=scale, unit_label=ylabel, color=color)
        ax.set_title(_title(rep, folder), loc="left", fontsize=9)
        if column == "battery_power_w":
            ax.axhline(0, color="k", lw=0.5)
        if paper == "soc":
            pv = _paper_value(rep, folder, "soc_drop")
            if pv is not None:
                F.mark_level(
                    ax, (ts["soc"].iloc[0] - pv) * 100, f"paper final SOC {(1 - pv) * 100:.1f} %"
                )
        elif paper:
            for metric, text in paper:
                pv = _paper_value(rep, folder, metric)
                if pv is not None:
                    F.mark_level(ax, pv * scale, f"{text} {pv * scale:.4g}")
        ax.set_xlim(ts["time_s"].iloc[0], ts["time_s"].iloc[-1])
    return fig


_FIG_NAMES = {
    "max_battery_power_w": ("peak battery power", 1e-3, "kW"),
    "min_battery_power_w": ("peak regenerative power", 1e-3, "kW"),
    "soc_drop": ("SOC drop", 100, "%-pt"),
    "max_battery_current_a": ("max battery current", 1, "A"),
    "min_battery_current_a": ("min battery current", 1, "A"),
}


def _tables_page(rep: Reproduction):
    fig = F.new_figure(F.A4_PORTRAIT)
    gs = fig.add_gridspec(3, 1, height_ratios=[0.8, 2.2, 0.9])
    # Table 1 of the paper: max/min current per cycle
    rows = []
    for folder, res in rep.results.items():
        s = res.summary
        pmax = _paper_value(rep, folder, "max_battery_current_a")
        pmin = _paper_value(rep, folder, "min_battery_current_a")
        rows.append(
            [
                _title(rep, folder).split(" — ")[0]
                + (" (surrogate)" if folder.endswith("surrogate") else ""),
                f"{pmax:.0f}",
                f"{s['max_battery_current_a']:.1f}",
                f"{pmin:.0f}",
                f"{s['min_battery_current_a']:.1f}",
            ]
        )
    F.draw_table(
        fig.add_subplot(gs[0]),
        rows,
        ["cycle", "paper max [A]", "evplan max [A]", "paper min [A]", "evplan min [A]"],
        title="Table 1: maximum and minimum battery current",
        fontsize=8.5,
    )
    rows, bad = [], []
    for i, r in enumerate(rep.comparison.itertuples()):
        name, scale, unit = _FIG_NAMES[r.figure]
        surrogate = r.cycle.endswith("surrogate")
        if abs(r.deviation_percent) > 5 and not surrogate:
            bad.append(i)
        rows.append(
            [
                r.cycle,
                f"{name} [{unit}]",
                f"{r.paper * scale:.4g}",
                f"{r.evplan * scale:.4g}",
                f"{r.deviation_percent:+.1f} %" + (" (surrogate trace)" if surrogate else ""),
            ]
        )
    F.draw_table(
        fig.add_subplot(gs[1]),
        rows,
        ["cycle", "figure", "paper", "evplan", "deviation"],
        title="Every figure the paper reports, against evplan (|deviation| > 5 % shaded)",
        col_widths=[0.22, 0.3, 0.12, 0.12, 0.24],
        fontsize=8,
        highlight=bad,
    )
    notes = [
        "Deviation = (evplan − paper)/|paper|; for SOC it is relative to the SOC drop.",
        "Peak regenerative power is the most negative battery power.",
    ]
    if rep.nrel_is_surrogate:
        notes.append(
            "NREL Class 3 rows compare the paper with a SURROGATE trace (the DriveCAT "
            "cycle is not available offline): they are not a reproduction."
        )
    imp = implied_battery_model([t for t in rep.targets if t.cycle in ("nedc", "udds")])
    if not imp.empty:
        notes.append("Implied by the paper's peaks (V = P/I, V = Voc − I·R):")
        for c, r in imp.iterrows():
            notes.append(
                f"  {c.upper()}: {r.discharge_voltage_v:.0f} V at peak discharge, "
                f"{r.charge_voltage_v:.0f} V at peak charge → Voc {r.ocv_v:.0f} V, "
                f"R {r.resistance_ohm:.2f} Ω"
            )
        notes.append(
            "  The UDDS peaks come early (SOC ≈ 99 %), the NEDC peaks late (SOC ≈ 94 %), "
            "yet UDDS implies the lower Voc:"
        )
        notes.append(
            "  no single battery with an OCV rising with SOC gives all four "
            "current figures, so one of them must miss."
        )
    F.text_block(fig.add_subplot(gs[2]), notes, fontsize=8)
    return fig


def _audit_page(rep: Reproduction):
    fig = F.new_figure(F.A4_LANDSCAPE)
    gs = fig.add_gridspec(2, 1, height_ratios=[2.2, 1])
    ax = fig.add_subplot(gs[0])
    audits = {f: r.audit for f, r in rep.results.items()}
    dists = {f: r.summary["distance_m"] for f, r in rep.results.items()}
    F.energy_audit_bars(ax, audits, dists)
    ax.set_title(
        "Energy audit: where the battery's energy goes (sum = Voc·I energy drawn from the cells)",
        loc="left",
        fontsize=11,
        fontweight="bold",
    )
    keys = [
        "traction_wh",
        "aero_wh",
        "rolling_wh",
        "friction_brake_wh",
        "driveline_loss_wh",
        "motor_loss_wh",
        "battery_loss_wh",
        "auxiliaries_wh",
        "regenerated_wh",
        "battery_terminal_wh",
        "closure_relative_error",
    ]

    def fmt(k, x):
        if k == "closure_relative_error":
            return f"{x:.1e}"
        return f"{x:.1f}" if abs(x) >= 0.05 else "0.0"

    rows = [[k] + [fmt(k, audits[f][k]) for f in audits] for k in keys]
    F.draw_table(fig.add_subplot(gs[1]), rows, ["energy [Wh]", *audits], fontsize=7)
    return fig


def _calibration_page(rep: Reproduction):
    v = rep.vehicle
    cal = v.meta["calibration"]
    fig = F.new_figure(F.A4_PORTRAIT)
    gs = fig.add_gridspec(3, 1, height_ratios=[0.7, 1.5, 1.3])
    sv = ", ".join(f"{s:.3g}" for s in cal["singular_values"])
    import textwrap

    text = [
        f"How {v.name} was obtained",
        *textwrap.wrap(f"Command: {cal['command']}", 150),
        f"Prior: {cal['reference_vehicle']}; targets: {cal['targets']}; time step "
        f"{cal['time_step_s']} s; σ = {cal['sigma'] * 100:.0f} %; solver: {cal['status']}, "
        f"{cal['iterations']} IPOPT iterations.",
        "Fit: min Σ(r/σ)² + Σx², x = parameter deviation from the prior in units of half its "
        "plausible range; peaks by an active-set iteration on the same model Functions.",
        f"Singular values of J/σ: {sv}.",
        "A value near 0 is a parameter combination the targets cannot see (e.g. C_d vs frontal "
        "area: only C_d·A matters); the prior fixes it.",
    ]
    F.text_block(fig.add_subplot(gs[0]), text, fontsize=7.5)
    rows = []
    for k, r in v.meta["calibration_parameters"].items():
        rows.append(
            [
                k,
                f"{r['prior']:.5g}",
                f"{r['estimate']:.5g}",
                f"[{r['lower']:g}, {r['upper']:g}]",
                f"{r['data_share']:.2f}",
                "yes" if r["at_bound"] else "",
            ]
        )
    F.draw_table(
        fig.add_subplot(gs[1]),
        rows,
        ["parameter", "prior", "estimate", "plausible range", "data share", "at bound"],
        title="Estimated parameters (data share 1 = set by the targets, 0 = by the prior)",
        col_widths=[0.38, 0.1, 0.12, 0.18, 0.11, 0.09],
        fontsize=7.5,
        highlight=[i for i, r in enumerate(rows) if r[5]],
    )
    rows = [
        [k, f"{r['target']:.4g}", f"{r['fitted']:.4g}", f"{r['deviation_percent']:+.2f} %"]
        for k, r in v.meta["calibration_fit"].items()
    ]
    F.draw_table(
        fig.add_subplot(gs[2]),
        rows,
        ["target", "paper", "fitted", "deviation"],
        title="Fit per target at the calibration",
        fontsize=7.5,
        highlight=[
            i
            for i, r in enumerate(v.meta["calibration_fit"].values())
            if abs(r["deviation_percent"]) > 5
        ],
    )
    return fig


__all__ = ["Reproduction", "count_pages", "report_pages", "reproduce", "run_paper"]
