"""Exception types raised by evplan.

Every error a user can cause by bad input is an :class:`InputError` (CLI exit code 2);
a run that cannot be completed as asked is an :class:`InfeasibleError` (exit code 1).
Both are :class:`EvplanError`; the CLI turns them into a one-line message on stderr.
"""

from __future__ import annotations


class EvplanError(Exception):
    """Base class of all errors evplan raises on purpose."""


class InputError(EvplanError, ValueError):
    """Bad user input: a file, a parameter or an argument that cannot be used.

    Parameters
    ----------
    message : str
        What is wrong and how to fix it.
    source : str, optional
        Where: a file path, a parameter key or an argument name.
    row : int, optional
        1-based line number in ``source`` (header is line 1).
    """

    def __init__(self, message: str, *, source: str | None = None, row: int | None = None):
        self.source = source
        self.row = row
        self.detail = message
        where = ""
        if source is not None:
            where = f"{source}"
            if row is not None:
                where += f", line {row}"
            where += ": "
        super().__init__(where + message)


class OutputError(InputError):
    """An output path that cannot be used: evplan refuses before computing anything."""


class InfeasibleError(EvplanError):
    """The run cannot be completed as asked (CLI exit code 1, like a solver failure)."""


class BatteryPowerError(InfeasibleError):
    """The demanded battery power exceeds what the battery can deliver (``Voc²/4R``)."""


#: CLI exit codes: done, solver failure or infeasible, bad input.
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class EvplanWarning(UserWarning):
    """Something the user should know about their input or result; the run goes on."""
