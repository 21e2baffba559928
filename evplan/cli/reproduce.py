"""``evplan reproduce``: the Urazel & Keskin study (three cycles, CSV/JSON, a PDF)."""

from __future__ import annotations

from evplan.cli.common import progress

#: The commands this module adds, with their one-line help (``evplan --help`` lists them
#: without importing what the commands need).
HELP = {
    "reproduce": "reproduce Urazel & Keskin: three cycles, CSV/JSON and a PDF report",
}


def add_parsers(sub) -> None:
    from evplan.studies import urazel_keskin as paper

    rep = sub.add_parser(
        "reproduce",
        help=HELP["reproduce"],
        description="Simulate the paper vehicle on NEDC, UDDS and the NREL Class 3 cycle "
        "(the packaged surrogate unless --nrel-class3 gives the real DriveCAT CSV) and write "
        "paper_reproduction.pdf, comparison.csv and <cycle>/timeseries.csv + summary.json.",
    )
    rep.add_argument("--out", required=True, help="output folder")
    rep.add_argument(
        "--nrel-class3", metavar="PATH", help="the real NREL DriveCAT 'Class 3' cycle as CSV"
    )
    rep.add_argument(
        "--vehicle",
        default=paper.PAPER_VEHICLE,
        help="paper vehicle, name or TOML path (default: %(default)s)",
    )
    rep.set_defaults(func=run_reproduce)


def run_reproduce(args) -> int:
    from evplan.studies.urazel_keskin import reproduce

    rep = reproduce(
        args.out,
        vehicle=args.vehicle,
        nrel_class3=args.nrel_class3,
        progress=progress,
    )
    print(f"paper vs evplan ({rep.vehicle.name}):")
    for r in rep.comparison.itertuples():
        note = "  (surrogate trace)" if r.cycle.endswith("surrogate") else ""
        print(
            f"  {r.cycle:<22} {r.figure:<24} paper {r.paper:>10.4g}  evplan {r.evplan:>10.4g}"
            f"  {r.deviation_percent:+6.1f} %{note}"
        )
    print("deviation per figure under each calibration [%]:")
    f = rep.fits
    fits = list(dict.fromkeys(zip(f["objective"], f["ocv"], strict=True)))
    names = {"least squares": "LSQ", "minimax": "minimax"}
    heads = [f"{names[o]}, {v.split()[0]} Voc" for o, v in fits]
    print("  " + " " * 44 + "".join(f"{h:>24}" for h in heads))
    for (cyc, fig), g in f.groupby(["cycle", "figure"], sort=False):
        print(f"  {cyc:<6}{fig:<38}" + "".join(f"{x:>+24.1f}" for x in g.deviation_percent))
    print(
        f"wrote into {args.out}/: " + ", ".join(str(p.relative_to(args.out)) for p in rep.written)
    )
    return 0
