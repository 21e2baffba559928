"""Studies at scale: a study file run as Dask tasks, local by default, a cluster by address.

A study (TOML) names vehicles, cycles, a parameter grid and the job per case::

    [study]
    name = "fleet"
    job = "simulate"                  # simulate | range | optimize | forward
    vehicles = ["nissan_leaf_30kwh"]  # packaged names or paths
    cycles = ["udds", "hwfet"]        # packaged names or paths
    combine = "product"               # product (full factorial) or zip

    [grid]                            # any name simulate_batch can vary
    "body.mass_kg" = [1400.0, 1600.0, 1800.0]
    "auxiliaries.power_w" = { start = 0.0, stop = 1500.0, num = 4 }

    [optimize]                        # job = "optimize" only
    mode = "same-stops"               # or same-schedule
    trip_time_factors = [1.0, 1.2]    # x the cycle's duration (same-stops)

Every vehicle × cycle is one Dask task carrying all its grid variants (through
:func:`evplan.simulate_batch` for ``simulate``), so a task is worth scheduling. Each
finished task is recorded in ``OUT/.sweep/`` at once (atomically); a re-run of the same
study into the same folder skips recorded tasks (``fresh=True`` starts over), a worker
that dies costs only its tasks (Dask re-runs them), and a case that fails (a bad
parameter value, an infeasible plan) is a row with its reason, never an aborted study.
The result is one table, one row per case: inputs first, then the figures with units in
their names, ``success`` and ``failure``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import logging
import math
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evplan.errors import InputError
from evplan.io import OutputSet, atomic_write, parse_toml, read_text_file, to_json
from evplan.model.params import thermal_name
from evplan.validate import did_you_mean, is_number, number

JOBS = ("simulate", "range", "optimize", "forward")
_KEYS = {
    "study": {"name", "job", "vehicles", "cycles", "combine"},
    "grid": None,  # any parameter name
    "optimize": {"mode", "trip_time_factors"},
}
#: Most cases a study may hold (a grid beyond this is a typo, not a study).
MAX_CASES = 1_000_000
#: Figures reported per case and job.
_SIM_COLUMNS = (
    "final_soc",
    "soc_drop",
    "distance_m",
    "battery_energy_wh",
    "energy_wh_per_km",
    "max_battery_power_w",
    "min_battery_power_w",
    "max_battery_current_a",
    "min_battery_current_a",
    "trace_miss_steps",
    "depleted",
)
#: What a thermal vehicle's simulate cases add.
_THERMAL_COLUMNS = ("hvac_energy_wh",)
#: Grid variants per task for ``simulate`` (a fiftieth of that for the slower jobs).
VARIANTS_PER_TASK = 500
RESULT_FILES = ("results.csv", "results.parquet", "study.toml", "provenance.json", "study.pdf")


@dataclasses.dataclass(frozen=True)
class Study:
    """A parsed, validated study (see the module docstring)."""

    name: str
    job: str
    vehicles: tuple[str, ...]
    cycles: tuple[str, ...]
    grid: dict[str, tuple[float, ...]]
    combine: str = "product"
    mode: str = "same-stops"
    trip_time_factors: tuple[float, ...] = (1.0,)
    text: str = ""
    base_dir: str = "."

    def variants(self) -> dict[str, np.ndarray]:
        """The grid as equally long arrays, one entry per variant (product or zip)."""
        if not self.grid:
            return {}
        names = list(self.grid)
        if self.combine == "zip":
            return {n: np.asarray(self.grid[n], float) for n in names}
        combos = list(itertools.product(*(self.grid[n] for n in names)))
        return {n: np.array([c[i] for c in combos], float) for i, n in enumerate(names)}

    def tasks(self) -> list[dict]:
        """Tasks of one vehicle × cycle and up to :data:`VARIANTS_PER_TASK` grid
        variants (one ``simulate_batch`` call: enough work to be worth scheduling, small
        enough to balance two or more workers), each with a stable key."""
        out = []
        variants = self.variants()
        n = len(next(iter(variants.values()))) if variants else 1
        size = VARIANTS_PER_TASK if self.job == "simulate" else max(1, VARIANTS_PER_TASK // 50)
        for v, c in itertools.product(self.vehicles, self.cycles):
            for a in range(0, n, size):
                spec = {
                    "job": self.job,
                    "vehicle": v,
                    "cycle": c,
                    "base_dir": self.base_dir,
                    "variants": {k: x[a : a + size].tolist() for k, x in variants.items()},
                    "mode": self.mode,
                    "trip_time_factors": list(self.trip_time_factors),
                }
                digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()
                spec["key"] = digest[:16]
                out.append(spec)
        return out


def _where(path: str, section: str, key: str | None = None) -> str:
    return f"{path}: [{section}]" + (f" {key}" if key else "")


def read_study(path: str | Path) -> Study:
    """Read and validate a study file; errors name the file, the table and the key."""
    text = read_text_file(path)
    src = str(path)
    data = parse_toml(text, src)
    for table in data:
        if table not in _KEYS:
            raise InputError(f"unknown table [{table}]; known: {', '.join(_KEYS)}", source=src)
    head = data.get("study")
    if not isinstance(head, dict):
        raise InputError("missing [study] table", source=src)
    for key in head:
        if key not in _KEYS["study"]:
            raise InputError(
                f"unknown key; known: {', '.join(sorted(_KEYS['study']))}",
                source=_where(src, "study", key),
            )
    job = head.get("job", "simulate")
    if job not in JOBS:
        raise InputError(
            f"must be one of {', '.join(JOBS)}, got {job!r}", source=_where(src, "study", "job")
        )
    lists = {}
    for key in ("vehicles", "cycles"):
        value = head.get(key)
        if not (isinstance(value, list) and value and all(isinstance(x, str) for x in value)):
            raise InputError(
                "give a non-empty list of names or paths", source=_where(src, "study", key)
            )
        lists[key] = tuple(value)
    combine = head.get("combine", "product")
    if combine not in ("product", "zip"):
        raise InputError(
            f"must be 'product' or 'zip', got {combine!r}", source=_where(src, "study", "combine")
        )
    grid = {}
    for name, spec in (data.get("grid") or {}).items():
        where = _where(src, "grid", name)
        if isinstance(spec, dict):
            if set(spec) != {"start", "stop", "num"}:
                raise InputError("a range needs start, stop and num", source=where)
            start = number(spec["start"], "start", source=where)
            stop = number(spec["stop"], "stop", source=where)
            num = number(spec["num"], "num", lo=1, hi=MAX_CASES, integer=True, source=where)
            values = np.linspace(start, stop, int(num))
        elif isinstance(spec, list) and spec:
            if len(spec) > MAX_CASES:
                raise InputError(f"at most {MAX_CASES} values", source=where)
            values = [number(x, f"value {i + 1}", source=where) for i, x in enumerate(spec)]
        else:
            raise InputError("give a list of values or {start, stop, num}", source=where)
        grid[name] = tuple(float(x) for x in values)
    cases = math.prod(len(v) for v in grid.values()) if combine == "product" else 1
    if cases > MAX_CASES:
        raise InputError(
            f"the grid has {cases:.3g} cases, more than {MAX_CASES}; use combine = 'zip' or "
            "fewer values",
            source=_where(src, "grid"),
        )
    if combine == "zip" and len({len(v) for v in grid.values()}) > 1:
        raise InputError(
            "with combine = 'zip' every grid list needs the same length", source=_where(src, "grid")
        )
    opt = data.get("optimize") or {}
    for key in opt:
        if key not in _KEYS["optimize"]:
            raise InputError(
                "unknown key; known: mode, trip_time_factors", source=_where(src, "optimize", key)
            )
    mode = opt.get("mode", "same-stops")
    if mode not in ("same-schedule", "same-stops"):
        raise InputError(
            f"must be 'same-schedule' or 'same-stops', got {mode!r}",
            source=_where(src, "optimize", "mode"),
        )
    if mode == "same-schedule" and "trip_time_factors" in opt:
        raise InputError(
            "same-schedule keeps each cycle's timing: trip_time_factors apply to same-stops",
            source=_where(src, "optimize", "trip_time_factors"),
        )
    factors = opt.get("trip_time_factors", [1.0])
    if not (
        isinstance(factors, list) and factors and all(is_number(f) and 0 < f < 10 for f in factors)
    ):
        raise InputError(
            "give a list of factors in (0, 10)", source=_where(src, "optimize", "trip_time_factors")
        )
    study = Study(
        name=str(head.get("name", Path(src).stem)),
        job=job,
        vehicles=lists["vehicles"],
        cycles=lists["cycles"],
        grid=grid,
        combine=combine,
        mode=mode,
        trip_time_factors=tuple(float(f) for f in factors),
        text=text,
        base_dir=str(Path(src).resolve().parent),
    )
    _check_names(study, src)
    return study


def _check_names(study: Study, src: str) -> None:
    """Every vehicle, cycle and grid name exists (checked before anything runs)."""
    from evplan.cycles import load_cycle
    from evplan.model import load_vehicle

    base = Path(study.base_dir)
    for i, v in enumerate(study.vehicles):
        veh = _in_study(load_vehicle, _resolve(v, base, ".toml"), src, f"vehicles[{i}]")
        for name in study.grid:
            if name not in veh.variable_parameters():
                if thermal_name(name) and not veh.thermal:
                    raise InputError(
                        f"{veh.name} has no thermal model, so {name} changes nothing: use a "
                        "thermal vehicle (e.g. fastsim_chevrolet_bolt_ev_2020_thermal) or add "
                        "[cabin], [hvac] and [battery_thermal] to its file",
                        source=_where(src, "grid", name),
                    )
                hint = did_you_mean(name, veh.variable_parameters())
                raise InputError(
                    f"{veh.name} cannot vary this.{hint} Variable: see "
                    f"Vehicle.variable_parameters() or evplan vehicles show {veh.name}",
                    source=_where(src, "grid", name),
                )
    for i, c in enumerate(study.cycles):
        _in_study(load_cycle, _resolve(c, base, ".csv"), src, f"cycles[{i}]")


def _in_study(load, name: str, src: str, key: str):
    """``load(name)``, with an error about the name blamed on the study file's key (an
    error inside the named file keeps that file's own location)."""
    try:
        return load(name)
    except InputError as exc:
        if exc.source in ("vehicle", "cycle", None):  # the name itself: the study's mistake
            raise InputError(exc.detail, source=_where(src, "study", key)) from None
        raise InputError(f"{exc} (named in the study)", source=_where(src, "study", key)) from None


