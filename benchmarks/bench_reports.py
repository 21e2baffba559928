"""Report and command-line speed: what a user waits for beyond the solves.

Run: ``python benchmarks/bench_reports.py``. Medians of repeated runs:

* ``evplan --version`` and ``evplan --help`` (subprocesses: the import cost);
* each report's PDF, drawn and written from a finished result, per page (goal 0.3 s),
  with the page-layout check off (as users run it) and on (as the tests run it);
* ``evplan optimize --cycle udds --mode same-stops --trip-time-s 1369`` end to end, and
  the part of it that is not the solve (goal: 2 s beyond the solve).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LEAF = "nissan_leaf_30kwh"


def median(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def cli(*argv: str, env: dict | None = None) -> None:
    subprocess.run(
        [sys.executable, "-m", "evplan", *argv],
        check=True,
        capture_output=True,
        env={**os.environ, **(env or {})},
    )


def reports(folder: Path) -> dict:
    """name -> (writer of the PDF into a path, result)."""
    import evplan
    from evplan.driving import simulate_forward
    from evplan.ocp.replan import Disturbance
    from evplan.reports.eco import write_eco_report, write_pareto_report
    from evplan.reports.forward import write_forward_report
    from evplan.reports.lights import write_lights_report, write_replan_report
    from evplan.reports.paper import write_paper_report
    from evplan.studies.urazel_keskin import run_paper

    stops = evplan.optimize(LEAF, cycle="udds", mode="same-stops", trip_time_s=1369)
    route = evplan.load_route("hilly_commute")
    on_route = evplan.optimize(LEAF, route=route, trip_time_s=600)
    lights = evplan.optimize(LEAF, route="three_lights", trip_time_s=300)
    front = evplan.pareto(LEAF, "nedc", points=4)
    fwd = simulate_forward(evplan.load_vehicle(LEAF), evplan.load_cycle("us06"))
    rp = evplan.replan(LEAF, "three_lights", 300, disturbances=[Disturbance("gust", 30, 60, 8)])
    paper = run_paper()
    return {
        "eco (same-stops)": lambda p: write_eco_report(stops, p),
        "eco (route)": lambda p: write_eco_report(on_route, p, route=route),
        "traffic lights": lambda p: write_lights_report(lights, p),
        "pareto (4 points)": lambda p: write_pareto_report(front, p),
        "forward": lambda p: write_forward_report(fwd, p),
        "replan": lambda p: write_replan_report(rp, p),
        "paper": lambda p: write_paper_report(paper, p),
    }


def main() -> None:
    print(f"evplan --version: {median(lambda: cli('--version')):.3f} s (goal 0.3 s)")
    print(f"evplan --help:    {median(lambda: cli('--help')):.3f} s (goal 0.3 s)")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        os.environ["EVPLAN_LAYOUT_CHECK"] = "0"
        writers = reports(folder)
        print("report pages, drawn and written [s per page] (layout check off / on):")
        for name, write in writers.items():
            path = folder / "r.pdf"
            pages = write(path)
            off = median(lambda w=write, p=path: w(p), 3)
            os.environ["EVPLAN_LAYOUT_CHECK"] = "1"
            on = median(lambda w=write, p=path: w(p), 3)
            os.environ["EVPLAN_LAYOUT_CHECK"] = "0"
            print(f"  {name:<20} {pages:>2} pages  {off / pages:.3f} / {on / pages:.3f}")
        out = folder / "opt"
        argv = ["optimize", "--vehicle", LEAF, "--cycle", "udds", "--mode", "same-stops"]
        argv += ["--trip-time-s", "1369", "--quiet", "--out", str(out)]
        walls, solves = [], []
        for _ in range(3):
            t0 = time.perf_counter()
            cli(*argv, env={"EVPLAN_LAYOUT_CHECK": "0"})
            walls.append(time.perf_counter() - t0)
            s = json.loads((out / "summary.json").read_text())
            solves.append(s["solve_time_s"] + s["build_time_s"])
        wall, solve = statistics.median(walls), statistics.median(solves)
        print(
            f"evplan optimize udds same-stops 1369 s: {wall:.2f} s, of which solve and build "
            f"{solve:.2f} s: {wall - solve:.2f} s beyond the solve (goal 2 s)"
        )


if __name__ == "__main__":
    main()
