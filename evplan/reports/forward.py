"""PDF pages for forward-facing (closed-loop driver) simulations."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, NullFormatter

from evplan.driving.forward import TRACE_TOLERANCE_MPS
from evplan.driving.quality import J2951_METRICS
from evplan.reports import figures as F
from evplan.reports.pdf import write_pdf
from evplan.units import mps_to_kmh, w_to_kw

if TYPE_CHECKING:
    from evplan.driving import DriverDesign, ForwardResult


def tracking_page(fr: ForwardResult) -> Figure:
    """Target vs driven speed, tracking error, SOC forward vs backward, J2951 metrics."""
    fig = F.new_figure(
        F.A4_LANDSCAPE,
        title=f"{fr.target.name}: target vs driven speed"
        + (f", behind in {len(fr.misses)} stretches (shaded)" if len(fr.misses) else ""),
    )
    gs = fig.add_gridspec(3, 2, width_ratios=[2.2, 1], height_ratios=[1.2, 1, 1])
    tr = fr.tracking
    ax = fig.add_subplot(gs[0, 0])
    ax.plot(  # the target wide and light underneath, so it shows where they coincide
        tr["time_s"],
        mps_to_kmh(tr["target_speed_mps"]),
        color="#bbbbbb",
        lw=3.0,
        label="target",
        zorder=1,
    )
    ax.plot(
        tr["time_s"],
        mps_to_kmh(tr["speed_mps"]),
        color=F.COLORS["optimal"],
        lw=0.8,
        label="driven (closed loop)",
        zorder=2,
    )
    for r in fr.misses.itertuples():
        ax.axvspan(r.start_s, r.end_s, color=F.COLORS["power"], alpha=0.15)
    ax.set_ylabel("Speed [km/h]")
    ax.set_xlabel("Time [s]")
    ax.legend(fontsize=F.NOTE_PT, loc="lower left", bbox_to_anchor=(0, 1.0), ncols=2, frameon=False)
    ax.grid(True, lw=0.3)
    ax = fig.add_subplot(gs[1, 0], sharex=ax)
    F.plot_series(
        ax,
        tr,
        "error_mps",
        scale=mps_to_kmh(1.0),
        unit_label="Target − driven [km/h]",
        color=F.COLORS["current"],
    )
    band = mps_to_kmh(TRACE_TOLERANCE_MPS)
    ax.axhspan(-band, band, color="#2ca02c", alpha=0.12, lw=0)
    F.mark_level(ax, band, f"+2 mph ({band:.2f} km/h) tolerance", color="#2ca02c")
    F.mark_level(ax, -band, f"−2 mph ({band:.2f} km/h)", color="#2ca02c")
    lo, hi = ax.get_ylim()
    ax.set_ylim(min(lo, -1.4 * band), max(hi, 1.4 * band))
    ax.set_xlabel("Time [s]")
    ax = fig.add_subplot(gs[2, 0], sharex=ax)
    fwd, bwd = fr.result.timeseries, fr.backward.timeseries
    n = min(len(fwd), len(bwd))
    gap = (fwd["soc"].to_numpy()[:n] - bwd["soc"].to_numpy()[:n]) * 100
    ax.plot(fwd["time_s"].to_numpy()[:n], gap, color=F.COLORS["soc"], lw=0.9)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_ylabel("SOC forward − backward [%-pt]")
    ax.set_xlabel("Time [s]")
    ax.grid(True, lw=0.3)
    s = fr.summary()
    m = fr.metrics
    rows = [
        [
            k.replace("_percent", " [%]").replace("_mps", " [m/s]"),
            f"{m[k]:+.3f}",
            ("ok" if m["within_bands"].get(k) else "OUT") if k in m["within_bands"] else "-",
        ]
        for k in J2951_METRICS
    ]
    rows += [
        ["SOC drop fwd [%-pt]", f"{s['soc_drop_forward'] * 100:.4f}", ""],
        ["SOC drop bwd [%-pt]", f"{s['soc_drop_backward'] * 100:.4f}", ""],
        ["SOC gap [% of drop]", f"{s['soc_gap_percent']:+.3f}", ""],
        ["max |error| [km/h]", f"{mps_to_kmh(s['max_speed_error_mps']):.2f}", ""],
    ]
    F.draw_table(
        fig.add_subplot(gs[:2, 1]),
        rows,
        ["SAE J2951", "value", "EPA band"],
        fontsize=F.NOTE_PT,
        col_widths=[0.5, 0.28, 0.22],
        highlight=[i for i, r in enumerate(rows) if r[2] == "OUT"],
    )
    return fig


def battery_page(fr: ForwardResult) -> Figure:
    """Motor shaft power, battery power and current of the driven run, each with its
    limits, and the steps where the vehicle cannot follow (trace misses) marked: the
    reader sees which limit binds."""
    behind = f", behind the target in {len(fr.misses)} stretches (shaded)" if len(fr.misses) else ""
    fig = F.new_figure(
        F.A4_LANDSCAPE,
        title=f"{fr.target.name}: motor and battery of the driven run{behind}",
    )
    axm, ax1, ax2 = fig.subplots(3, 1, sharex=True)
    ts = fr.result.timeseries
    veh = fr.result.vehicle
    b, m = veh.battery, veh.motor
    t = ts["time_s"].to_numpy()
    miss = ts["trace_miss"].to_numpy()
    axm.plot(t, w_to_kw(ts["motor_mechanical_power_w"]), color=F.COLORS["speed"], lw=0.8)
    F.mark_level(
        axm,
        w_to_kw(m.peak_power_w),
        f"motor peak power {w_to_kw(m.peak_power_w):g} kW",
        side="left",
    )
    ax1.plot(t, w_to_kw(ts["battery_power_w"]), color=F.COLORS["power"], lw=0.8)
    F.mark_level(
        ax1,
        w_to_kw(b.max_discharge_power_w),
        f"discharge limit {w_to_kw(b.max_discharge_power_w):g} kW",
        side="left",
    )
    F.mark_level(
        ax1,
        -w_to_kw(b.max_charge_power_w),
        f"charge limit −{w_to_kw(b.max_charge_power_w):g} kW",
        side="left",
    )
    ax2.plot(t, ts["battery_current_a"], color=F.COLORS["current"], lw=0.8)
    for ax in (axm, ax1, ax2):
        ax.axhline(0, color="k", lw=0.4)
        for r in fr.misses.itertuples():
            ax.axvspan(r.start_s, r.end_s, color=F.COLORS["power"], alpha=0.12, lw=0)
        ax.grid(True, lw=0.3)
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo - 0.08 * (hi - lo), hi + 0.12 * (hi - lo))
        ax.set_xlabel("Time [s]")
        ax.label_outer()
    if miss.any():
        for ax, col in ((axm, "motor_mechanical_power_w"), (ax1, "battery_power_w")):
            ax.plot(
                t[miss],
                w_to_kw(ts[col].to_numpy()[miss]),
                "x",
                color="k",
                ms=3,
                label="step beyond a limit (trace miss)",
            )
        F.legend(axm)
    axm.set_ylabel("Motor shaft power [kW]")
    ax1.set_ylabel("Battery power [kW]")
    ax2.set_ylabel("Battery current [A]")
    return fig


def design_page(design: DriverDesign) -> Figure:
    """Driver design: Bode plot, closed-loop step response, margins over speed."""
    fig = F.new_figure(
        F.A4_LANDSCAPE, title="The driver (speed PI, gain-scheduled): design and margins"
    )
    gs = fig.add_gridspec(2, 2)
    axm, axs = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1])
    axp = fig.add_subplot(gs[1, 0], sharex=axm)
    for speed in design.gains.speeds_mps:
        b = design.bode_data(speed)
        axm.semilogx(b["omega_radps"], b["magnitude_db"], lw=0.9, label=f"{speed:g} m/s")
        axp.semilogx(b["omega_radps"], b["phase_deg"], lw=0.9)
        st = design.step_data(speed)
        axs.plot(st["time_s"], st["response"], lw=0.9, label=f"{speed:g} m/s")
    axm.axhline(0, color="k", lw=0.5)
    axm.axvline(design.bandwidth_radps, color="k", ls=":", lw=0.6)
    axm.set_ylabel("|L(jω)| [dB]")
    axm.set_xlabel("Angular frequency [rad/s]")
    axm.set_title(
        f"Open loop (PI × plant), crossover {design.bandwidth_radps:g} rad/s",
        loc="left",
        fontsize=10,
    )
    F.legend(axm, title="design speed")
    F.mark_level(
        axp,
        -180 + design.phase_margin_deg,
        f"−180° + {design.phase_margin_deg:g}° (the requested phase margin)",
        color="k",
    )
    axp.set_ylabel("∠L(jω) [deg]")
    axp.set_xlabel("Angular frequency [rad/s]")
    axs.set_xlabel("Time [s]")
    axs.set_ylabel("Speed response to a 1 m/s step [m/s]")
    axs.set_title(
        "Closed-loop step response, the same at every design speed\n(gains scheduled to "
        "one crossover and phase margin)",
        loc="left",
        fontsize=9,
    )
    for a in (axm, axp, axs):
        a.grid(True, which="both", lw=0.3)
    for a in (axm, axp):  # plain numbers: no mathtext (its parser costs a first page 0.3 s)
        a.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        a.xaxis.set_minor_formatter(NullFormatter())
    mg = design.margins
    rows = [
        [
            f"{r.speed_mps:g}",
            f"{r.kp_n_per_mps:.0f}",
            f"{r.ki_n_per_m:.0f}",
            "inf" if not np.isfinite(r.gain_margin) else f"{r.gain_margin:.2f}",
            f"{r.phase_margin_deg:.1f}",
            f"{r.crossover_radps:.3f}",
        ]
        for r in mg.itertuples()
    ]
    F.draw_table(
        fig.add_subplot(gs[1, 1]),
        rows,
        ["v [m/s]", "Kp [N·s/m]", "Ki [N/m]", "GM", "PM [°]", "ω_c [rad/s]"],
        fontsize=F.NOTE_PT,
        title=f"Gains and margins (GM gain, PM phase margin, requested "
        f"{design.phase_margin_deg:g}°; ω_c crossover)",
    )
    return fig


def write_forward_report(fr: ForwardResult, path: str | Path) -> int:
    """PDF with the tracking page and, when the driver was designed here, the design page."""

    def pages():
        yield tracking_page(fr)
        yield battery_page(fr)
        if fr.design is not None:
            yield design_page(fr.design)

    c = fr.target
    footer = f"forward simulation · vehicle {fr.result.vehicle.name} · cycle {c.name}" + (
        " (SURROGATE trace)" if c.surrogate else ""
    )
    return write_pdf(path, pages(), title=f"evplan forward simulation {c.name}", footer=footer)
