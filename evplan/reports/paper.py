"""The pages of the Urazel & Keskin reproduction report (drawing only).

The study itself (cycles, time step, comparison with the paper's figures) lives in
:mod:`evplan.studies.urazel_keskin`; this module draws a
:class:`~evplan.studies.urazel_keskin.Reproduction` into figures.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from evplan.calibration import deviation_percent, implied_battery_model
from evplan.reports import figures as F
from evplan.reports.pdf import now_text, software_versions, write_pdf
from evplan.units import label, m_to_km, mps_to_kmh

if TYPE_CHECKING:
    from evplan.studies.urazel_keskin import Reproduction


# --------------------------------------------------------------------- pages
def _title(rep, folder: str) -> str:
    return rep.titles[folder]


def _paper_value(rep, folder: str, metric: str) -> float | None:
    key = rep.target_keys[folder]
    for t in rep.targets:
        if t.cycle == key and t.metric == metric:
            return t.value
    return None


def report_pages(rep: Reproduction) -> Iterator[Figure]:
    """Yield the report's figures, page by page."""
    yield _title_page(rep)
    yield from _parameters_pages(rep)
    yield _signal_page(
        rep,
        "speed_mps",
        mps_to_kmh(1.0),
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
    yield _assumptions_page(rep)
    yield _tables_page(rep)
    if not rep.fits.empty:
        yield _fits_page(rep)
    yield _audit_page(rep)
    if "calibration" in rep.vehicle.meta:
        yield _calibration_page(rep)


def _summary_lines(rep) -> list[str]:
    """One paragraph: what matched, what did not and why, which parameters are doubtful."""
    comp = rep.comparison
    real = comp[~comp["cycle"].str.endswith("surrogate")]
    ok = real[real["deviation_percent"].abs() <= 5]
    miss = real[real["deviation_percent"].abs() > 5]
    out = [
        f"Summary: {len(ok)} of the {len(real)} NEDC/UDDS figures the paper reports are "
        f"matched within ±5 %."
    ]
    for r in miss.itertuples():
        why = (
            "the paper's current figures imply two different batteries (tables page)"
            if "current" in r.figure
            else "see the tables page"
        )
        out.append(
            f"Missed: {r.cycle.upper()} {_FIG_NAMES[r.figure][0]} "
            f"({r.deviation_percent:+.1f} %): {why}."
        )
    if rep.nrel_is_surrogate:
        out.append("NREL Class 3 runs on a SURROGATE trace: its rows are shown, not claimed.")
    doubtful = []
    est = rep.vehicle.meta.get("calibration_parameters", {})
    for key, e in est.items():
        ratio = e["estimate"] / e["prior"] if e.get("prior") else float("nan")
        if e.get("at_bound") or not 0.5 <= ratio <= 2.0:
            why = "at its bound" if e.get("at_bound") else f"{ratio:.1f} x the prior"
            doubtful.append(f"{key} = {e['estimate']:.4g} ({why})")
    if doubtful:
        out.append("Calibrated values a reviewer should question: " + "; ".join(doubtful) + ".")
    return out


def _title_page(rep):
    fig = F.new_figure(
        F.A4_PORTRAIT,
        title="Reproduction of Urazel & Keskin, “Electric Drive Vehicle Model and "
        "Simulation with MATLAB”",
    )
    gs = fig.add_gridspec(1, 1)
    v = rep.vehicle
    vers = software_versions()
    lines = [
        *_summary_lines(rep),
        "",
        f"Cited: {rep.citation}",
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
    F.text_block(fig.add_subplot(gs[0]), lines, fontsize=F.BODY_PT)
    return fig


def _parameters_pages(rep):
    """Every vehicle parameter with its value, unit and source (calibrated ones shaded)."""
    v = rep.vehicle
    rows = []
    sources = v.meta.get("sources", {})
    keys = []
    for sec, table in v.to_dict().items():
        if sec == "meta":
            continue
        for k, val in table.items():
            if k.startswith(("map_", "cell_ocv", "loss_map_")):
                continue  # grid settings and tables: not one number each
            keys.append(f"{sec}.{k}")
            src = sources.get(f"{sec}.{k}", "")
            rows.append(
                [
                    f"{sec}: {label(k)}".replace(" [-]", ""),
                    f"{val:.6g}" if isinstance(val, float) else str(val),
                    src,
                ]
            )
    calibrated = [i for i, k in enumerate(keys) if sources.get(k, "").startswith("CALIBRATED")]
    yield from F.table_pages(
        "Vehicle parameters and their provenance (calibrated ones shaded)",
        rows,
        ["parameter", "value", "source"],
        col_widths=[0.3, 0.13, 0.57],
        highlight=calibrated,
    )


def _signal_page(rep, column, scale, ylabel, color, title, paper):
    fig = F.new_figure(F.A4_LANDSCAPE, title=title)
    axes = fig.subplots(len(rep.results), 1, sharex=False)
    for ax, (folder, res) in zip(axes, rep.results.items(), strict=True):
        ts = res.timeseries
        F.plot_series(ax, ts, column, scale=scale, unit_label=ylabel, color=color)
        ax.set_title(_title(rep, folder), loc="left", fontsize=F.BODY_PT)
        notes = []  # evplan's figures against the paper's: the panel's right-hand title
        if column == "battery_power_w":
            ax.axhline(0, color="k", lw=0.5)
        surrogate = res.cycle.surrogate  # no paper line against a stand-in trace
        if paper == "soc":
            pv = _paper_value(rep, folder, "soc_drop")
            drop = res.summary["soc_drop"]
            note = (
                f"final SOC {res.summary['final_soc'] * 100:.1f} %, SOC drop {drop * 100:.2f} %-pt"
            )
            if pv is not None and not surrogate:
                soc0 = ts["soc"].iloc[0]
                F.mark_level(
                    ax, (soc0 - pv) * 100, f"paper final SOC {(soc0 - pv) * 100:.1f} %", side="left"
                )
                note += (
                    f"; paper {pv * 100:.2f} %-pt: drop {deviation_percent(drop, pv):+.1f} % "
                    "against the paper's"
                )
            notes.append(note)
            ax.plot(ts["time_s"].iloc[-1], ts["soc"].iloc[-1] * 100, "o", color="k", ms=3)
        elif paper and paper != "soc":
            for metric, text in paper:
                pv = _paper_value(rep, folder, metric)
                ours = res.summary[metric]
                # evplan's own peak, with its value and its deviation from the paper
                k = ts[column].idxmax() if metric.startswith("max") else ts[column].idxmin()
                t_k = ts["time_s"][k]
                late = t_k > ts["time_s"].iloc[0] + 0.6 * (
                    ts["time_s"].iloc[-1] - ts["time_s"].iloc[0]
                )
                unit = ylabel[ylabel.find("[") + 1 : ylabel.find("]")]
                note = f"{_FIG_NAMES[metric][0]} {ours * scale:.4g} {unit}"
                if pv is not None and not surrogate:  # the paper's label away from our peak
                    side = "left" if late else "right"
                    F.mark_level(ax, pv * scale, f"{text} {pv * scale:.4g} {unit}", side=side)
                    note += f" (paper {pv * scale:.4g}: {deviation_percent(ours, pv):+.1f} %)"
                notes.append(note)
                ax.plot(t_k, ts[column][k] * scale, "o", color="k", ms=3)
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo - 0.08 * (hi - lo), hi + 0.08 * (hi - lo))  # headroom for the labels
        if notes:
            ax.set_title("evplan " + "; ".join(notes), loc="right", fontsize=F.NOTE_PT)
        ax.set_xlim(ts["time_s"].iloc[0], ts["time_s"].iloc[-1])
    return fig


_FIG_NAMES = {
    "max_battery_power_w": ("peak battery power", 1e-3, "kW"),
    "min_battery_power_w": ("peak regenerative power", 1e-3, "kW"),
    "soc_drop": ("SOC drop", 100, "%-pt"),
    "max_battery_current_a": ("max battery current", 1, "A"),
    "min_battery_current_a": ("min battery current", 1, "A"),
}


_SHORT = {"nedc": "NEDC", "udds": "UDDS", "nrel_class3": "NREL"}


def _short_title(rep, folder: str) -> str:
    """A table's name for an output folder: NEDC, UDDS, NREL or NREL (surrogate)."""
    key = rep.target_keys.get(folder, folder)
    return _SHORT.get(key, folder) + (" (surrogate)" if folder.endswith("surrogate") else "")


#: What the paper states about its cycles and results, checked against evplan's traces.
_CYCLE_CLAIMS = (
    ("nedc", "duration [s]", 1180.0, lambda c, r: c.duration_s),
    ("nedc", "mean speed [km/h]", 33.0, lambda c, r: mps_to_kmh(c.stats().mean_speed_mps)),
    ("udds", "distance [km]", 12.0, lambda c, r: m_to_km(c.total_distance_m)),
    ("udds", "mean speed [km/h]", 32.0, lambda c, r: mps_to_kmh(c.stats().mean_speed_mps)),
    ("udds", "max speed [km/h]", 92.0, lambda c, r: mps_to_kmh(c.stats().max_speed_mps)),
    ("nrel_class3", "distance [km]", 11.0, lambda c, r: m_to_km(c.total_distance_m)),
    ("nrel_class3", "mean speed [km/h]", 11.0, lambda c, r: mps_to_kmh(c.stats().mean_speed_mps)),
)


def _assumptions_page(rep):
    """The model and its assumptions (standing in for the paper's Figs 1-5), and the
    paper's cycle claims against the traces used."""
    fig = F.new_figure(
        F.A4_PORTRAIT,
        title="Model and assumptions (the paper's Figs 1-5: what evplan computes, and how "
        "it differs)",
    )
    gs = fig.add_gridspec(2, 1, height_ratios=[2.2, 1])
    v = rep.vehicle
    b = v.battery
    ocv = b.cells_in_series * np.asarray(b.cell_ocv_v)
    lines = [
        "Road: F = ½ρC_dA(v+v_w)|v+v_w| + C_rr·m·g·cos θ + m·g·sin θ + m_eff·a,"
        "  m_eff = m + J_w/r² + J_m·G²/r²",
        "Driveline: T_m = T_w/(G η_t) in traction; in braking the motor takes the braking "
        "torque (regen gain 100 %, as in the paper) up to its torque curve and what the "
        "battery accepts; friction brakes take the rest.",
        "Motor: loss = s·(k_c T² + k_i ω + k_w ω³) (the paper: an efficiency map as a 2-D "
        "lookup table); P_e = T_m ω + loss.",
        "Battery: R-int, Voc·I = I²R + P (as the paper), SOC by coulomb counting with charge "
        "and discharge efficiency.",
        f"  DIFFERENT FROM THE PAPER: Voc rises with SOC ({ocv.min():.0f}-{ocv.max():.0f} V "
        f"over 0-100 %, {b.cells_in_series:g} cells in series); the paper holds Voc constant.",
        f"  Auxiliaries: a constant {v.auxiliaries.power_w:.0f} W (calibrated).",
        f"Time step {rep.time_step_s:g} s on the linearly interpolated trace (the paper's "
        "Simulink model is continuous-time: peaks are instantaneous); interval-mean speed, "
        "backward-difference acceleration.",
        "",
        "The paper gives no vehicle parameters: they were calibrated to its NEDC and UDDS "
        "figures (evplan calibrate, least squares with a prior, SOC-dependent Voc); the "
        "calibration page lists each estimate, its prior, its range and how much the "
        "figures (rather than the prior) determine it.",
    ]
    F.text_block(fig.add_subplot(gs[0]), lines, fontsize=F.BODY_PT)
    rows = []
    cycles = {rep.target_keys[f]: res.cycle for f, res in rep.results.items()}
    for key, what, paper, ours in _CYCLE_CLAIMS:
        if key not in cycles:
            continue
        x = ours(cycles[key], None)
        note = " (surrogate)" if cycles[key].surrogate else ""
        dev = 100 * (x - paper) / paper
        rows.append(
            [
                _SHORT[key] + note,
                what,
                f"{paper:g}",
                f"{x:.1f}",
                "0.0 %" if abs(dev) < 0.05 else f"{dev:+.1f} %",
            ]
        )
    udds = next((res for f, res in rep.results.items() if rep.target_keys[f] == "udds"), None)
    if udds is not None:
        ts = udds.timeseries
        t_max = float(ts["time_s"][ts["battery_power_w"].idxmax()])
        t_min = float(ts["time_s"][ts["battery_power_w"].idxmin()])
        rows.append(
            [
                "UDDS",
                "time of peak power [s]",
                "180-320",
                f"{t_max:.0f}",
                "inside" if 180 <= t_max <= 320 else "OUTSIDE",
            ]
        )
        rows.append(
            [
                "UDDS",
                "time of minimum power [s]",
                "850-900",
                f"{t_min:.0f}",
                "inside" if 850 <= t_min <= 900 else "OUTSIDE",
            ]
        )
    F.draw_table(
        fig.add_subplot(gs[1]),
        rows,
        ["cycle", "the paper states", "paper", "evplan", "difference"],
        title="The paper's cycle figures and timing claims against the traces used",
        col_widths=[0.2, 0.34, 0.14, 0.14, 0.18],
        fontsize=8,
        highlight=[i for i, r in enumerate(rows) if "OUTSIDE" in r[-1]],
    )
    return fig


def _fits_page(rep):
    """Which calibration (least squares or minimax, SOC-dependent or constant Voc) gives
    which deviation per figure, and at which parameters."""
    fig = F.new_figure(
        F.A4_PORTRAIT, title="Four calibrations of the paper vehicle: deviation per figure"
    )
    gs = fig.add_gridspec(2, 1, height_ratios=[2.0, 1.2])
    f = rep.fits
    fits = list(dict.fromkeys(zip(f["objective"], f["ocv"], strict=True)))
    keys = list(dict.fromkeys(zip(f["cycle"], f["figure"], strict=True)))
    rows, shade = [], []
    for cyc, fig_name in keys:
        row = [f"{cyc.upper()} {_FIG_NAMES[fig_name][0]}"]
        for obj, ocv in fits:
            d = f[(f.objective == obj) & (f.ocv == ocv) & (f.cycle == cyc) & (f.figure == fig_name)]
            x = d.deviation_percent.iloc[0]
            row.append("0.0" if abs(x) < 0.05 else f"{x:+.1f}")
        rows.append(row)
    worst = ["largest |deviation| [%]"]
    inside = ["figures within ±5 %"]
    for obj, ocv in fits:
        d = f[(f.objective == obj) & (f.ocv == ocv)].deviation_percent.abs()
        worst.append(f"{d.max():.1f}")
        inside.append(f"{int((d <= 5).sum())} of {d.size}")
    rows += [worst, inside]
    shade = [len(rows) - 2, len(rows) - 1]
    F.draw_table(
        fig.add_subplot(gs[0]),
        rows,
        [
            "figure [deviation %]",
            *(f"{o}\n{v.replace('SOC-dependent', 'SOC-dep.')}" for o, v in fits),
        ],
        col_widths=[0.36, 0.16, 0.16, 0.16, 0.16],
        fontsize=8,
        highlight=shade,
    )
    notes = ["Parameters on their plausible bounds (the fit wanted to go further):"]
    for obj, ocv in fits:
        b = f[(f.objective == obj) & (f.ocv == ocv)].at_bound.iloc[0]
        notes.append(f"  {obj}, {ocv}: {b or 'none'}")
    notes += [
        "",
        "Can a calibration with plausible parameters match all ten NEDC/UDDS figures within "
        "±5 %? No. The best worst-case miss is that of the minimax fit (with the paper's "
        "constant Voc it is lower), and it needs six parameters on their bounds (auxiliaries, "
        "motor losses, cell resistance, C_d, A, η_t): not a vehicle a reviewer would accept. "
        "The least-squares fits keep plausible parameters and miss one figure (the UDDS peak "
        "current), as the paper's current figures imply two batteries.",
        "The report's other pages use the least-squares fit with SOC-dependent Voc.",
        "Deviation = (|evplan| − |paper|)/|paper|: positive is a larger figure (a higher "
        "peak, a deeper regenerative peak, a larger SOC drop).",
    ]
    F.text_block(fig.add_subplot(gs[1]), notes, fontsize=F.BODY_PT)
    return fig


def _tables_page(rep):
    fig = F.new_figure(F.A4_PORTRAIT, title="The paper's figures against evplan")
    gs = fig.add_gridspec(3, 1, height_ratios=[0.8, 2.2, 0.9])
    # Table 1 of the paper: max/min current per cycle
    rows = []
    for folder, res in rep.results.items():
        s = res.summary
        pmax = _paper_value(rep, folder, "max_battery_current_a")
        pmin = _paper_value(rep, folder, "min_battery_current_a")
        rows.append(
            [
                _short_title(rep, folder),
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
        if abs(r.deviation_percent) > 5:  # surrogate rows too: they miss, and say why
            bad.append(i)
        rows.append(
            [
                _short_title(rep, r.cycle),
                f"{name} [{unit}]",
                f"{r.paper * scale:.4g}",
                f"{r.evplan * scale:.4g}",
                f"{r.deviation_percent:+.1f} %",
            ]
        )
    F.draw_table(
        fig.add_subplot(gs[1]),
        rows,
        ["cycle", "figure", "paper", "evplan", "deviation"],
        title="Every figure the paper reports, against evplan (|deviation| > 5 % shaded)",
        col_widths=[0.2, 0.38, 0.13, 0.13, 0.16],
        fontsize=8,
        highlight=bad,
    )
    notes = [
        "Deviation = (|evplan| − |paper|)/|paper|: positive is a larger figure (a higher peak, "
        "a deeper regenerative peak, a larger SOC drop).",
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
    F.text_block(fig.add_subplot(gs[2]), notes, fontsize=F.NOTE_PT)
    return fig


def _audit_page(rep):
    fig = F.new_figure(
        F.A4_LANDSCAPE,
        title="Energy audit: where the battery's energy goes (sum = Voc·I energy drawn from "
        "the cells)",
    )
    gs = fig.add_gridspec(2, 1, height_ratios=[1, 1.1])
    ax = fig.add_subplot(gs[0])
    audits = {f: r.audit for f, r in rep.results.items()}
    dists = {f: r.summary["distance_m"] for f, r in rep.results.items()}
    F.energy_audit_bars(ax, audits, dists)
    keys = {
        "traction_wh": "traction at the wheels",
        "aero_wh": "aerodynamic drag",
        "rolling_wh": "rolling resistance",
        "friction_brake_wh": "friction brakes",
        "driveline_loss_wh": "driveline losses",
        "motor_loss_wh": "motor losses",
        "battery_loss_wh": "battery I²R losses",
        "auxiliaries_wh": "auxiliaries",
        "regenerated_wh": "regenerated into the battery",
        "battery_terminal_wh": "net at the battery terminals",
    }

    def fmt(x):
        return f"{x:.1f}" if abs(x) >= 0.05 else "0.0"

    rows = [[name] + [fmt(audits[f][k]) for f in audits] for k, name in keys.items()]
    worst = max(a["closure_relative_error"] for a in audits.values())
    rows.append(
        [
            "closure (parts − total)/total",
            *(
                [
                    "< 1e-12" if worst < 1e-12 else f"{audits[f]['closure_relative_error']:.0e}"
                    for f in audits
                ]
            ),
        ]
    )
    titles = [
        rep.titles[f].split(" — ")[0] + (" (surrogate)" if "SURROGATE" in rep.titles[f] else "")
        for f in audits
    ]
    F.draw_table(
        fig.add_subplot(gs[1]),
        rows,
        ["energy [Wh]", *titles],
        fontsize=8,
        col_widths=[0.34, 0.22, 0.22, 0.22],
    )
    return fig


def _calibration_page(rep):
    v = rep.vehicle
    cal = v.meta["calibration"]
    fig = F.new_figure(F.A4_PORTRAIT, title=f"How {v.name} was obtained")
    gs = fig.add_gridspec(4, 1, height_ratios=[1.0, 1.5, 0.4, 1.1])
    sv = ", ".join(f"{s:.3g}" for s in cal["singular_values"])
    text = [
        f"Command: {cal['command']}",
        f"Prior: {cal['reference_vehicle']}; targets: {cal['targets']}; time step "
        f"{cal['time_step_s']} s; σ = {cal['sigma'] * 100:.0f} %; solver: {cal['status']}, "
        f"{cal['iterations']} IPOPT iterations.",
        "Fit: min Σ(r/σ)² + Σx², x = parameter deviation from the prior in units of half its "
        "plausible range; peaks by an active-set iteration on the same model Functions.",
        f"Singular values of J/σ: {sv}.",
        "A value near 0 is a parameter combination the targets cannot see (e.g. C_d vs frontal "
        "area: only C_d·A matters); the prior fixes it.",
    ]
    F.text_block(fig.add_subplot(gs[0]), text, fontsize=F.NOTE_PT)
    rows, flag = [], []
    for k, r in v.meta["calibration_parameters"].items():
        sec, _, key = k.partition(".")
        ratio = r["estimate"] / r["prior"] if r["prior"] else float("nan")
        moved = not 0.5 <= ratio <= 2.0
        if r["at_bound"] or moved:
            flag.append(len(rows))
        rows.append(
            [
                f"{sec}: {label(key)}".replace(" [-]", ""),
                f"{r['prior']:.5g}",
                f"{r['estimate']:.5g}",
                f"{ratio:.2f}" + (" (far)" if moved else ""),
                f"[{r['lower']:g}, {r['upper']:g}]",
                f"{r['data_share']:.2f}",
                "yes" if r["at_bound"] else "",
            ]
        )
    F.draw_table(
        fig.add_subplot(gs[1]),
        rows,
        [
            "parameter",
            "prior",
            "estimate",
            "estimate\n/ prior",
            "plausible range",
            "data\nshare",
            "at\nbound",
        ],
        title="Estimated parameters (shaded: on a bound, or more than 2× from the prior)",
        col_widths=[0.3, 0.12, 0.12, 0.12, 0.16, 0.09, 0.09],
        fontsize=F.NOTE_PT,
        highlight=flag,
    )
    F.text_block(
        fig.add_subplot(gs[2]),
        [
            "Data share: how much of the estimate's certainty comes from the targets rather "
            "than from the prior, from the curvature at the estimate (1: the targets alone, "
            "0: the prior alone). It is local: a parameter far from its prior with a small "
            "data share was moved by the fit, but the targets do not pin it down there; "
            "other values fit them almost as well. Such a value is a fitted number, not a "
            "measurement of the vehicle.",
        ],
        fontsize=F.NOTE_PT,
    )
    rows = []
    for k, r in v.meta["calibration_fit"].items():
        cyc, _, metric = k.partition(".")
        name, scale, unit = _FIG_NAMES[metric]
        rows.append(
            [
                f"{cyc.upper()} {name} [{unit}]",
                f"{r['target'] * scale:.4g}",
                f"{r['fitted'] * scale:.4g}",
                f"{deviation_percent(r['fitted'], r['target']):+.2f} %",
            ]
        )
    F.draw_table(
        fig.add_subplot(gs[3]),
        rows,
        ["target", "paper", "fitted", "deviation"],
        title="Fit per target at the calibration",
        col_widths=[0.46, 0.18, 0.18, 0.18],
        fontsize=F.NOTE_PT,
        highlight=[
            i
            for i, r in enumerate(v.meta["calibration_fit"].values())
            if abs(r["deviation_percent"]) > 5
        ],
    )
    return fig


__all__ = ["report_pages", "write_paper_report"]


def write_paper_report(rep: Reproduction, path: str | Path) -> int:
    """Draw ``rep`` into the PDF at ``path``; returns the number of pages."""
    nrel = "NREL Class 3" + (" (SURROGATE trace)" if rep.nrel_is_surrogate else "")
    footer = f"Urazel & Keskin reproduction · vehicle {rep.vehicle.name} · NEDC, UDDS, {nrel}"
    return write_pdf(
        path, report_pages(rep), title="evplan: Urazel & Keskin reproduction", footer=footer
    )
