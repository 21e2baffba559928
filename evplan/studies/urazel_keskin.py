"""The Urazel & Keskin study: their three cycles, their figures, a paper-vs-evplan report.

Urazel & Keskin, *Electric Drive Vehicle Model and Simulation with MATLAB*, simulate one
BEV on NEDC, UDDS and NREL's DriveCAT "Class 3" cycle and report peak battery power and
regeneration, final SOC and extreme currents per cycle. Everything specific to that
paper lives here: which traces stand for its cycles, the time step its peaks are read
on, the calibrated paper vehicle, and :func:`reproduce` (``evplan reproduce --out DIR``),
the main job of evplan. The report pages are drawn by :mod:`evplan.reports.paper`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from evplan.calibration import Target, deviation_percent, load_targets
from evplan.cycles import DriveCycle, load_cycle, read_csv
from evplan.errors import InputError
from evplan.io import OutputSet
from evplan.model import SimulationResult, Vehicle, load_vehicle, simulate
from evplan.model.simulate import SIMULATION_FILES

#: The packaged vehicle calibrated to the paper's figures (``evplan calibrate``).
PAPER_VEHICLE = "urazel_keskin_calibrated"
#: The four calibrations of the paper vehicle: (objective, open-circuit voltage) -> vehicle.
PAPER_FITS: dict[tuple[str, str], str] = {
    ("least squares", "SOC-dependent Voc"): "urazel_keskin_calibrated",
    ("least squares", "constant Voc"): "urazel_keskin_constant_ocv",
    ("minimax", "SOC-dependent Voc"): "urazel_keskin_minimax",
    ("minimax", "constant Voc"): "urazel_keskin_constant_ocv_minimax",
}
#: The packaged target set with the paper's figures.
PAPER_TARGETS = "urazel_keskin"
#: The reproduction report's file name.
PDF_NAME = "paper_reproduction.pdf"
#: Display titles of the paper's cycles, by target key.
CYCLE_TITLES = {"nedc": "NEDC", "udds": "UDDS", "nrel_class3": "NREL Class 3"}
#: Target cycle key -> packaged cycle used when no file is given. The NREL DriveCAT
#: "Class 3" cycle is not available offline; its surrogate stands in.
CYCLE_ALIASES = {"nedc": "nedc", "udds": "udds", "nrel_class3": "nrel_class3_surrogate"}
#: Time step the paper's figures are reproduced on [s]. The paper's MATLAB/Simulink model
#: runs in continuous time on the linearly interpolated trace, so its peaks are
#: instantaneous; with evplan's interval-mean scheme a 1-s step under-reads sharp peaks
#: (UDDS peak power by about 4 %), while energies and SOC do not depend on the step.
PAPER_TIME_STEP_S = 0.2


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
        figure the paper reports (SOC as ``soc_drop``), compared as magnitudes
        (:func:`evplan.calibration.deviation_percent`: positive is a larger figure).
    targets : list of Target
        The paper's figures.
    citation : str
    nrel_is_surrogate : bool
    time_step_s : float
    titles : dict of str to str
        Display title per output folder (a surrogate trace says so).
    target_keys : dict of str to str
        The paper's cycle key (``nedc``, ``udds``, ``nrel_class3``) per output folder.
    fits : pandas.DataFrame
        Per calibration of :data:`PAPER_FITS` (columns ``objective``, ``ocv``,
        ``vehicle``) and NEDC/UDDS figure (``cycle``, ``figure``): ``deviation_percent``
        of a simulation of that vehicle, and ``at_bound`` (its parameters on their bounds).
    written : list of Path
        Files written by :func:`reproduce` (empty for :func:`run_paper`).
    """

    vehicle: Vehicle
    results: dict[str, SimulationResult]
    comparison: pd.DataFrame
    targets: list[Target]
    citation: str
    nrel_is_surrogate: bool
    time_step_s: float
    titles: dict[str, str] = field(default_factory=dict)
    target_keys: dict[str, str] = field(default_factory=dict)
    fits: pd.DataFrame = field(default_factory=pd.DataFrame)
    written: list = field(default_factory=list)


def paper_cycles(nrel_class3: str | Path | None = None) -> dict[str, tuple[str, DriveCycle]]:
    """Target key -> (output folder name, cycle). Reads (and validates) the NREL file first."""
    if nrel_class3 is not None:
        nrel = read_csv(nrel_class3, name="nrel_class3")
        if not nrel.total_distance_m > 1.0:
            raise InputError(
                "the NREL Class 3 trace never moves: give the DriveCAT export of the cycle",
                source=str(nrel_class3),
            )
        nrel_folder = "nrel_class3"
    else:
        nrel = load_cycle(CYCLE_ALIASES["nrel_class3"])
        nrel_folder = nrel.name
    return {
        "nedc": ("nedc", load_cycle(CYCLE_ALIASES["nedc"])),
        "udds": ("udds", load_cycle(CYCLE_ALIASES["udds"])),
        "nrel_class3": (nrel_folder, nrel),
    }


