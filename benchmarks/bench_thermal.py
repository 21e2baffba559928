"""Weather: what the thermal states cost, and what planning the heating costs and saves.

Run: ``python benchmarks/bench_thermal.py``. Medians of repeated whole calls (the NLP
build, the baseline and the re-simulation included), in one process:

* ``simulate`` UDDS: the Bolt with its thermal states against the same Bolt at one
  temperature (the ratio);
* ``optimize`` UDDS same-stops at 1369 s: the same pair (thermostat heating);
* the heating as a decision (a ±2 K cabin band): UDDS soaked at -6.7 °C (band from
  900 s) and HWFET at -10 °C with the cabin preconditioned to 21 °C (band from the
  start), each against the thermostat on the same speed profile;
* ``range_vs_ambient`` (-30 … 45 °C, two heat sources) on UDDS.
"""

from __future__ import annotations

import statistics
import time

import evplan
from evplan.model.range import range_vs_ambient
from evplan.ocp.trip import Comfort

COLD = "fastsim_chevrolet_bolt_ev_2020_thermal"
WARM = "fastsim_chevrolet_bolt_ev_2020"


def median_time(fn, repeats: int) -> tuple[float, object]:
    out = fn()  # warm-up (builds and compiles)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    udds = evplan.load_cycle("udds")
    cold, warm = evplan.load_vehicle(COLD), evplan.load_vehicle(WARM)
    t_w, _ = median_time(lambda: evplan.simulate(warm, udds), 100)
    t_c, _ = median_time(lambda: evplan.simulate(cold, udds, ambient_temp_c=-6.7), 100)
    winter = cold.replace(**{"environment.ambient_temp_c": -6.7})
    t_v, _ = median_time(lambda: evplan.simulate(winter, udds), 100)
    print(
        f"simulate UDDS: thermal {t_v * 1e3:.2f} ms on a vehicle set to -6.7 °C "
        f"({t_v / t_w:.2f}x), {t_c * 1e3:.2f} ms with ambient_temp_c= per call (a new "
        f"vehicle each call: {t_c / t_w:.2f}x); one temperature {t_w * 1e3:.2f} ms; goal 1.5x"
    )

    def opt(v, **kw):
        return evplan.optimize(v, cycle="udds", mode="same-stops", trip_time_s=1369, **kw)

    o_w, r_w = median_time(lambda: opt(warm), 3)
    o_c, r_c = median_time(lambda: opt(cold, ambient_temp_c=-6.7), 3)
    print(
        f"optimize UDDS same-stops 1369 s: thermal (thermostat, -6.7 °C) {o_c:.2f} s "
        f"({r_c.iterations} it), one temperature {o_w:.2f} s ({r_w.iterations} it); goal 2 s"
    )
    cases = (
        (
            "UDDS soaked at -6.7 °C, band from 900 s",
            "udds",
            {"ambient_temp_c": -6.7},
            Comfort(cabin_band_k=2.0, cabin_warmup_s=900.0),
            1369.0,
        ),
        (
            "HWFET at -10 °C, cabin at 21 °C, band from 0 s",
            "hwfet",
            {"ambient_temp_c": -10.0, "cabin_start_c": 21.0, "pack_start_c": 15.0},
            Comfort(cabin_band_k=2.0, cabin_warmup_s=0.0),
            None,
        ),
    )
    for label, cyc, weather, comfort, limit in cases:
        t0 = time.perf_counter()
        r = evplan.optimize(
            cold, cycle=cyc, mode="same-stops", trip_time_s=limit, comfort=comfort, **weather
        )
        dt = time.perf_counter() - t0
        s = r.summary()
        th = evplan.optimize(cold, cycle=cyc, mode="same-stops", trip_time_s=limit, **weather)
        print(
            f"planned heating, {label}: {dt:.1f} s ({r.iterations} it), SOC drop "
            f"{s['soc_drop'] * 100:.3f} %-pt; thermostat on the same speeds "
            f"{s['thermostat_soc_drop'] * 100:.3f} %-pt "
            f"(saves {s['heating_saving_percent']:.2f} %); "
            f"a thermostat at the band's edge {s['edge_thermostat_soc_drop'] * 100:.3f} %-pt "
            f"(saves {s['heating_saving_vs_edge_percent']:.2f} %); "
            f"the thermostat's own optimum {th.resimulated_soc_drop * 100:.3f} %-pt "
            f"(saves {100 * (1 - r.resimulated_soc_drop / th.resimulated_soc_drop):.2f} %); HVAC "
            f"{s['hvac_energy_wh']:.0f} vs {s['thermostat_hvac_energy_wh']:.0f} Wh"
        )
    t0 = time.perf_counter()
    range_vs_ambient(cold, udds)
    dt = time.perf_counter() - t0
    print(f"range_vs_ambient UDDS (17 temperatures x 2 heat sources): {dt:.1f} s")


if __name__ == "__main__":
    main()
