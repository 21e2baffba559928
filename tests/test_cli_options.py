"""Every numeric option of every command: zero, negative, NaN, inf, huge, or not a number
gives one located line and exit 2, before anything is computed (a property test over the
parser: every option the parser has, whatever the value drawn)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evplan.cli import build_parser, main

#: Arguments that make each command's parser complete (never run: the option is bad).
REQUIRED = {
    "simulate": ["--vehicle", "v", "--cycle", "c"],
    "range": ["--vehicle", "v", "--cycle", "c"],
    "optimize": ["--vehicle", "v", "--cycle", "c"],
    "replan": ["--route", "r", "--trip-time-s", "300"],
    "pareto": ["--vehicle", "v", "--cycle", "c"],
    "trip": ["--vehicle", "v", "--route", "r"],
    "reproduce": ["--out", "o"],
    "calibrate": [],
    "cycles": ["list"],
    "vehicles": ["list"],
    "routes": ["list"],
    "sweep": ["s.toml", "--out", "o"],
}


def _numeric_options():
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices
    for command, p in sub.items():
        for action in p._actions:
            if action.option_strings and action.type is not None:
                yield command, max(action.option_strings, key=len), action.type


OPTIONS = list(_numeric_options())


def test_every_numeric_option_is_checked_by_the_parser():
    """No option takes a bare float or int: each states its range."""
    assert OPTIONS
    for command, flag, kind in OPTIONS:
        assert hasattr(kind, "bounds"), f"{command} {flag} takes {kind!r} without a range"


def _outside(bounds) -> list[str]:
    lo, hi, lo_open, integer, zero_ok = bounds
    bad = ["nan", "inf", "-inf", "1e309", "abc", "", "1,5"]
    if lo is not None:
        bad += [f"{lo - 1:g}", "-1e300"] + (
            [f"{lo:g}"] if lo_open and not (zero_ok and lo == 0) else []
        )
    if hi is not None:
        bad += [f"{hi * 1.01 + 1:g}", "1e300"]
    if integer:
        bad += ["2.5"]
    return bad


@pytest.mark.parametrize(("command", "flag", "kind"), OPTIONS, ids=lambda x: str(x)[:30])
def test_values_outside_the_range_are_one_located_line(command, flag, kind, capsys):
    for value in _outside(kind.bounds):
        code = main([command, *REQUIRED[command], f"{flag}={value}"])
        err = capsys.readouterr().err
        assert code == 2, (command, flag, value)
        assert err.startswith("evplan: error: ") and err.count("\n") == 1, err
        assert flag in err and "Traceback" not in err


@settings(max_examples=300, deadline=None)
@given(
    option=st.sampled_from(OPTIONS),
    value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8)),
)
def test_any_value_the_parser_refuses_is_one_line(option, value):
    """Whatever is given: accepted within the stated range, or refused in one line."""
    import contextlib
    import io

    command, flag, kind = option
    text = repr(value) if isinstance(value, float) else value
    try:
        accepted = kind(text)
    except Exception as exc:  # argparse turns ArgumentTypeError into its error
        assert type(exc).__name__ == "ArgumentTypeError"
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            assert main([command, *REQUIRED[command], f"{flag}={text}"]) == 2
        assert err.getvalue().count("\n") == 1 and flag in err.getvalue()
        return
    lo, hi, lo_open, _, zero_ok = kind.bounds
    assert math.isfinite(accepted)
    if not (zero_ok and accepted == 0):
        assert lo is None or (accepted > lo if lo_open else accepted >= lo)
        assert hi is None or accepted <= hi
