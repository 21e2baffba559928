"""What every command shares: the output set, progress and warnings, the option groups,
checked numbers, and the command skeleton (:func:`deliver`).

No physics and no formatting of results here: results give their own ``report()`` text.
"""

from __future__ import annotations

import argparse
import inspect
import math
import sys
from collections.abc import Callable
from pathlib import Path

from evplan.errors import EXIT_FAILED, OutputError
from evplan.validate import MAX_TRIP_TIME_S


# ------------------------------------------------------------ output and console
def warn(lines) -> None:
    """One ``evplan: warning: …`` line on stderr per item."""
    for line in lines:
        print(f"evplan: warning: {line}", file=sys.stderr)


def progress(msg: str) -> None:
    """A progress line on stderr."""
    print(f"  {msg}", file=sys.stderr, flush=True)


def say(args) -> Callable[[str], None]:
    """The progress reporter of a command: stderr lines, or silence with ``--quiet``."""
    return (lambda _msg: None) if getattr(args, "quiet", False) else progress


def outputs(args, names):
    """The run's :class:`~evplan.io.OutputSet`, checked now (before computing), or None."""
    from evplan.io import OutputSet

    if getattr(args, "out", None) is None:
        return None
    return OutputSet(args.out, names)


def commit(out, files: dict[str, str], pdf=None) -> None:
    """Write ``files`` (and the report ``pdf = (name, writer(path))``) as the output set
    ``out``, and say exactly what was written."""
    if out is None:
        return
    with out:
        for name, text in files.items():
            out.write(name, text)
        if pdf is not None:
            pdf[1](out.path(pdf[0]))
    print(f"  {out.describe()}")


def file_output(out: str | None, suffix: str):
    """``(OutputSet, path)`` of a one-file output (``--out FILE``), checked now, or None."""
    from evplan.io import OutputSet

    if out is None:
        return None
    path = Path(out)
    if not out.strip() or path.is_dir() or out.endswith(("/", "\\")):
        raise OutputError(f"give the path of the {suffix} file to write", source="out_dir")
    return OutputSet(path.parent, [path.name], results=False), path


def commit_file(target, text: str) -> None:
    """Write the one file of ``target`` (from :func:`file_output`) and say so."""
    out_set, path = target
    with out_set:
        out_set.write(path.name, text)
    print(f"wrote {path}")


def plan_outputs(args, result_type, report: str | None = None):
    """The output set of a planning command (its result type's files and its report),
    checked before anything is computed; None without ``--out``."""
    return outputs(args, [*result_type.FILES, *([report] if report else [])])


def deliver(out, result, report: tuple[str, Callable] | None = None) -> int:
    """The end of every planning command: print the result's report, write its files (and
    the PDF, on success) as one set; exit code 1 with the reason when it failed."""
    print(result.report())
    commit(out, result.files(), pdf=report if result.success else None)
    if not result.success:
        print(f"evplan: error: {failure_reason(result)}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def failure_reason(result) -> str:
    """Why a result is not a success, in one line."""
    s = result.summary()
    why = s.get("message") or s.get("failure") or s.get("status") or "the run failed"
    return " ".join(str(why).split())


# ---------------------------------------------------------------- numbers
def number_type(
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    integer: bool = False,
    zero_means: str = "",
):
    """An argparse ``type``: a finite number within bounds (argparse names the option in
    its one-line error). ``zero_means``: 0 is allowed and means this (e.g. "no bound")."""

    def parse(text: str) -> float | int:  # argparse calls it with the option's text
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        if not math.isfinite(x):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        if zero_means and x == 0:
            return 0
        if integer and x != int(x):
            raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}")
        below = lo is not None and (x <= lo if lo_open else x < lo)
        above = hi is not None and x > hi
        if below or above:
            if lo is not None and hi is not None:
                rng = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
            elif lo is not None:
                rng = f"{'>' if lo_open else '≥'} {lo:g}"
            else:
                rng = f"≤ {hi:g}"
            extra = f" (0: {zero_means})" if zero_means else ""
            raise argparse.ArgumentTypeError(f"must be {rng}{extra}, got {text!r}")
        return int(x) if integer else x

    parse.bounds = (lo, hi, lo_open, integer, bool(zero_means))  # for the tests
    return parse


#: A positive, finite number.
POSITIVE = number_type(lo=0.0, lo_open=True)
#: Zero or a positive finite number.
NON_NEGATIVE = number_type(lo=0.0)
#: A trip time [s]: positive, at most :data:`evplan.validate.MAX_TRIP_TIME_S`.
TRIP_TIME_S = number_type(lo=0.0, lo_open=True, hi=MAX_TRIP_TIME_S)
#: A SOC: 0 to 1.
SOC = number_type(lo=0.0, hi=1.0)


def defaults(fn) -> dict:
    """Keyword defaults of a library function: the CLI shows them, never restates them."""
    return {
        k: v.default
        for k, v in inspect.signature(fn).parameters.items()
        if v.default is not inspect.Parameter.empty
    }


# ---------------------------------------------------------------- option groups
def add_run_inputs(p, *, cycle_required: bool = True) -> None:
    """Vehicle, cycle, start SOC and elevation smoothing: the inputs of one run."""
    from evplan.cycles.road import DEFAULT_ELEVATION_WINDOW_M

    p.add_argument("--vehicle", required=True, help="packaged vehicle name or TOML path")
    p.add_argument("--cycle", required=cycle_required, help="packaged cycle name or CSV path")
    p.add_argument(
        "--initial-soc",
        type=SOC,
        default=None,
        help="SOC at the start, 0-1 (default: from the vehicle file)",
    )
    p.add_argument(
        "--elevation-window-m",
        type=number_type(lo=0.0, hi=100000.0),
        default=None,
        help="smoothing window for an elevation column [m]; 0: none "
        f"(default: {DEFAULT_ELEVATION_WINDOW_M:g})",
    )
    add_weather_options(p)