def _resolve(name: str, base: Path, suffix: str) -> str:
    """A path in a study is relative to the study file; names stay names."""
    from evplan.io import is_path

    return str(base / name) if is_path(name, suffix) and not Path(name).is_absolute() else name


# ----------------------------------------------------------------------- tasks
def run_task(spec: dict) -> list[dict]:
    """Run one vehicle × cycle task; every case becomes a row (failures included)."""
    from evplan.cycles import load_cycle
    from evplan.errors import EvplanError
    from evplan.model import load_vehicle, simulate_batch
    from evplan.model.range import estimate_range

    base = Path(spec["base_dir"])
    rows: list[dict] = []
    variants = {k: np.asarray(v, float) for k, v in spec["variants"].items()}
    n = len(next(iter(variants.values()))) if variants else 1
    head = {"vehicle": spec["vehicle"], "cycle": spec["cycle"]}

    def case(i: int) -> dict:
        return {**head, **{k: float(a[i]) for k, a in variants.items()}}

    try:
        vehicle = load_vehicle(_resolve(spec["vehicle"], base, ".toml"))
        cycle = load_cycle(_resolve(spec["cycle"], base, ".csv"))
    except EvplanError as exc:
        return [{**case(i), "success": False, "failure": str(exc)} for i in range(n)]
    if spec["job"] == "simulate":
        if not variants:
            from evplan.model import simulate

            try:
                s = simulate(vehicle, cycle).summary
            except EvplanError as exc:
                return [{**head, "success": False, "failure": str(exc)}]
            cols = _SIM_COLUMNS + (_THERMAL_COLUMNS if vehicle.thermal else ())
            return [{**head, **{k: s[k] for k in cols}, "success": True, "failure": ""}]
        bad: dict[int, str] = {}
        try:  # the common case: every value valid (the batch validates each variant)
            table = simulate_batch(vehicle, cycle, variants)
            good = list(range(n))
        except EvplanError:  # find the bad values: each fails its own case, not the task
            for i in range(n):
                try:
                    vehicle.replace(**{k: float(a[i]) for k, a in variants.items()})
                except EvplanError as exc:
                    bad[i] = str(exc)
            good = [i for i in range(n) if i not in bad]
            table = None
            if good:
                table = simulate_batch(vehicle, cycle, {k: a[good] for k, a in variants.items()})
        for i in range(n):
            if i in bad:
                rows.append({**case(i), "success": False, "failure": bad[i]})
                continue
            r = table.iloc[good.index(i)]
            cols = _SIM_COLUMNS + (_THERMAL_COLUMNS if vehicle.thermal else ())
            rows.append(
                {
                    **case(i),
                    **{k: r[k] for k in cols},
                    "success": bool(r["feasible"]),
                    "failure": r["failure"],
                }
            )
        return rows
    for i in range(n):
        change = {k: float(a[i]) for k, a in variants.items()}
        try:
            veh = vehicle.replace(**change) if change else vehicle
            if spec["job"] == "range":
                res = estimate_range(veh, cycle)
                rows.append(
                    {
                        **case(i),
                        "range_km": res.range_km,
                        "cycles_completed": res.cycles_completed,
                        "energy_wh_per_km": res.summary()["energy_wh_per_km"],
                        "success": True,
                        "failure": "",
                    }
                )
            elif spec["job"] == "forward":
                from evplan.driving import simulate_forward

                fr = simulate_forward(veh, cycle)
                s = fr.summary()
                rows.append(
                    {
                        **case(i),
                        "soc_drop": s["soc_drop_forward"],
                        "soc_drop_backward": s["soc_drop_backward"],
                        "energy_wh_per_km": fr.result.summary["energy_wh_per_km"],
                        "max_speed_error_mps": s["max_speed_error_mps"],
                        "falls_behind_segments": s["falls_behind_segments"],
                        **{k: fr.metrics[k] for k in ("IWR_percent", "RMSSE_mps")},
                        "success": True,
                        "failure": "",
                    }
                )
            else:
                rows += _optimize_rows(veh, cycle, spec, case(i))
        except EvplanError as exc:
            rows.append({**case(i), "success": False, "failure": str(exc)})
    return rows


