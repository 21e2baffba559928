"""The ``evplan`` command line: one module per command (its parser and its run), each a
thin wrapper over the library call that gives the same answer (no physics here).

Exit codes: 0 done; 1 the run could not be completed (solver failure, infeasible
problem, a battery that cannot deliver the power); 2 bad input (a file, an argument,
an output path), reported before anything is computed where it can be; 3 an internal
error (a bug: please report it; ``EVPLAN_DEBUG=1`` shows the traceback); 130 interrupted
(Ctrl-C: nothing is written).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version

from evplan.cli import (
    calibrate,
    catalogue,
    common,
    optimize,
    pareto,
    replan,
    reproduce,
    simulate,
    sweep,
    trip,
)
from evplan.errors import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EvplanError,
    EvplanWarning,
    InfeasibleError,
    InputError,
)

#: The command modules, in the order ``evplan --help`` lists them.
COMMANDS = (simulate, optimize, replan, pareto, trip, reproduce, calibrate, catalogue, sweep)


def _version() -> str:
    try:
        return version("evplan")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one ``evplan: error: …`` line (exit 2), not the
    usage and a message."""

    def error(self, message: str):
        raise _ArgumentError(f"{message} (see {self.prog} --help)")


class _ArgumentError(Exception):
    pass


class _Terminated(KeyboardInterrupt):
    """SIGTERM (e.g. from ``timeout``): unwinds like Ctrl-C, so nothing half is left."""


def _terminate(_signum, _frame):
    raise _Terminated


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of the ``evplan`` command (defaults read from the library).

    With ``command``, only the module of that command builds its options (and imports
    what their defaults come from); the others are listed by name and help line, so
    ``evplan --help`` and a bad command name answer at once. Without it, every command is
    built.
    """
    parser = _Parser(
        prog="evplan",
        description="Battery-electric vehicle energy simulation and eco-driving planning.",
        epilog="Exit codes: 0 done; 1 solver failure or infeasible run; 2 bad input; "
        "3 internal error; 130 interrupted; 143 terminated.",
    )
    parser.add_argument("--version", action="version", version=f"evplan {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS:
        if command is None or command in module.HELP:
            module.add_parsers(sub)
        else:
            for name, text in module.HELP.items():
                sub.add_parser(name, help=text)
    return parser


def _command_of(argv: Sequence[str]) -> str:
    """The command an argument list names ("" if none: the top-level help or an error)."""
    names = {name for module in COMMANDS for name in module.HELP}
    for token in argv:
        if not token.startswith("-"):
            return token if token in names else ""
    return ""


def _message(exc: EvplanError, parser: argparse.ArgumentParser) -> str:
    """One line; a library argument name becomes the command's option (``--trip-time-s``)."""
    if isinstance(exc, InputError) and exc.row is None:
        flag = common.flag_of(parser, exc.source)
        if flag is not None:
            return " ".join(f"{flag}: {exc.detail}".split())
    return " ".join(str(exc).split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv in (["--version"], ["-V"]):  # answered without building every parser
        print(f"evplan {_version()}")
        return 0
    parser = build_parser(_command_of(argv) or "")
    try:
        for token in argv:  # argparse would drop the value of --option=-- (end of options)
            if token.startswith("--") and token.endswith("=--"):
                parser.error(f"argument {token[:-3]}: expected a value, got '--'")
        args = parser.parse_args(argv)
    except _ArgumentError as exc:
        print(f"evplan: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    args.argv = argv
    command = parser._subparsers._group_actions[0].choices[args.command]
    signal.signal(signal.SIGTERM, _terminate)  # like Ctrl-C: staged files are removed
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", EvplanWarning)
            code = int(args.func(args) or 0)
        common.warn(" ".join(str(w.message).split()) for w in caught)
        return code
    except EvplanError as exc:
        print(f"evplan: error: {_message(exc, command)}", file=sys.stderr)
        return EXIT_FAILED if isinstance(exc, InfeasibleError) else EXIT_BAD_INPUT
    except _Terminated:
        print("evplan: terminated; nothing was written", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("evplan: interrupted; nothing was written", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the output was piped into a reader that closed (e.g. head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:  # a bug: one line, not a traceback (EVPLAN_DEBUG=1 shows it)
        if os.environ.get("EVPLAN_DEBUG"):
            raise
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:500]
        print(
            f"evplan: internal error (please report it; EVPLAN_DEBUG=1 shows details): {msg}",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
