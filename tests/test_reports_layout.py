"""The page-layout check (evplan.reports.layout): each defect class is found on a page
built to have it, a clean page passes, and every report the CLI makes passes."""

from __future__ import annotations

import numpy as np
import pytest

from evplan.reports import figures as F
from evplan.reports.layout import check_page
from evplan.reports.pdf import _furnish


def _page(draw=None, *, title: str | None = "A page title") -> list[str]:
    fig = F.new_figure(title=title) if title is not None else F.Figure(figsize=F.A4_LANDSCAPE)
    if title is None:
        fig.set_layout_engine("constrained")
    if draw is not None:
        draw(fig)
    _furnish(fig, ["footer text"], "page 1/1")
    return check_page(fig, "p")


def _curve(fig):
    ax = fig.add_subplot()
    t = np.linspace(0, 10, 200)
    ax.plot(t, np.sin(t), label="sine")
    return ax


def test_a_clean_page_passes():
    def draw(fig):
        ax = _curve(fig)
        F.legend(ax)
        ax.set_xlabel("Time [s]")

    assert _page(draw) == []


def test_a_page_without_a_title_fails():
    assert any("no title" in p for p in _page(_curve, title=None))


def test_a_small_or_plain_title_fails():
    def draw(fig):
        for t in fig.texts:
            if t.get_gid() == "title":
                t.set_fontweight("normal")

    assert any("not bold" in p for p in _page(draw))


def test_text_in_a_cell_it_does_not_fit_fails():
    def draw(fig):
        ax = fig.add_subplot()
        F.draw_table(ax, [["short", "x"]], ["a", "b"], col_widths=[0.5, 0.5])
        tab = ax.tables[0]
        tab.raw[(1, 0)] = "a_single_unbreakable_word_far_wider_than_half_the_page_" * 3

    assert any("does not fit its table cell" in p for p in _page(draw))


def test_a_wrapped_cell_fits_and_its_row_grows():
    def draw(fig):
        ax = fig.add_subplot()
        long = "words that wrap onto several lines inside a narrow column " * 4
        F.draw_table(ax, [[long, "x"], ["short", "y"]], ["a", "b"], col_widths=[0.2, 0.2])

    assert _page(draw) == []


def test_text_off_the_page_fails():
    assert any("printable area" in p for p in _page(lambda fig: fig.text(0.999, 0.5, "edge")))


def test_overlapping_texts_fail():
    def draw(fig):
        fig.text(0.5, 0.5, "first text here", fontsize=10)
        fig.text(0.505, 0.5, "second text", fontsize=10)

    assert any("overlaps" in p for p in _page(draw))


def test_a_legend_over_the_data_fails():
    def draw(fig):
        ax = _curve(fig)
        ax.axhline(0.0, color="k", label="a flat line through the middle")
        ax.legend(loc="center")

    assert any("legend covers data" in p for p in _page(draw))


def test_small_body_text_fails_and_a_7pt_footer_passes():
    problems = _page(lambda fig: fig.text(0.5, 0.5, "tiny", fontsize=6.5))
    assert any("6.5 pt" in p for p in problems)
    assert not any("footer text" in p for p in problems)  # the footer is 7 pt, allowed


def test_text_is_wrapped_at_word_boundaries_and_lists_after_commas():
    text = F.wrap("evplan calibrate --parameters body.mass_kg,body.drag_coefficient", 1.5, 9)
    assert all(F.text_width_pt(line, 9) <= 1.5 * 72 for line in text.split("\n"))
    assert "battery" not in text and "body.mass_kg," in text.split()
    # no word is cut: joining the lines gives the words back
    assert text.replace(",\n", ",").split() == [
        "evplan",
        "calibrate",
        "--parameters",
        "body.mass_kg,body.drag_coefficient",
    ]


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce"],
        ["optimize", "--vehicle", "nissan_leaf_30kwh", "--cycle", "udds"],
        [
            "optimize",
            "--vehicle",
            "nissan_leaf_30kwh",
            "--cycle",
            "udds",
            "--mode",
            "same-stops",
            "--trip-time-s",
            "1369",
        ],
        [
            "optimize",
            "--vehicle",
            "nissan_leaf_30kwh",
            "--route",
            "hilly_commute",
            "--trip-time-s",
            "600",
        ],
        [
            "optimize",
            "--vehicle",
            "nissan_leaf_30kwh",
            "--route",
            "three_lights",
            "--trip-time-s",
            "300",
        ],
        ["optimize", "--vehicle", "nissan_leaf_30kwh", "--route", "GPX"],
        ["pareto", "--vehicle", "nissan_leaf_30kwh", "--cycle", "nedc", "--points", "4"],
        ["simulate", "--forward", "--vehicle", "nissan_leaf_30kwh", "--cycle", "us06"],
        ["replan", "--route", "three_lights", "--trip-time-s", "300", "--gust", "30,60,8"],
        ["sweep", "SWEEP", "--fresh"],
        ["trip", "--vehicle", "fastsim_renault_zoe_ze50_2022", "--route", "long_highway"],
    ],
    ids=[
        "reproduce",
        "same-schedule",
        "same-stops",
        "route",
        "lights",
        "logged",
        "pareto",
        "forward",
        "replan",
        "sweep",
        "trip",
    ],
)
def test_every_report_the_cli_makes_passes_the_layout_check(argv, tmp_path):
    """write_pdf raises on a page with a layout defect (EVPLAN_LAYOUT_CHECK=1, set in
    conftest), so a report that is written passed the check on every page."""
    from pathlib import Path

    from evplan.cli import main

    root = Path(__file__).resolve().parents[1]
    gpx = root / "evplan" / "cycles" / "data" / "gps" / "sample_commute.gpx"
    argv = [
        str(gpx)
        if a == "GPX"
        else str(root / "examples" / "fleet_study.toml")
        if a == "SWEEP"
        else a
        for a in argv
    ]
    out = tmp_path / "out"
    assert (
        main(
            [
                *argv,
                "--out",
                str(out),
                *([] if argv[0] in ("reproduce", "simulate") else ["--quiet"]),
            ]
        )
        == 0
    )
    assert list(out.rglob("*.pdf"))
