"""Arming safety in the UI: force-disarm needs two confirmations, a "no" at either sends
nothing; disarm on the ground needs none (the app fed by hand, no network)."""

from __future__ import annotations

import asyncio

from gcs.confirm import ConfirmScreen
from tests.gcs.fed_app import fed_app
from tests.gcs.pilot_helpers import open_list, poll


async def _type(pilot, line: str) -> None:  # type: ignore[no-untyped-def]
    await pilot.press("colon")
    app = pilot.app
    box = app.screen.query_one("#cmdline")
    box.value = line  # pasted, as a user would type it (no hotkeys while it is open)
    await pilot.press("enter")


def test_force_disarm_asks_twice() -> None:
    app = fed_app()

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            await _type(pilot, "disarm force")
            assert isinstance(app.screen, ConfirmScreen)
            assert "Force disarm?" in app.screen.question
            await pilot.press("y")
            assert isinstance(app.screen, ConfirmScreen)
            assert "Really" in app.screen.question
            assert app.link.pending_commands() == []  # nothing sent yet
            await pilot.press("y")
            await poll(pilot, lambda: app.link.pending_commands() == ["force disarm"], 2.0)
            assert app.link.pending_commands() == ["force disarm"]

    asyncio.run(body())


def test_force_disarm_no_at_the_second_question_sends_nothing() -> None:
    app = fed_app()

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            await _type(pilot, "disarm force")
            await pilot.press("y")
            await poll(pilot, lambda: isinstance(app.screen, ConfirmScreen)
                       and "Really" in app.screen.question, 5.0)  # the second question
            await pilot.press("n")
            await pilot.pause(0.1)  # a duration: nothing may be sent meanwhile
            assert not isinstance(app.screen, ConfirmScreen)
            assert app.link.pending_commands() == []
            assert "cancelled" in str(app._message)

    asyncio.run(body())


def test_disarm_in_the_air_asks_and_on_the_ground_does_not() -> None:
    app = fed_app()  # the fed vehicle is flying (EXTENDED_SYS_STATE in air)

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("D")
            assert isinstance(app.screen, ConfirmScreen)
            await pilot.press("escape")
            assert app.link.pending_commands() == []
            with app.link.lock:
                app.link.state.vehicle.landed_state = 1  # on the ground now
            await pilot.press("D")
            await poll(pilot, lambda: app.link.pending_commands() == ["disarm"], 2.0)
            assert not isinstance(app.screen, ConfirmScreen)
            assert app.link.pending_commands() == ["disarm"]

    asyncio.run(body())


def test_mode_list_picks_a_mode() -> None:
    """`m`: the vehicle's modes in a list, the current one highlighted; enter switches."""
    from gcs.picker import ModePicker

    app = fed_app()  # an ArduCopter in ALT_HOLD: the ArduCopter table

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            await open_list(pilot, "m")
            assert isinstance(app.screen, ModePicker)
            options = app.screen.query_one("#picklist")
            assert options.get_option_at_index(options.highlighted).id == "ALT_HOLD"
            await pilot.press("up", "enter")  # the one above: STABILIZE
            await poll(pilot, lambda: app.link.pending_commands() == ["mode STABILIZE"], 2.0)
            assert app.link.pending_commands() == ["mode STABILIZE"]
            await open_list(pilot, "m")
            await pilot.press("escape")
            assert app.link.pending_commands() == ["mode STABILIZE"]

    asyncio.run(body())
