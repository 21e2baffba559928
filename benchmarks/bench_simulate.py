"""Simulation speed: the figures of the interactive-speed issue.

Run: ``python benchmarks/bench_simulate.py`` (``pip install fastsim`` for the FASTSim
ratio; FASTSim is not an evplan dependency). Every figure is a median of repeated runs,
both kernel paths in the same process (``EVPLAN_KERNELS=interpreted`` switches them):

* ``simulate()`` UDDS, full result (summary, audit; the DataFrames built on first access),
  and the same with the DataFrame built; FASTSim 3 on UDDS in the same run, and the ratio;
* ``simulate_batch`` of 1000 UDDS mass variants;
* a 24-h trace at 10 Hz (864 000 steps) through ``simulate``, with the peak memory
  (a subprocess, its maximum resident set);
* the first call ever (kernels compiled into an empty cache; a subprocess);
* ``evplan cycles list`` (a subprocess: import time);
* forward-facing UDDS and the range on repeated UDDS.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import evplan
from evplan.kernels import kernel_path

HERE = os.path.dirname(os.path.abspath(__file__))


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up (builds and caches the Functions)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def fastsim_udds_s() -> float | None:
    try:
        import fastsim as fsim
    except ImportError:
        return None
    veh = fsim.Vehicle.from_resource("2016 Nissan Leaf 30 kWh thrml.yaml")
    cyc = fsim.Cycle.from_resource("udds.csv")

    def run():
        sd = fsim.SimDrive(veh, cyc)
        sd.run()

    return median_time(run, 15)


def day_trace() -> evplan.DriveCycle:
    """24 h at 10 Hz: UDDS repeated, resampled (864 000 steps)."""
    u = evplan.load_cycle("udds")
    reps = int(np.ceil(86_400 / u.duration_s))
    t = np.arange(0, 86_400.0 + 1e-9, 0.1)
    v = np.interp(t % u.duration_s, u.time_s, u.speed_mps)
    v[0] = v[-1] = 0.0
    return evplan.DriveCycle(name=f"udds_x{reps}_10hz", time_s=t, speed_mps=v)


def subprocess_run(code: str, env: dict) -> tuple[float, float]:
    """(wall seconds, peak resident MB) of ``python -c code``."""
    # VmHWM is the peak of this process image (ru_maxrss would include the parent's
    # memory at fork time)
    wrapper = (
        "import time\nt0 = time.perf_counter()\n" + code + "\n"
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1]\n"
        "print(time.perf_counter() - t0, hwm)"
    )
    out = subprocess.run(
        [sys.executable, "-c", wrapper], capture_output=True, text=True, env=env, check=True
    )
    secs, kb = out.stdout.split()[-2:]
    return float(secs), float(kb) / 1024


def main() -> None:
    vehicle = evplan.load_vehicle("nissan_leaf_30kwh")
    udds = evplan.load_cycle("udds")
    masses = np.linspace(1000.0, 2500.0, 1000)
    print(f"vehicle {vehicle.name}; this machine: kernels {kernel_path()}")
    rows = {}
    for path in ("compiled", "interpreted"):
        if path == "compiled" and kernel_path() != "compiled":
            continue
        os.environ["EVPLAN_KERNELS"] = path
        t_sim = median_time(lambda: evplan.simulate(vehicle, udds), 50)
        t_df = median_time(lambda: evplan.simulate(vehicle, udds).timeseries, 30)
        t_batch = median_time(
            lambda: evplan.simulate_batch(vehicle, udds, {"body.mass_kg": masses}), 5
        )
        rows[path] = (t_sim, t_df, t_batch)
    os.environ.pop("EVPLAN_KERNELS", None)
    t_fs = fastsim_udds_s()
    print(f"{'':<34}{'compiled':>12}{'interpreted':>14}")
    for i, label in enumerate(
        (
            "simulate UDDS, full result [ms]",
            "  with the DataFrame built [ms]",
            "batch 1000 UDDS [s]",
        )
    ):
        vals = [rows[p][i] if p in rows else float("nan") for p in ("compiled", "interpreted")]
        scale = 1e3 if i < 2 else 1.0
        print(f"{label:<34}{vals[0] * scale:>12.3f}{vals[1] * scale:>14.3f}")
    if t_fs is not None:
        best = rows.get("compiled", rows["interpreted"])[0]
        print(
            f"FASTSim 3 UDDS (2016 Leaf 30 kWh thrml): {t_fs * 1e3:.1f} ms; evplan "
            f"{t_fs / best:.0f}x faster (compiled), {t_fs / rows['interpreted'][0]:.0f}x "
            "(interpreted)"
        )
    else:
        print("FASTSim not installed (pip install fastsim): no ratio")
    rc = evplan.load_vehicle("nissan_leaf_30kwh_2rc")
    evplan.simulate(rc, udds)  # build (and compile) the RC kernel first
    t_rc = median_time(lambda: evplan.simulate(rc, udds), 50)
    best = rows.get("compiled", rows["interpreted"])[0]
    print(
        f"simulate UDDS, 2-RC battery (nissan_leaf_30kwh_2rc): {t_rc * 1e3:.3f} ms "
        f"({t_rc / best:.2f}x the R-int run)"
    )
    bolt = evplan.load_vehicle("fastsim_chevrolet_bolt_ev_2020")
    warm = evplan.load_vehicle("fastsim_chevrolet_bolt_ev_2020_thermal")
    t_b = median_time(lambda: evplan.simulate(bolt, udds), 50)
    t_w = median_time(lambda: evplan.simulate(warm, udds, ambient_temp_c=-6.7), 50)
    print(
        f"simulate UDDS, Bolt with the thermal states at -6.7 °C: {t_w * 1e3:.3f} ms, the same "
        f"Bolt at one temperature {t_b * 1e3:.3f} ms ({t_w / t_b:.2f}x)"
    )

    code = (
        f"import sys; sys.path.insert(0, {HERE!r})\n"
        "import evplan\nfrom bench_simulate import day_trace\n"
        "c = day_trace()\nv = evplan.load_vehicle('nissan_leaf_30kwh')\n"
        "v = v.replace(**{'battery.cell_capacity_ah': 150.0})  # lasts the day\n"
        "evplan.simulate(v, c)\n"
        "t1 = time.perf_counter(); r = evplan.simulate(v, c); t0 = t1\n"
        "assert r.summary['completed'], r.summary['warnings']\n"
    )
    for path in ("compiled", "interpreted"):
        env = {**os.environ, "EVPLAN_KERNELS": path}
        secs, mb = subprocess_run(code, env)
        print(f"24 h at 10 Hz (864 000 steps), simulate, {path}: {secs:.2f} s, peak {mb:.0f} MB")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "EVPLAN_CACHE_DIR": cache}
        first, _ = subprocess_run(
            "import evplan\nevplan.simulate(evplan.load_vehicle('nissan_leaf_30kwh'), "
            "evplan.load_cycle('udds'))",
            env,
        )
        again, _ = subprocess_run(
            "import evplan\nevplan.simulate(evplan.load_vehicle('nissan_leaf_30kwh'), "
            "evplan.load_cycle('udds'))",
            env,
        )
    print(f"first simulate ever (imports + kernel compile): {first:.2f} s; cached: {again:.2f} s")
    evplan_cli = os.path.join(os.path.dirname(sys.executable), "evplan")
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run([evplan_cli, "cycles", "list"], capture_output=True, check=True)
        times.append(time.perf_counter() - t0)
    print(f"evplan cycles list: {statistics.median(times):.2f} s")

    from evplan.driving import design_driver, simulate_forward
    from evplan.model.range import estimate_range

    design = design_driver(vehicle)
    t_fwd = median_time(lambda: simulate_forward(vehicle, udds, design), 10)
    print(f"forward-facing UDDS (PI driver, 10 substeps/s): {t_fwd * 1e3:.1f} ms")
    t_range = median_time(lambda: estimate_range(vehicle, udds), 5)
    rr = estimate_range(vehicle, udds)
    print(f"range on repeated UDDS: {rr.range_km:.1f} km ({rr.cycles_completed} cycles)", end="")
    print(f", {t_range:.3f} s")


if __name__ == "__main__":
    main()
