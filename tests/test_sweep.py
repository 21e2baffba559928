"""Studies on Dask: a local run equals the direct computation, re-runs resume, bad cases
become rows, and a real scheduler with two workers survives losing one mid-study."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import evplan
from evplan.errors import InputError
from evplan.studies.sweep import read_study, sweep

STUDY = """
[study]
name = "fleet"
job = "simulate"
vehicles = ["nissan_leaf_30kwh", "urazel_keskin_calibrated"]
cycles = ["udds", "hwfet", "nedc", "us06"]

[grid]
"body.mass_kg" = [1400.0, 1700.0]
"auxiliaries.power_w" = { start = 0.0, stop = 1200.0, num = 3 }
"""


def _write(folder: Path, text: str = STUDY) -> Path:
    p = folder / "study.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_the_study_file_is_validated_with_located_errors(tmp_path):
    bad = STUDY.replace('"body.mass_kg"', '"body.mass"')
    with pytest.raises(InputError, match=r"study.toml: \[grid\] body.mass"):
        read_study(_write(tmp_path, bad))
    with pytest.raises(InputError, match=r"\[study\] job"):
        read_study(_write(tmp_path, STUDY.replace('job = "simulate"', 'job = "fly"')))
    with pytest.raises(InputError, match="unknown vehicle"):
        read_study(_write(tmp_path, STUDY.replace("urazel_keskin_calibrated", "nope")))


@pytest.mark.slow
def test_local_run_equals_direct_batches_resumes_and_records_bad_cases(tmp_path):
    study_file = _write(tmp_path, STUDY.replace("1700.0]", "1700.0, 1.0e9]"))  # a bad mass
    out = tmp_path / "out"
    table = sweep(study_file, out)
    assert len(table) == 2 * 4 * 3 * 3
    bad = table[table["body.mass_kg"] == 1e9]
    assert len(bad) == 24 and not bad["success"].any()
    assert bad["failure"].str.contains("outside its physical range").all()
    good = table[table["success"]]
    # the same figures as a direct batch
    veh, cyc = evplan.load_vehicle("nissan_leaf_30kwh"), evplan.load_cycle("us06")
    sel = good[(good.vehicle == "nissan_leaf_30kwh") & (good.cycle == "us06")]
    direct = evplan.simulate_batch(
        veh,
        cyc,
        {"body.mass_kg": sel["body.mass_kg"], "auxiliaries.power_w": sel["auxiliaries.power_w"]},
    )
    np.testing.assert_allclose(sel["soc_drop"], direct["soc_drop"], rtol=1e-12)
    for name in ("results.csv", "results.parquet", "study.toml", "provenance.json"):
        assert (out / name).is_file()
    assert pd.read_parquet(out / "results.parquet").shape == table.shape
    # a re-run resumes: nothing is computed again, the same table comes back
    stamps = {p: p.stat().st_mtime_ns for p in (out / ".sweep").glob("*.json")}
    lines = []
    again = sweep(study_file, out, progress=lines.append)
    assert lines[0].startswith("8 tasks (8 already done)")
    assert {p: p.stat().st_mtime_ns for p in (out / ".sweep").glob("*.json")} == stamps
    pd.testing.assert_frame_equal(again, table)
    # and a file evplan did not write is never overwritten
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "results.csv").write_text("mine", encoding="utf-8")
    with pytest.raises(InputError, match="not written by evplan"):
        sweep(study_file, tmp_path / "other")
    assert (tmp_path / "other" / "results.csv").read_text(encoding="utf-8") == "mine"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_real_cluster_survives_a_worker_killed_mid_study(tmp_path):
    from dask.distributed import Client

    dask_cli = shutil.which("dask", path=os.path.dirname(sys.executable))
    assert dask_cli, "the dask command comes with dask[distributed]"
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [
        subprocess.Popen(
            [
                dask_cli,
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--dashboard-address",
                ":0",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        time.sleep(2)
        workers = [
            subprocess.Popen(
                [
                    dask_cli,
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--nworkers",
                    "1",
                    "--no-dashboard",
                ],
                env=env,
                start_new_session=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            for _ in range(2)
        ]
        procs += workers
        client = Client(address, timeout="30s")
        client.wait_for_workers(2, timeout=60)
        killed = []

        def progress(line: str) -> None:  # kill one worker after the first finished task
            if line.startswith("[1/") and not killed:
                os.killpg(workers[0].pid, signal.SIGKILL)
                killed.append(line)

        text = STUDY.replace('job = "simulate"', 'job = "range"').replace(
            '"auxiliaries.power_w" = { start = 0.0, stop = 1200.0, num = 3 }', ""
        )
        study = _write(tmp_path, text)
        remote = sweep(study, tmp_path / "remote", client=client, progress=progress)
        client.close()
        assert killed, "a worker was killed mid-study"
        local = sweep(study, tmp_path / "local")
        assert len(remote) == len(local) == 2 * 4 * 2
        assert remote["success"].sum() >= 14  # the weak pack cannot do US06: a failure row
        pd.testing.assert_frame_equal(remote, local)
        prov = json.loads((tmp_path / "remote" / "provenance.json").read_text(encoding="utf-8"))
        assert prov["scheduler"] == address
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL) if p is not procs[0] else p.kill()
            p.wait(timeout=10)


@pytest.mark.slow
def test_optimize_and_forward_jobs(tmp_path):
    """The other jobs: a same-stops plan per trip-time factor, a closed-loop drive."""
    opt = STUDY.replace('job = "simulate"', 'job = "optimize"')
    opt = (
        opt[: opt.index("[grid]")]
        .replace('cycles = ["udds", "hwfet", "nedc", "us06"]', 'cycles = ["hwfet"]')
        .replace(
            'vehicles = ["nissan_leaf_30kwh", "urazel_keskin_calibrated"]',
            'vehicles = ["nissan_leaf_30kwh"]',
        )
    )
    opt += '[optimize]\nmode = "same-stops"\ntrip_time_factors = [1.0, 1.3]\n'
    t = sweep(_write(tmp_path, opt), tmp_path / "o")
    assert list(t["trip_time_factor"]) == [1.0, 1.3] and t["success"].all()
    assert t["soc_drop"].iloc[1] < t["soc_drop"].iloc[0] < t["baseline_soc_drop"].iloc[0]
    fwd = opt.replace('job = "optimize"', 'job = "forward"').split("[optimize]")[0]
    f = sweep(_write(tmp_path, fwd), tmp_path / "f")
    assert f["success"].all()
    assert f["soc_drop"].iloc[0] == pytest.approx(f["soc_drop_backward"].iloc[0], rel=0.01)


@pytest.mark.parametrize(
    ("lists", "match"),
    [
        (
            'vehicles = ["nissan_leafx"]\ncycles = ["udds"]',
            r"study.toml: \[study\] vehicles\[0\]: unknown vehicle 'nissan_leafx'",
        ),
        (
            'vehicles = ["nissan_leaf_30kwh"]\ncycles = ["udds", "uddz"]',
            r"study.toml: \[study\] cycles\[1\]: unknown cycle 'uddz'",
        ),
        (
            'vehicles = ["nissan_leaf_30kwh"]\ncycles = ["gone.csv"]',
            r"study.toml: \[study\] cycles\[0\]: .*gone.csv: no such file",
        ),
    ],
)
def test_a_study_names_its_file_and_key_for_a_bad_name(tmp_path, lists, match):
    """Was: 'vehicle: unknown vehicle ...', without the study file."""
    p = tmp_path / "study.toml"
    p.write_text(f"[study]\n{lists}\n", encoding="utf-8")
    with pytest.raises(InputError, match=match):
        read_study(p)


@pytest.mark.parametrize("study", [{"study": {}}, 5, None])
def test_sweep_refuses_what_is_not_a_study(study, tmp_path):
    with pytest.raises(InputError, match="study file") as exc:
        sweep(study, tmp_path / "out")
    assert exc.value.source == "study"


def test_a_finished_study_answers_from_its_records_without_dask(tmp_path, monkeypatch):
    """Was: a re-run into a finished folder started a local cluster (7 s)."""
    study = tmp_path / "s.toml"
    study.write_text('[study]\nvehicles = ["nissan_leaf_30kwh"]\ncycles = ["udds"]\n')
    first = sweep(study, tmp_path / "out", client=None)
    import dask.distributed

    def refuse(*a, **k):
        raise AssertionError("a cluster was started for nothing")

    monkeypatch.setattr(dask.distributed, "LocalCluster", refuse)
    monkeypatch.setattr(dask.distributed, "Client", refuse)
    again = sweep(study, tmp_path / "out")
    assert again.equals(first)


@pytest.mark.slow
def test_ctrl_c_in_a_sweep_is_one_line(tmp_path):
    """Was: four Dask tracebacks before exit 130."""
    study = tmp_path / "long.toml"
    study.write_text(
        '[study]\njob = "optimize"\nvehicles = ["nissan_leaf_30kwh"]\n'
        'cycles = ["udds", "nedc", "hwfet", "us06"]\n[grid]\n'
        '"body.mass_kg" = { start = 1400.0, stop = 2500.0, num = 12 }\n'
        '[optimize]\nmode = "same-stops"\ntrip_time_factors = [1.0, 1.1]\n'
    )  # 96 plans: a minute or more of work, so the interrupt lands while it runs
    cmd = [sys.executable, "-m", "evplan", "sweep", str(study), "--out", str(tmp_path / "o")]
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    seen = []
    for line in p.stderr:  # until the first task is done: the cluster is up and solving
        seen.append(line)
        if line.strip().startswith("[1/"):
            break
    assert seen and seen[-1].strip().startswith("[1/"), "".join(seen)
    os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
    _, err = p.communicate(timeout=120)
    err = "".join(seen) + err
    assert p.returncode == 130
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("evplan: interrupted")
    assert not any(ln.startswith("20") for ln in err.splitlines())  # no worker log lines


def test_a_local_cluster_starts_quietly_while_another_holds_the_dashboard_port():
    """Two sweeps on one machine: the first one's dask dashboard holds port 8787, and the
    second's cluster used to warn about it on the console (a test's sweep failed on the
    warning while another sweep ran). The local cluster takes any free port."""
    import warnings

    from dask.distributed import Client, LocalCluster

    from evplan.studies.sweep import _local_cluster

    with contextlib.ExitStack() as stack:
        holder = stack.enter_context(socket.socket())
        with contextlib.suppress(OSError):  # already held by someone else: as good
            holder.bind(("0.0.0.0", 8787))
            holder.listen(1)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            cluster, client = _local_cluster(LocalCluster, Client)
        stack.callback(cluster.close)
        stack.callback(client.close)
        assert client.submit(sum, [1, 2]).result() == 3
