"""Any terminal size (README "The ground station", gcs/layout.py): "terminal too small" below
40×12, the essentials at 40×12, a live resize, and the pieces (the footer's pick, the status
column's pick, the motors' word) as pure functions. Every screen at 60×20, 80×24 and 160×48 is
checked as text before its snapshot (tests/gcs/test_snapshots.py, test_screen_snapshots.py).

The text checked is what the terminal shows (the screen's composited lines), not what the
widgets hold: a panel pushed off screen or hidden by a narrow layout fails here."""

from __future__ import annotations

import pytest
from rich.text import Text

from gcs.flight_screen import FlightScreen
from gcs.layout import MIN_COLS, MIN_ROWS
from gcs.widgets.footer import key_cells, pick_keys
from gcs.widgets.motors import render_motors, state_label
from gcs.widgets.status_column import HIGH, LOW, MUST, Row, fit_rows
from tests.gcs.fed_app import fed_app
from tests.gcs.pilot_helpers import run
from tests.gcs.screen_checks import ALT, assert_footer, screen_lines
from tests.gcs.screen_checks import settled as _settle


@pytest.fixture(autouse=True)
def frozen_stamps(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(FlightScreen, "stamp", staticmethod(lambda t_s: "12:00:00"))




@pytest.mark.parametrize("size", [(MIN_COLS - 1, 20), (60, MIN_ROWS - 1)])
def test_below_the_minimum_the_screen_says_terminal_too_small(size: tuple[int, int]) -> None:
    app = fed_app()

    async def body() -> None:
        async with app.run_test(size=size) as pilot:
            await _settle(pilot)
            text = "\n".join(screen_lines(app))
            assert "terminal too small" in text and f"{MIN_COLS}×{MIN_ROWS}" in text, text
            assert f"{size[0]}×{size[1]}" in text
            assert "ALT_HOLD" not in text  # nothing else, clipped, under it

    run(body)


def test_at_the_minimum_the_essentials_still_show() -> None:
    app = fed_app()

    async def body() -> None:
        async with app.run_test(size=(MIN_COLS, MIN_ROWS)) as pilot:
            await _settle(pilot)
            lines = screen_lines(app)
            text = "\n".join(lines)
            assert "too small" not in text
            assert "ARMED" in text and "ALT_HOLD" in text and ALT.search(text), text
            assert "15.8 V" in text and "hb 0.0 s" in text and "Battery low" in text, text
            assert_footer(lines, MIN_COLS)

    run(body)


def test_a_live_resize_relays_the_screen_and_rewraps_the_log() -> None:
    """160×48 → 60×20 → too small → 80×24: the classes follow the terminal, the log's lines
    are wrapped again at the new width (no word lost off the right edge)."""
    app = fed_app()
    words = [f"word{i}" for i in range(14)]

    async def body() -> None:
        async with app.run_test(size=(160, 48)) as pilot:
            app.note(" ".join(words))
            await _settle(pilot)
            assert "-w-wide" in app.screen.classes and "─ motors ─" in "\n".join(screen_lines(app))
            assert "─ ARMED ─" in "\n".join(screen_lines(app))  # the motors' one word
            await pilot.resize_terminal(60, 20)
            await _settle(pilot)
            lines = screen_lines(app)
            text = "\n".join(lines)
            assert "ARMED" in text and ALT.search(text) and "15.8 V" in text, text
            assert_footer(lines, 60)
            assert all(w in " ".join(lines) for w in words), lines  # the last message
            await pilot.resize_terminal(30, 10)
            await _settle(pilot)
            assert "terminal too small" in "\n".join(screen_lines(app))
            await pilot.resize_terminal(80, 24)
            await _settle(pilot)
            lines = screen_lines(app)
            assert "─ motors ─" in "\n".join(lines) and "too small" not in "\n".join(lines)
            assert "─ ARMED ─" in "\n".join(lines)
            assert_footer(lines, 80)

    run(body)


def test_below_80_columns_the_flight_column_shows_the_sticks() -> None:
    """The sticks panel goes below 80 columns: its state comes to the flight column instead
    (a line of its own there, not twice at 80)."""
    app = fed_app()

    async def body() -> None:
        async with app.run_test(size=(60, 20)) as pilot:
            await pilot.press("w")
            await _settle(pilot)
            assert "sticks  ACTIVE " in "\n".join(screen_lines(app))
            await pilot.resize_terminal(80, 24)
            await _settle(pilot)
            text = "\n".join(screen_lines(app))
            assert "ACTIVE · climb-rate" in text and "sticks  ACTIVE " not in text, text

    run(body)


# ---------------------------------------------------------------------- the pieces


def test_the_footer_keeps_keys_in_priority_order_and_room_for_quit() -> None:
    keys = [("A", key_cells("A", "arm")), ("D", key_cells("D", "disarm")),
            ("m", key_cells("m", "modes")), ("t", key_cells("t", "t"))]  # fmt: skip
    quit_cells = key_cells("q", "quit")
    assert key_cells("A", "arm") == len("A arm ")
    assert pick_keys(keys, 100, quit_cells) == ["A", "D", "m", "t"]
    assert pick_keys(keys, 6 + 9 + quit_cells, quit_cells) == ["A", "D"]
    # "t t" would fit after "D disarm" but "m modes" comes first: the order is the priority
    assert pick_keys(keys, 6 + 9 + 5 + quit_cells, quit_cells) == ["A", "D"]
    assert pick_keys(keys, quit_cells, quit_cells) == []


def test_the_status_column_drops_the_least_important_rows_first() -> None:
    rows = [Row(MUST, Text("armed")), Row(HIGH, Text("climb")), Row(LOW, Text("hdg")),
            Row(LOW, Text("speed")), Row(MUST, Text("batt"))]  # fmt: skip
    shown = [r.text.plain for r in fit_rows(rows, 3)]
    assert shown == ["armed", "climb", "batt"]  # in their order
    assert [r.text.plain for r in fit_rows(rows, 4)] == ["armed", "climb", "hdg", "batt"]
    assert [r.text.plain for r in fit_rows(rows, 1)] == ["armed"]
    assert len(fit_rows(rows, 9)) == 5 and fit_rows(rows, 0) == []


def test_the_motors_panel_says_one_word_for_one_state_at_every_width() -> None:
    """It said SAFE at 80 columns and DISARMED at 120: now the word is on the panel's bottom
    border (where it fits at every width the panel has), never in the drawing."""
    for width in range(8, 121):
        for armed in (False, True):
            plain = render_motors(width, 9, [1500, 1500, 1500, 1500], armed=armed).plain
            assert "SAFE" not in plain and "ARMED" not in plain, (width, plain)
    assert state_label(False) == "DISARMED" and "ARMED" in state_label(True)