def run_paper(
    vehicle: Vehicle | str | Path = PAPER_VEHICLE,
    *,
    nrel_class3: str | Path | None = None,
    time_step_s: float = PAPER_TIME_STEP_S,
    progress: Callable[[str], None] | None = None,
) -> Reproduction:
    """Simulate the paper's three cycles and compare with its figures (writes nothing).

    Parameters
    ----------
    vehicle : Vehicle, str or Path
        The paper vehicle (default: the packaged calibrated one).
    nrel_class3 : path, optional
        The real NREL DriveCAT "Class 3" CSV; without it the packaged surrogate is used.
    time_step_s : float
        The cycles are resampled to this step [s], see :data:`PAPER_TIME_STEP_S`.
    progress : callable, optional
        Called with a short message per step.
    """
    return _run(load_vehicle(vehicle), paper_cycles(nrel_class3), time_step_s, progress)


def _run(veh, cycles, time_step_s, progress) -> Reproduction:
    say = progress or (lambda _msg: None)
    if not (isinstance(time_step_s, int | float) and 0 < time_step_s <= 10):
        raise InputError(f"must be in (0, 10] s, got {time_step_s!r}", source="time_step_s")
    targets, meta = load_targets(PAPER_TARGETS)
    results: dict[str, SimulationResult] = {}
    folder_of, titles = {}, {}
    surrogate = cycles["nrel_class3"][1].surrogate
    for key, (folder, cycle) in cycles.items():
        say(f"simulating {CYCLE_TITLES[key]} ({folder}) at {time_step_s:g} s steps")
        results[folder] = simulate(veh, cycle.resample(time_step_s))
        folder_of[key] = folder
        titles[folder] = CYCLE_TITLES[key] + (
            " — SURROGATE trace (real DriveCAT cycle not available)" if cycle.surrogate else ""
        )
    rows = []
    for t in targets:
        ours = results[folder_of[t.cycle]].summary[t.metric]
        rows.append(
            {
                "cycle": folder_of[t.cycle],
                "figure": t.metric,
                "paper": t.value,
                "evplan": ours,
                "deviation_percent": deviation_percent(ours, t.value),
            }
        )
    fits = compare_fits({k: cycles[k][1].resample(time_step_s) for k in ("nedc", "udds")}, targets)
    return Reproduction(
        fits=fits,
        vehicle=veh,
        results=results,
        comparison=pd.DataFrame(rows),
        targets=targets,
        citation=meta.get("citation", ""),
        nrel_is_surrogate=surrogate,
        time_step_s=time_step_s,
        titles=titles,
        target_keys={folder: key for key, folder in folder_of.items()},
    )


def compare_fits(cycles: dict[str, DriveCycle], targets: list[Target]) -> pd.DataFrame:
    """Every NEDC/UDDS figure's deviation under each packaged calibration (:data:`PAPER_FITS`)."""
    rows = []
    for (objective, ocv), name in PAPER_FITS.items():
        veh = load_vehicle(name)
        bounds = [k for k, e in veh.meta.get("calibration_parameters", {}).items() if e["at_bound"]]
        sims = {k: simulate(veh, c).summary for k, c in cycles.items()}
        for t in targets:
            if t.cycle in sims:
                ours = sims[t.cycle][t.metric]
                rows.append(
                    {
                        "objective": objective,
                        "ocv": ocv,
                        "vehicle": name,
                        "cycle": t.cycle,
                        "figure": t.metric,
                        "deviation_percent": deviation_percent(ours, t.value),
                        "at_bound": ", ".join(bounds),
                    }
                )
    return pd.DataFrame(rows)


def reproduce(
    out_dir: str | Path,
    *,
    vehicle: Vehicle | str | Path = PAPER_VEHICLE,
    nrel_class3: str | Path | None = None,
    time_step_s: float = PAPER_TIME_STEP_S,
    progress: Callable[[str], None] | None = None,
) -> Reproduction:
    """Run the paper's study and write ``out_dir``.

    Writes ``paper_reproduction.pdf``, ``comparison.csv``, ``fits.csv`` (every figure
    under each of the four calibrations, :func:`compare_fits`) and, per cycle,
    ``<cycle>/timeseries.csv`` and ``<cycle>/summary.json`` as one
    :class:`evplan.io.OutputSet`: the inputs and the output folder are checked before
    anything is computed, files evplan did not write are never touched, and the set is
    written together at the end or not at all.

    Parameters are those of :func:`run_paper`.
    """
    from evplan.reports.paper import write_paper_report

    say = progress or (lambda _msg: None)
    veh = load_vehicle(vehicle)
    cycles = paper_cycles(nrel_class3)
    names = [PDF_NAME, "comparison.csv", "fits.csv"]
    names += [f"{folder}/{n}" for folder, _ in cycles.values() for n in SIMULATION_FILES]
    out = OutputSet(out_dir, names)
    rep = _run(veh, cycles, time_step_s, say)
    with out:
        for folder, res in rep.results.items():
            for name, text in res.files().items():
                out.write(f"{folder}/{name}", text)
        out.write("comparison.csv", rep.comparison.to_csv(index=False))
        out.write("fits.csv", rep.fits.to_csv(index=False))
        say("writing the PDF report")
        say(f"{write_paper_report(rep, out.path(PDF_NAME))} pages")
    object.__setattr__(rep, "written", out.written)
    return rep