def _optimize_rows(vehicle, cycle, spec, case: dict) -> list[dict]:
    from evplan.ocp import optimize

    factors = spec["trip_time_factors"] if spec["mode"] == "same-stops" else [1.0]
    out = []
    for f in factors:
        limit = f * cycle.duration_s if spec["mode"] == "same-stops" else None
        r = optimize(vehicle, cycle=cycle, mode=spec["mode"], trip_time_s=limit)
        s = r.summary()
        out.append(
            {
                **case,
                "trip_time_factor": f,
                "trip_time_limit_s": limit,
                "soc_drop": s["soc_drop"],
                "baseline_soc_drop": s["baseline_soc_drop"],
                "saving_percent": s["saving_percent"],
                "iterations": r.iterations,
                "success": r.success,
                "failure": r.failure or ("" if r.success else r.message),
            }
        )
    return out


# ------------------------------------------------------------------------ runner
def sweep(
    study: Study | str | Path,
    out_dir: str | Path | None = None,
    *,
    client: Any = None,
    fresh: bool = False,
    progress: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """Run ``study`` on Dask and return its table (one row per case).

    Parameters
    ----------
    study : Study, or the path of a study file
    out_dir : path, optional
        Folder for the records (``.sweep/``), the table (CSV and Parquet), the study file
        and the provenance; a re-run into the same folder skips recorded tasks.
    client : dask.distributed.Client, optional
        Default: a local cluster, one worker process per core, closed at the end.
    fresh : bool
        Forget earlier records in ``out_dir`` and run every task.
    progress : callable, optional
        Called with "done/total, elapsed, remaining" lines.
    """
    if not isinstance(study, Study):
        if not isinstance(study, str | Path):
            raise InputError(
                f"must be a Study or the path of a study file, got {type(study).__name__}",
                source="study",
            )
        study = read_study(study)
    say = progress or (lambda _msg: None)
    out = OutputSet(out_dir, RESULT_FILES) if out_dir is not None else None  # checked now
    records = Path(out_dir) / ".sweep" if out_dir is not None else None
    if records is not None:
        records.mkdir(parents=True, exist_ok=True)
        if fresh:
            for f in records.glob("*.json"):
                f.unlink()
    tasks = study.tasks()
    done: dict[str, list[dict]] = {}
    for t in tasks:
        rec = records / f"{t['key']}.json" if records is not None else None
        if rec is not None and rec.is_file():
            done[t["key"]] = json.loads(rec.read_text(encoding="utf-8"))
    todo = [t for t in tasks if t["key"] not in done]
    say(f"{len(tasks)} tasks ({len(done)} already done), job {study.job}")
    own = client is None and todo
    cluster = None
    if todo:  # Dask only when there is work (a resume that is done answers from records)
        from dask.distributed import Client, LocalCluster, as_completed
    if own:
        cluster, client = _local_cluster(LocalCluster, Client)
    t0 = time.perf_counter()
    try:
        if todo:
            futures = {client.submit(run_task, t, pure=False, retries=2): t for t in todo}
            for i, fut in enumerate(as_completed(futures), start=1):
                t = futures[fut]
                rows = fut.result()
                done[t["key"]] = rows
                if records is not None:  # recorded as it completes
                    atomic_write(records / f"{t['key']}.json", to_json(rows))
                el = time.perf_counter() - t0
                say(
                    f"[{i}/{len(todo)}] {t['vehicle']} × {t['cycle']}: {el:.0f} s elapsed, "
                    f"~{el / i * (len(todo) - i):.0f} s left"
                )
    except KeyboardInterrupt:  # Ctrl-C: the workers ignore it; stop them without a word
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        raise
    finally:
        if own:
            client.close()
            cluster.close()
    table = pd.DataFrame([r for t in tasks for r in done[t["key"]]])
    if out is not None:
        address = "local cluster" if own or client is None else str(client.scheduler.address)
        from evplan.reports.sweep import write_sweep_report

        files = result_files(study, table, address)
        same = all(out.holds(n, d) for n, d in files.items() if n != "provenance.json")
        if not todo and same and out.owns("provenance.json") and out.owns("study.pdf"):
            say(f"nothing to do: every task is recorded and {out.dir} holds its results")
            return table
        with out:
            for name, data in files.items():
                out.write(name, data)
            if table["success"].astype(bool).any():
                prov = json.loads(files["provenance.json"])
                write_sweep_report(table, study, out.path("study.pdf"), provenance=prov)
        say(out.describe())
    return table


def _local_cluster(local_cluster, client_type):
    """A local cluster, one worker process per core, whose processes ignore Ctrl-C: only
    this process stops (and then stops them), so an interrupt is one line, not a
    traceback per worker."""
    import os

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited by the workers
    # the workers log only errors (cancelled tasks at an interrupt are not news)
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "error")
    try:
        cluster = local_cluster(
            n_workers=os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            # any free port: the default 8787 is taken by another sweep running on the
            # machine, and dask then warns on the console (the dashboard is not shown)
            dashboard_address=":0",
        )
        return cluster, client_type(cluster)
    finally:
        signal.signal(signal.SIGINT, previous)


def result_files(study: Study, table: pd.DataFrame, scheduler: str) -> dict[str, str | bytes]:
    """The study's outputs: the table as CSV and Parquet, the study file, the provenance."""
    import io

    from evplan import __version__

    buf = io.BytesIO()
    table.to_parquet(buf, index=False)
    prov = {
        "evplan": __version__,
        "study": study.name,
        "job": study.job,
        "date": pd.Timestamp.now(tz="UTC").isoformat(timespec="seconds"),
        "scheduler": scheduler,
        "python": sys.version.split()[0],
        "cases": len(table),
        "failed": int((~table["success"].astype(bool)).sum()),
    }
    return {
        "results.csv": table.to_csv(index=False),
        "results.parquet": buf.getvalue(),
        "study.toml": study.text,
        "provenance.json": to_json(prov),
    }
