"""``evplan sweep``: a study file (vehicles x cycles x a parameter grid) on Dask."""

from __future__ import annotations

import re

from evplan.cli.common import say, warn
from evplan.errors import EXIT_FAILED, EvplanError, InputError

#: The commands this module adds, with their one-line help (``evplan --help`` lists them
#: without importing what the commands need).
HELP = {
    "sweep": "run a study file (vehicles x cycles x parameter grid) on Dask",
}


def add_parsers(sub) -> None:
    swp = sub.add_parser(
        "sweep",
        help=HELP["sweep"],
        description="Run a study (TOML; see evplan.studies.sweep) on a local Dask cluster "
        "(one worker process per core) or an existing one (--scheduler). Writes "
        "results.csv/.parquet, the study file and provenance; a re-run into the same folder "
        "skips what is done.",
    )
    swp.add_argument("study", help="the study TOML file")
    swp.add_argument("--out", required=True, help="output folder")
    swp.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://HOST:8786)")
    swp.add_argument("--fresh", action="store_true", help="forget earlier results, run all")
    swp.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    swp.set_defaults(func=run_sweep)


def run_sweep(args) -> int:
    from evplan.studies.sweep import read_study, sweep

    study = read_study(args.study)
    client = None
    if args.scheduler:
        from dask.distributed import Client

        if not re.fullmatch(r"(tcp|tls)://[^\s:/]+:[0-9]{1,5}", args.scheduler):
            raise InputError(f"not a scheduler address: {args.scheduler!r}; give tcp://HOST:PORT")
        try:
            client = Client(args.scheduler, timeout="10s")
        except (OSError, ValueError, TimeoutError) as exc:
            raise EvplanError(f"cannot reach the Dask scheduler: {exc}") from None
        say(args)(f"Dask dashboard: {client.dashboard_link}")
    try:
        table = sweep(study, args.out, client=client, fresh=args.fresh, progress=say(args))
    finally:
        if client is not None:
            client.close()
    ok = int(table["success"].astype(bool).sum())
    print(f"  {study.name}: {len(table)} cases, {ok} succeeded, {len(table) - ok} failed")
    if ok < len(table):
        warn([f"{len(table) - ok} cases failed; their reasons are in the failure column"])
    return 0 if ok else EXIT_FAILED  # a study of which nothing could be computed failed