def add_weather_options(p) -> None:
    """Ambient temperature and the cabin and pack temperatures at the start (a thermal
    vehicle: ``[cabin]``, ``[hvac]``, ``[battery_thermal]``)."""
    temp = number_type(lo=-50.0, hi=60.0)
    p.add_argument(
        "--ambient-c",
        type=temp,
        default=None,
        help="ambient temperature [°C] (a thermal vehicle; default: its "
        "environment.ambient_temp_c, 22 °C)",
    )
    p.add_argument(
        "--cabin-start-c",
        type=temp,
        default=None,
        help="cabin temperature at the start [°C] (default: the ambient, a soaked car; "
        "with preconditioning: at its start)",
    )
    p.add_argument(
        "--pack-start-c",
        type=temp,
        default=None,
        help="battery pack temperature at the start [°C] (default: the ambient)",
    )


def add_precondition_options(p) -> None:
    """Preconditioning from the grid before departure (a thermal vehicle)."""
    p.add_argument(
        "--precondition-min",
        type=number_type(lo=0.0, lo_open=True, hi=240.0),
        default=None,
        help="plugged in before departure: the HVAC conditions cabin and pack from the grid "
        "for this long [min] (with --precondition-kw)",
    )
    p.add_argument(
        "--precondition-kw",
        type=number_type(lo=0.0, lo_open=True, hi=50.0),
        default=None,
        help="the grid power the preconditioning may draw [kW] (with --precondition-min)",
    )


def weather_arguments(args) -> dict:
    """The weather options as keyword arguments of the library calls (preconditioning
    where the command has it)."""
    out = {
        "ambient_temp_c": getattr(args, "ambient_c", None),
        "cabin_start_c": getattr(args, "cabin_start_c", None),
        "pack_start_c": getattr(args, "pack_start_c", None),
    }
    if hasattr(args, "precondition_min"):
        out["precondition_min"] = args.precondition_min
        out["precondition_kw"] = args.precondition_kw
    return out


def add_ocp_options(p) -> None:
    """Solver, comfort bounds, output folder and --quiet of the planning commands."""
    from evplan.ocp import Comfort, optimize
    from evplan.ocp.problem import SOLVERS

    c = Comfort()
    p.add_argument(
        "--solver",
        choices=SOLVERS,
        default=defaults(optimize)["solver"],
        help="NLP solver; auto: FATROP for the replan horizon, IPOPT for whole trips "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--max-acceleration-mps2",
        type=number_type(lo=0.0, lo_open=True, hi=10.0),
        default=c.max_acceleration_mps2,
        help="comfort bound on acceleration [m/s²] (default: %(default)s)",
    )
    p.add_argument(
        "--max-deceleration-mps2",
        type=number_type(lo=0.0, lo_open=True, hi=10.0),
        default=c.max_deceleration_mps2,
        help="comfort bound on deceleration, positive [m/s²] (default: %(default)s)",
    )
    p.add_argument(
        "--max-jerk-mps3",
        type=number_type(lo=0.0, lo_open=True, hi=100.0, zero_means="no bound"),
        default=c.max_jerk_mps3 or 0.0,
        help="bound on the change of acceleration [m/s³]; 0: no bound (default: %(default)s)",
    )
    p.add_argument(
        "--comfort-weight",
        type=number_type(lo=0.0, hi=1e6),
        default=c.weight,
        help="weight on the integral of acceleration squared; 0: off (default: %(default)s)",
    )
    p.add_argument(
        "--cabin-band-k",
        type=number_type(lo=0.0, lo_open=True, hi=15.0),
        default=None,
        help="a thermal vehicle: the plan chooses the heating, the cabin within the set point "
        "± this band [K] from --cabin-warmup-s on (default: the thermostat heats)",
    )
    p.add_argument(
        "--cabin-warmup-s",
        type=number_type(lo=0.0, hi=86400.0),
        default=None,
        help=f"with --cabin-band-k: the time after which the band holds [s] (default: "
        f"{c.cabin_warmup_s:g})",
    )
    add_weather_options(p)
    p.add_argument("--out", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr while solving")


def comfort(args):
    """The :class:`~evplan.ocp.Comfort` of the options of :func:`add_ocp_options`."""
    from evplan.errors import InputError
    from evplan.ocp import Comfort

    if args.cabin_warmup_s is not None and args.cabin_band_k is None:
        raise InputError("--cabin-warmup-s applies with --cabin-band-k (a planned heating)")
    warmup = {} if args.cabin_warmup_s is None else {"cabin_warmup_s": args.cabin_warmup_s}
    return Comfort(
        max_acceleration_mps2=args.max_acceleration_mps2,
        max_deceleration_mps2=args.max_deceleration_mps2,
        max_jerk_mps3=None if args.max_jerk_mps3 <= 0 else args.max_jerk_mps3,
        weight=args.comfort_weight,
        cabin_band_k=args.cabin_band_k,
        **warmup,
    )


#: Library argument names that are not the option's own name.
ALIASES = {
    "weight": "comfort_weight",
    "horizon": "horizon_s",
    "out_dir": "out",
    "ambient_temp_c": "ambient_c",
}


def flag_of(parser: argparse.ArgumentParser, source: str | None) -> str | None:
    """The command-line option a library argument name stands for, e.g. ``trip_time_s`` ->
    ``--trip-time-s``; None when the command has no such option."""
    if not source:
        return None
    dest = ALIASES.get(source, source)
    for action in parser._actions:
        if action.dest == dest and action.option_strings:
            return max(action.option_strings, key=len)
    return None
