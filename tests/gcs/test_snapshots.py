"""Snapshots of the flight screen and the dialogs over it (pytest-textual-snapshot) at 60×20,
80×24 and 160×48.

Kept up to date on purpose: after a deliberate change of a screen, look at the new SVGs
(``pytest tests/gcs/test_snapshots.py --snapshot-report``) and accept them with
``--snapshot-update``. The app is fed by hand with frozen clocks (tests/gcs/fed_app.py). What
must be on screen at every size is checked as text before each snapshot
(tests/gcs/screen_checks.py): updating a snapshot does not hide a lost panel."""

from __future__ import annotations

from typing import Any

import pytest
from textual.pilot import Pilot

from gcs.flight_screen import FlightScreen
from tests.gcs.fed_app import fed_app
from tests.gcs.screen_checks import SIZES, assert_essentials, assert_footer, screen_lines, size_id
from tests.gcs.screen_checks import settled as _settle


@pytest.fixture(autouse=True)
def frozen_stamps(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(FlightScreen, "stamp", staticmethod(lambda t_s: "12:00:00"))


@pytest.mark.parametrize("size", SIZES, ids=size_id)
def test_flight_screen(snap_compare: Any, size: tuple[int, int]) -> None:
    async def before(pilot: Pilot[Any]) -> None:
        await _settle(pilot)
        lines = screen_lines(pilot.app)
        assert_essentials("\n".join(lines))
        assert_footer(lines, size[0])
        assert lines[-1].startswith("A arm D disarm m modes"), lines[-1]  # most important first
        assert ("─ motors ─" in "\n".join(lines)) == (
            size[0] >= 80
        )  # below 80 columns: the motors go

    assert snap_compare(fed_app(), terminal_size=size, run_before=before)


DIALOGS = {"modes": ("m", "Flight mode"), "confirm": ("D", "y: yes")}  # key, a line it shows


@pytest.mark.parametrize("size", SIZES[:2], ids=size_id)  # capped boxes: 160×48 adds margin
@pytest.mark.parametrize("dialog", list(DIALOGS))
def test_dialog_over_the_flight_screen(
    snap_compare: Any, dialog: str, size: tuple[int, int]
) -> None:
    """The mode list (``m``) and a question (``D`` in the air) fit at every size, the footer
    under them."""
    key, line = DIALOGS[dialog]

    async def before(pilot: Pilot[Any]) -> None:
        await pilot.press(key)
        await _settle(pilot)
        lines = screen_lines(pilot.app)
        assert any(line in row for row in lines), lines
        assert_footer(lines, size[0])

    assert snap_compare(fed_app(), terminal_size=size, run_before=before)


def test_flight_screen_sticks_active(snap_compare: Any) -> None:
    async def before(pilot: Pilot[Any]) -> None:
        await pilot.press("w", "w", "w", "w")
        await _settle(pilot)

    assert snap_compare(fed_app(), terminal_size=(80, 24), run_before=before)


