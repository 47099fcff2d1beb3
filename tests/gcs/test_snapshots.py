"""Snapshots of the main screens (pytest-textual-snapshot), at 80×24 and at a large size.

Kept up to date on purpose: after a deliberate change of a screen, look at the new SVGs
(``pytest tests/gcs/test_snapshots.py --snapshot-report``) and accept them with
``--snapshot-update``. The app is fed by hand with frozen clocks (tests/gcs/fed_app.py)."""

from __future__ import annotations

import pytest

from gcs.flight_screen import FlightScreen
from tests.gcs.fed_app import fed_app


@pytest.fixture(autouse=True)
def frozen_stamps(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(FlightScreen, "stamp", staticmethod(lambda t_s: "12:00:00"))


@pytest.mark.parametrize("size", [(80, 24), (160, 48)])
def test_flight_screen(snap_compare, size: tuple[int, int]) -> None:
    assert snap_compare(fed_app(), terminal_size=size, run_before=_settle)


def test_flight_screen_sticks_active(snap_compare) -> None:
    async def before(pilot) -> None:
        await pilot.press("w", "w", "w", "w")
        await _settle(pilot)

    assert snap_compare(fed_app(), terminal_size=(80, 24), run_before=before)


async def _settle(pilot) -> None:
    pilot.app.refresh_view()
    await pilot.pause(0.2)
