"""Checks of user input, in one place: numbers, names with a "did you mean", numeric tables.

Every reader and every API entry point validates through these helpers, so that a bad value
is refused the same way everywhere: one :class:`~evplan.errors.InputError` that names the
argument, key or file (and line) and says what would be accepted.
"""

from __future__ import annotations

import csv
import difflib
import io
import math
import numbers
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from evplan.errors import InputError

if TYPE_CHECKING:  # numpy is imported where a table is read (the CLI's parser does not)
    import numpy as np

#: The longest trip-time limit accepted [s]: a week, beyond any trip a plan is made for
#: (a looser limit changes nothing: the optimum's own pace is slower than any need).
MAX_TRIP_TIME_S = 7 * 86400.0


def is_number(x: object) -> bool:
    """A real number (int or float, numpy scalars included), not a bool."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def is_finite(x: object) -> bool:
    """A real number (see :func:`is_number`) that is finite."""
    return is_number(x) and math.isfinite(float(x))


def _range_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo == 0 and hi is None:
        return "positive" if lo_open else "zero or positive"
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '≥'} {lo:g}"
    return f"{'<' if hi_open else '≤'} {hi:g}"


def number(
    x: object,
    name: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    integer: bool = False,
    unit: str = "",
    source: str | None = None,
) -> float:
    """``x`` as a finite float within the given range, or a located :class:`InputError`.

    Parameters
    ----------
    x : object
        The value given.
    name : str
        What it is (an argument or key name), used as the error's source unless ``source``
        is given (then the message starts with ``name``).
    lo, hi : float, optional
        Bounds; ``lo_open``/``hi_open`` make them strict.
    integer : bool
        Require a whole number.
    unit : str
        Unit for the message (``"s"``, ``"m/s"``).
    """
    where = {"source": source if source is not None else name}
    lead = f"{name} " if source is not None else ""
    what = "a whole number" if integer else "a finite number"
    u = f" {unit}" if unit else ""
    bracket = f" [{unit}]" if unit else ""
    if not is_number(x):
        raise InputError(f"{lead}must be {what}{bracket}, got {x!r}", **where)
    value = float(x)
    if not math.isfinite(value):
        raise InputError(f"{lead}must be {what}{bracket}, got {value:g}", **where)
    if integer and value != int(value):
        raise InputError(f"{lead}must be {what}, got {value:g}", **where)
    below = lo is not None and (value <= lo if lo_open else value < lo)
    above = hi is not None and (value >= hi if hi_open else value > hi)
    if below or above:
        raise InputError(
            f"{lead}must be {_range_text(lo, hi, lo_open, hi_open)}{u}, got {value:g}", **where
        )
    return value


def positive(x: object, name: str, *, unit: str = "", source: str | None = None) -> float:
    """``x`` as a finite number > 0 (see :func:`number`)."""
    return number(x, name, lo=0.0, lo_open=True, unit=unit, source=source)


def did_you_mean(key: str, valid: Iterable[str], cutoff: float = 0.6) -> str:
    """``" Did you mean 'x'?"`` for the valid name closest to ``key``, or ``""``."""
    close = difflib.get_close_matches(str(key), list(valid), n=1, cutoff=cutoff)
    return f" Did you mean {close[0]!r}?" if close else ""


def unknown(key: str, valid: Iterable[str], what: str, *, cutoff: float = 0.6) -> str:
    """The message for an unknown name: the closest valid one and the list."""
    valid = list(valid)
    return (
        f"unknown {what} {key!r}.{did_you_mean(key, valid, cutoff)} "
        f"Valid: {', '.join(valid) or 'none'}"
    )


def check_keys(given: Iterable[str], valid: Iterable[str], what: str, *, source: str) -> None:
    """Refuse the first name of ``given`` that is not in ``valid`` (see :func:`unknown`)."""
    valid = list(valid)
    for key in given:
        if key not in valid:
            raise InputError(unknown(key, valid, what), source=source)


# ------------------------------------------------------------------ numeric tables
@dataclass(frozen=True)
class Table:
    """A numeric CSV table read by :func:`read_table`.

    Attributes
    ----------
    values : dict of str to numpy.ndarray
        One array per role found (converted to SI by the column's factor).
    headers : dict of str to str
        The header each role was read from, as written in the file.
    lines : numpy.ndarray
        The file line (1-based) of every data row.
    source : str
        The file, for messages.
    header_line : int
        The file line of the header.
    """

    values: dict[str, np.ndarray]
    headers: dict[str, str]
    lines: np.ndarray
    source: str
    header_line: int = 1

    def __contains__(self, role: str) -> bool:
        return role in self.values

    def __getitem__(self, role: str) -> np.ndarray:
        return self.values[role]

    def where(self, k: int) -> str:
        """``line N`` of data row ``k``."""
        return f"line {int(self.lines[k])}"


#: A column parser: text of a cell -> float (raises ValueError for bad text).
Parser = Callable[[str], float]

#: A number as a table writes one: ASCII digits, optional sign, point and exponent
#: (``float`` alone would also take ``1_0`` and non-ASCII digits).
_NUMBER = re.compile(
    r"[+-]?(([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?|inf|infinity|nan)", re.IGNORECASE
)


def parse_number(cell: str) -> float:
    """A table cell as a float: a plain decimal number, else ``ValueError``."""
    if not _NUMBER.fullmatch(cell):
        raise ValueError(f"not a number: {cell!r}")
    return float(cell)


def read_table(
    text: str,
    source: str,
    columns: Mapping[str, Mapping[str, float | Parser]],
    *,
    required: Iterable[str] = (),
    accepted: str = "",
    strict: bool = True,
    normalise: Callable[[str], str] = lambda h: h.strip().lower(),
) -> Table:
    """Read a CSV table of numbers whose columns have *roles* (time, speed, ...).

    Parameters
    ----------
    text : str
        The file content.
    source : str
        The file, for messages (with the line number).
    columns : mapping of role to {header: factor or parser}
        For each role, the (normalised) headers that give it; the value is a factor to SI
        or a function that parses the cell.
    required : iterable of str
        Roles that must be present.
    accepted : str
        What the message lists as accepted headers (default: derived from ``columns``).
    strict : bool
        Refuse a header that gives no role (default); else ignore such columns.
    normalise : callable
        Header normalisation before the lookup.

    Raises
    ------
    InputError
        Empty file, no data rows, an unknown or duplicated column, a missing required
        column, a missing, non-numeric or non-finite value, or a row with more fields
        than the header, each with the file and the line.
    """
    accepted = accepted or "; ".join(f"{r}: {', '.join(h)}" for r, h in columns.items())
    try:
        rows = [
            (i + 1, r)
            for i, r in enumerate(csv.reader(io.StringIO(text)))
            if any(c.strip() for c in r)
        ]
    except csv.Error as exc:
        raise InputError(f"not a readable CSV file ({exc})", source=source) from None
    if not rows:
        raise InputError("empty file: expected a header line and data rows", source=source)
    header_line, header = rows[0]
    data = rows[1:]
    found: dict[str, tuple[int, float | Parser, str]] = {}
    for col, raw in enumerate(header):
        key = normalise(raw)
        role = next((r for r, heads in columns.items() if key in heads), None)
        if role is None:
            if strict:
                raise InputError(
                    f"unknown column {raw.strip()!r}. Accepted: {accepted}",
                    source=source,
                    row=header_line,
                )
            continue
        if role in found:
            raise InputError(
                f"columns {found[role][2]!r} and {raw.strip()!r} both give {role}; keep one",
                source=source,
                row=header_line,
            )
        found[role] = (col, columns[role][key], raw.strip())
    for role in required:
        if role not in found:
            raise InputError(
                f"missing {role} column. Accepted: {accepted}", source=source, row=header_line
            )
    if not data:
        raise InputError("no data rows after the header", source=source, row=header_line)
    for ln, r in data:
        if len(r) > len(header):
            raise InputError(
                f"{len(r)} fields but the header has {len(header)}", source=source, row=ln
            )
    import numpy as np

    values = {}
    for role, (col, conv, raw) in found.items():
        arr = np.empty(len(data))
        for k, (ln, r) in enumerate(data):
            cell = r[col].strip() if col < len(r) else ""
            if not cell:
                raise InputError(f"missing value in column {raw!r}", source=source, row=ln)
            try:
                arr[k] = conv(cell) if callable(conv) else parse_number(cell) * conv
            except ValueError:
                raise InputError(
                    f"value {cell!r} in column {raw!r} is not a number", source=source, row=ln
                ) from None
            if not math.isfinite(arr[k]):
                raise InputError(
                    f"value {cell!r} in column {raw!r} is not finite", source=source, row=ln
                )
        values[role] = arr
    return Table(
        values=values,
        headers={r: f[2] for r, f in found.items()},
        lines=np.array([ln for ln, _ in data]),
        source=source,
        header_line=header_line,
    )
