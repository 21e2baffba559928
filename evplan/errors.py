"""Exception types raised by evplan.

Every error a user can cause by bad input is an :class:`EvplanError`; the CLI turns
it into a one-line message on stderr and a non-zero exit code.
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
        where = ""
        if source is not None:
            where = f"{source}"
            if row is not None:
                where += f", line {row}"
            where += ": "
        super().__init__(where + message)


class BatteryPowerError(EvplanError):
    """The demanded battery power exceeds what the battery can deliver (``Voc²/4R``)."""
