"""``evplan calibrate``: vehicle parameters estimated from reported figures."""

from __future__ import annotations

import shlex

from evplan.cli.common import commit_file, file_output, number_type, progress
from evplan.errors import InputError

#: The commands this module adds, with their one-line help (``evplan --help`` lists them
#: without importing what the commands need).
HELP = {
    "calibrate": "estimate vehicle parameters from reported figures",
}


def add_parsers(sub) -> None:
    from evplan.studies import urazel_keskin as paper

    cal = sub.add_parser(
        "calibrate",
        help=HELP["calibrate"],
        description="Estimate vehicle parameters from target figures (peak powers, currents, "
        "SOC drop per cycle) by a CasADi/IPOPT fit over the simulation model, with a "
        "reference vehicle as prior and plausible bounds. Prints the fit per target and the "
        "identifiability of each parameter.",
    )
    cal.add_argument(
        "--reference",
        default="nissan_leaf_30kwh",
        help="prior vehicle, name or TOML path (default: %(default)s)",
    )
    cal.add_argument(
        "--targets",
        default=paper.PAPER_TARGETS,
        help="target figures: packaged name or TOML path (default: %(default)s)",
    )
    cal.add_argument("--cycles", help="comma-separated target cycles to use (default: all)")
    cal.add_argument(
        "--cycle",
        action="append",
        metavar="KEY=NAME_OR_PATH",
        help="trace to use for a target cycle key (repeatable)",
    )
    cal.add_argument("--parameters", help="comma-separated dotted parameter names to estimate")
    cal.add_argument(
        "--objective",
        choices=["least-squares", "minimax"],
        default="least-squares",
        help="least squares with the prior, or the largest relative miss (default: %(default)s)",
    )
    cal.add_argument(
        "--constant-ocv",
        action="store_true",
        help="hold the open-circuit voltage constant (its mean over SOC), as the paper does",
    )
    cal.add_argument(
        "--dt-s",
        type=number_type(lo=0.01, hi=10.0),
        default=paper.PAPER_TIME_STEP_S,
        help="time step the cycles are resampled to [s] (default: the paper study's, %(default)s)",
    )
    cal.add_argument("--name", help="name of the calibrated vehicle (default: file stem)")
    cal.add_argument(
        "--description",
        default="calibrated vehicle",
        help="description in the file's [meta] (default: %(default)s)",
    )
    cal.add_argument("--out", help="write the calibrated vehicle TOML here")
    cal.set_defaults(func=run_calibrate)


def run_calibrate(args) -> int:
    import evplan.calibration as cal
    from evplan.cycles import load_cycle
    from evplan.model import load_vehicle
    from evplan.studies import urazel_keskin as paper

    reference = load_vehicle(args.reference)
    if args.constant_ocv:
        reference = cal.constant_ocv(reference)
    targets, _ = cal.load_targets(args.targets)
    target = file_output(args.out, ".toml")
    known = sorted({t.cycle for t in targets})
    keys = _names(args.cycles, "--cycles") if args.cycles is not None else known
    for k in keys:
        if k not in known:
            raise InputError(
                f"--cycles: no target figure is on {k!r}; the targets' cycles: " + ", ".join(known)
            )
    sources = dict(paper.CYCLE_ALIASES)
    for item in args.cycle or []:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise InputError(f"--cycle takes KEY=NAME_OR_PATH, got {item!r}")
        if key not in keys:
            raise InputError(
                f"--cycle: {key!r} is not a cycle being calibrated ({', '.join(keys)})"
            )
        sources[key] = value
    cycles = {k: load_cycle(sources.get(k, k)).resample(args.dt_s) for k in keys}
    targets = [t for t in targets if t.cycle in cycles]
    params = (
        _names(args.parameters, "--parameters")
        if args.parameters is not None
        else cal.DEFAULT_PARAMETERS
    )
    progress(
        f"calibrating {len(params)} parameters of {reference.name} to {len(targets)} "
        f"figures on {', '.join(keys)} (time step {args.dt_s:g} s)"
    )
    result = cal.calibrate(
        reference,
        targets,
        cycles,
        parameters=params,
        objective=args.objective,
        progress=progress,
    )
    print(result.report())
    if target is not None:
        command = "evplan " + shlex.join(args.argv)
        text = cal.calibrated_vehicle_toml(
            result,
            reference,
            name=args.name or target[1].stem,
            description=args.description,
            command=command,
            targets_source=args.targets,
            time_step_s=args.dt_s,
        )
        commit_file(target, text)
    return 0 if result.success else 1


def _names(text: str, flag: str) -> tuple[str, ...]:
    """A comma-separated list of names: none empty, none repeated."""
    names = tuple(x.strip() for x in text.split(","))
    if not all(names):
        raise InputError(f"{flag} takes comma-separated names, got {text!r}")
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup:
        raise InputError(f"{flag} names {dup!r} twice")
    return names
