"""Routes (evplan.routes): the route TOML parser's located errors, limits, elevation, lights."""

from __future__ import annotations

import pytest

from evplan.cli import main
from evplan.errors import InputError
from evplan.routes import load_route


@pytest.mark.parametrize(
    "elevation",
    [
        '[elevation]\ndistance_m = "0, 100"\nelevation_m = [1, 2]',
        'elevation = "hilly"',
        "elevation = 5",
        "[elevation]\ndistance_m = [0, 1000]\nelevation_m = [1, {a = 1}]",
    ],
)
def test_bad_route_elevation_is_a_located_error(elevation):
    from evplan.routes import read_route_text

    text = f'[route]\nname = "r"\nlength_m = 1000\n{elevation}\n'
    with pytest.raises(InputError, match="elevation"):
        read_route_text(text, source="r.toml")


BAD_ROUTES = [
    (
        "[route]\nlength_m = 1000\n[[speed_limit]]\nstart_m = 0\nend_m = 600\nlimit_kmh = 50\n"
        "[[speed_limit]]\nstart_m = 500\nend_m = 1000\nlimit_kmh = 30\n",
        "[[speed_limit]] #2: starts at 500 m, before the previous segment ends (600 m)",
    ),
    (
        "[route]\nlength_m = 1000\n[[speed_limit]]\nstart_m = 0\nend_m = 600\nlimit_kmh = -5\n",
        "[[speed_limit]] #1: limit_kmh must be positive",
    ),
    (
        "[route]\nlength_m = 1000\n[[stop]]\nposition_m = 1200\ndwell_s = 5\n",
        "[[stop]] #1: position_m (1200) is at or beyond the route end",
    ),
    (
        "[route]\nlength_m = 1000\n[[stop]]\nposition_m = 700\n[[stop]]\nposition_m = 300\n",
        "[[stop]] #2: position_m (300) must be more than 1 m after the previous stop",
    ),
    ("[route]\nlength_m = 1000\nspeed_limit_kmh = 50\n", "[route]: unknown key 'speed_limit_kmh'"),
    (
        "[route]\nlength_m = 1000\n[[stops]]\nposition_m = 3\n",
        "unknown table [stops]. Did you mean 'stop'",
    ),
    (
        "[route]\nlength_m = 1000\n[elevation]\ndistance_m = [0, 500]\nelevation_m = [0, 1]\n",
        "[elevation]: distance_m must cover 0 to 1000 m",
    ),
    ("[route]\n", "[route]: missing length_m"),
]


@pytest.mark.parametrize(("text", "message"), BAD_ROUTES)
def test_bad_route_files_get_a_located_one_line_error(tmp_path, text, message, capsys):
    p = tmp_path / "route.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as exc:
        load_route(str(p))
    assert message in str(exc.value) and str(p) in str(exc.value)
    assert (
        main(
            [
                "optimize",
                "--vehicle",
                "nissan_leaf_30kwh",
                "--route",
                str(p),
                "--trip-time-s",
                "100",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err


_ROUTE = {
    "name": "x",
    "length_m": 1000.0,
    "limits": (),
    "default_limit_mps": 13.9,
    "stops": (),
    "elevation_distance_m": (),
    "elevation_m": (),
}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"length_m": 0.5}, "length_m must be ≥ 5 m, got 0.5"),
        ({"length_m": float("nan")}, "length_m must be a finite number"),
        ({"stops": ((2000.0, 10.0),)}, "position_m must be in"),
        ({"stops": ((500.0, -10.0),)}, "dwell_s must be zero or positive"),
        ({"limits": ((0.0, 1000.0, -5.0),)}, "a positive limit"),
        ({"default_limit_mps": 0.0}, "default_limit_mps must be"),
        ({"elevation_distance_m": (0.0, 500.0), "elevation_m": (1.0,)}, "2 elevation distances"),
    ],
)
def test_a_route_built_in_code_is_checked_like_a_file(change, message):
    """A stop past the end used to be planned as a 2000 m drive on a 1000 m route, a
    negative limit reached CasADi, a 0.5 m route failed on an internal cycle."""
    from evplan.routes import Route

    with pytest.raises(InputError, match=message):
        Route(**{**_ROUTE, **change})
