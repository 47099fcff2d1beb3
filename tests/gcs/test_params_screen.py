"""The parameter screen (``p``, gcs/params_screen.py) driven with Textual's Pilot like an operator,
against an ArduPilot-like :class:`tests.gcs.vehicles.TestVehicle` over real loopback UDP, and (for
the "changed from default" view, which needs our declarations) against a GCS fed by hand.

Every wait is bounded; the fixtures stop the vehicle thread and the GCS link even on a failure."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from rich.text import Text
from textual import events
from textual.pilot import Pilot
from textual.widgets import DataTable, Input, ProgressBar, Static

from autopilot.params import all_declarations
from gcs.flight_screen import FlightScreen
from gcs.params_screen import ParamsScreen
from protocol.ground.param_client import CONFIRMED, REFUSED, ParamClient
from tests.gcs.fed_app import NOW_S, fed_app
from tests.gcs.pilot_helpers import poll, run, settle, wait_for
from tests.gcs.vehicles import TestVehicle, f32

SIZE = (80, 24)
MakeVehicle = Callable[..., TestVehicle]
MakeApp = Callable[[], Any]
NAME = "ATC_RAT_RLL_P"  # 0.135 on the test vehicle, which keeps it within 0.01..0.5


def text_of(app: Any, selector: str) -> str:
    node = app.screen.query_one(selector, Static)
    content: object = node.content
    return getattr(content, "plain", str(content))


def screen_text(app: Any) -> str:
    """What every Static of the current screen shows, one per line."""
    return "\n".join(
        getattr(node.content, "plain", str(node.content)) for node in app.screen.query(Static)
    )


def table(app: Any) -> DataTable[Any]:
    return app.screen.query_one("#ptable", DataTable)


def rows(app: Any) -> list[str]:
    """The parameter names the table shows, top to bottom."""
    return [str(key.value) for key in table(app).rows]


def shown_value(app: Any, name: str) -> str:
    cell = table(app).get_row(name)[1]
    return cell.plain if isinstance(cell, Text) else str(cell)


async def open_params(
    pilot: Pilot[Any], app: Any, make_vehicle: MakeVehicle
) -> tuple[ParamsScreen, TestVehicle]:
    """``p`` first, then the vehicle starts: wait for the whole download to be shown.

    (``p`` after the download can crash the app: see test_open_after_download_does_not_crash.)"""
    await pilot.press("p")
    await wait_for(pilot, lambda: isinstance(app.screen, ParamsScreen), 2.0, "params screen")
    await wait_for(pilot, lambda: table(app).columns, 2.0, "table columns")
    veh = make_vehicle("ardupilot", arm_after_s=0.0)
    n = len(veh.params)
    await wait_for(pilot, lambda: app.params.complete and len(rows(app)) == n, 8.0,
                   "every parameter in the table")  # fmt: skip
    screen = app.screen
    assert isinstance(screen, ParamsScreen)
    return screen, veh


async def select_row(pilot: Pilot[Any], app: Any, name: str) -> None:
    """Move the table's cursor to ``name`` with the arrow keys (the table has the focus)."""
    t = table(app)
    assert t.has_focus
    target = rows(app).index(name)
    while t.cursor_row != target:
        await pilot.press("down" if t.cursor_row < target else "up")
    assert app.screen.selected_name() == name


async def replace_input(pilot: Pilot[Any], box: Input, text: str) -> None:
    """Clear what the box proposes and paste ``text`` (a key costs the Pilot ~0.1 s)."""
    await pilot.press("end", "ctrl+u")
    assert box.value == ""
    box.post_message(events.Paste(text))
    await wait_for(pilot, lambda: box.value == text, 2.0, f"{text!r} pasted")


async def edit(pilot: Pilot[Any], app: Any, name: str, typed: str) -> None:
    """Select ``name``, enter, type ``typed`` key by key, enter."""
    await select_row(pilot, app, name)
    await pilot.press("enter")
    box = app.screen.query_one("#pedit", Input)
    await wait_for(pilot, lambda: box.has_focus and box.has_class("open"), 2.0, "edit box open")
    assert name in box.placeholder
    await pilot.press("end", "ctrl+u")
    await pilot.press(*typed)
    assert box.value == typed
    await pilot.press("enter")
    await wait_for(pilot, lambda: not box.has_class("open") and table(app).has_focus, 2.0,
                   "edit box closed, focus back on the table")  # fmt: skip


def sets_received(veh: TestVehicle) -> int:
    return veh.count("PARAM_SET")


# --------------------------------------------------------------------------- download


def test_opens_with_every_parameter(make_vehicle: MakeVehicle, make_app: MakeApp) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            _, veh = await open_params(pilot, app, make_vehicle)
            n = len(veh.params)
            bar = app.screen.query_one(ProgressBar)
            await wait_for(pilot, lambda: bar.percentage == pytest.approx(1.0), 2.0, "100 %")
            await wait_for(pilot, lambda: text_of(app, "#pcount").startswith(f"{n}/{n} "), 2.0,
                           f"count line {n}/{n}")  # fmt: skip
            assert sorted(rows(app)) == sorted(veh.params)
            assert rows(app) == sorted(veh.params), "rows sorted by name"
            for name, p in veh.params.items():
                assert float(shown_value(app, name)) == pytest.approx(f32(p.value), rel=1e-6)
            # escape: back to the flight screen
            await pilot.press("escape")
            await wait_for(pilot, lambda: isinstance(app.screen, FlightScreen), 2.0, "flight")

    run(body)


def test_search_narrows_rows_and_escape_closes_it(
    make_vehicle: MakeVehicle, make_app: MakeApp
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            screen, veh = await open_params(pilot, app, make_vehicle)
            await pilot.press("slash")
            box = screen.query_one("#psearch", Input)
            await wait_for(pilot, lambda: box.has_focus and box.display, 2.0, "search open")
            await pilot.press("R", "A", "T")
            want = sorted(n for n in veh.params if "rat" in n.lower())
            assert len(want) == 5
            # every row of 'RA' is a row of 'RAT' here: wait for the count line, which says
            # which filter the table shows (under load the T can come a frame later)
            await wait_for(pilot, lambda: "filter 'RAT'" in text_of(app, "#pcount"), 2.0,
                           "the RAT filter")  # fmt: skip
            await wait_for(pilot, lambda: rows(app) == want, 2.0, f"rows {want}")
            await pilot.press("escape")  # closes the box, keeps the filter, stays on the screen
            await wait_for(pilot, lambda: not box.display and table(app).has_focus, 2.0,
                           "search closed")  # fmt: skip
            assert isinstance(app.screen, ParamsScreen)
            assert rows(app) == want
            # a filter that matches nothing: an empty table, and back to all
            await pilot.press("slash")
            await wait_for(pilot, lambda: box.has_focus, 2.0, "search open again")
            await replace_input(pilot, box, "NO_SUCH")
            await wait_for(pilot, lambda: rows(app) == [], 2.0, "no rows")
            await pilot.press("ctrl+u")
            await wait_for(pilot, lambda: len(rows(app)) == len(veh.params), 2.0, "all rows")
            await pilot.press("escape", "escape")
            await wait_for(pilot, lambda: isinstance(app.screen, FlightScreen), 2.0, "flight")

    run(body)


# --------------------------------------------------------------------------- edits


def test_edit_confirmed_refused_not_a_number_and_undo(
    make_vehicle: MakeVehicle, make_app: MakeApp
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            _, veh = await open_params(pilot, app, make_vehicle)
            assert shown_value(app, NAME) == "0.135"
            # a good value: PARAM_SET, then the shown value is the vehicle's echo
            await edit(pilot, app, NAME, "0.2")
            await wait_for(pilot, lambda: sets_received(veh) == 1, 3.0, "PARAM_SET received")
            assert veh.last_of("PARAM_SET").param_value == pytest.approx(0.2)
            ch = app.params.last_change()
            assert ch is not None and ch.name == NAME
            await wait_for(pilot, lambda: ch.state is CONFIRMED, 3.0, "set confirmed")
            assert veh.param_value(NAME) == f32(0.2)
            await wait_for(pilot, lambda: shown_value(app, NAME) == "0.2", 2.0, "echo shown")
            # out of range for the vehicle: refused, the kept value shown
            await edit(pilot, app, NAME, "5")
            await wait_for(pilot, lambda: sets_received(veh) == 2, 3.0, "second PARAM_SET")
            ch2 = app.params.last_change()
            assert ch2 is not None and ch2 is not ch
            await wait_for(pilot, lambda: ch2.state is REFUSED, 3.0, "set refused")
            assert veh.param_value(NAME) == f32(0.2)
            await poll(pilot, lambda: shown_value(app, NAME) == "0.2", 2.0)  # asserted below
            assert shown_value(app, NAME) == "0.2"
            # not a number: said so, nothing sent
            await edit(pilot, app, NAME, "abc")
            await wait_for(pilot, lambda: "not a number" in app._message.plain, 2.0, "message")
            assert "'abc'" in app._message.plain and NAME in app._message.plain
            await wait_for(pilot, lambda: "not a number" in screen_text(app), 2.0,
                           "the message on the screen")  # fmt: skip
            await settle(pilot, 0.3)  # a duration: no set is sent meanwhile
            assert sets_received(veh) == 2
            assert app.params.last_change() is ch2
            # u: the last confirmed change (0.135 → 0.2) undone
            await pilot.press("u")
            await wait_for(pilot, lambda: sets_received(veh) == 3, 3.0, "undo PARAM_SET")
            assert veh.last_of("PARAM_SET").param_value == pytest.approx(0.135)
            await wait_for(pilot, lambda: veh.param_value(NAME) == f32(0.135), 3.0, "undone")
            undo = app.params.last_change()
            assert undo is not None and undo.undo_of is ch
            await wait_for(pilot, lambda: undo.state is CONFIRMED, 3.0, "undo confirmed")
            await wait_for(pilot, lambda: shown_value(app, NAME) == "0.135", 2.0, "old value")
            await pilot.press("u")  # nothing left to undo
            await wait_for(pilot, lambda: "nothing to undo" in app._message.plain, 2.0)
            await settle(pilot, 0.3)  # a duration: no set is sent meanwhile
            assert sets_received(veh) == 3

    run(body)


def test_change_line_shows_confirmed_and_refused(
    make_vehicle: MakeVehicle, make_app: MakeApp
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            await open_params(pilot, app, make_vehicle)
            await edit(pilot, app, NAME, "0.2")
            await wait_for(pilot, lambda: "CONFIRMED" in text_of(app, "#pchange"), 3.0,
                           "CONFIRMED on the change line")  # fmt: skip
            assert f"{NAME}: 0.135 → 0.2" in text_of(app, "#pchange")
            await edit(pilot, app, NAME, "5")
            await wait_for(pilot, lambda: "REFUSED" in text_of(app, "#pchange"), 3.0,
                           "REFUSED on the change line")  # fmt: skip
            assert "the vehicle kept 0.2" in text_of(app, "#pchange")

    run(body)


# --------------------------------------------------------------------------- changed from default


def test_changed_view_empty_when_defaults_unknown(
    make_vehicle: MakeVehicle, make_app: MakeApp
) -> None:
    """An ArduPilot vehicle: no declarations, no defaults, so nothing is "changed"."""

    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            _, veh = await open_params(pilot, app, make_vehicle)
            assert app.params.known is None
            await pilot.press("c")
            await wait_for(pilot, lambda: rows(app) == [], 2.0, "empty table")
            assert "changed from default" in text_of(app, "#pcount")
            await pilot.press("c")
            await wait_for(pilot, lambda: len(rows(app)) == len(veh.params), 2.0, "all rows")
            assert "changed from default" not in text_of(app, "#pcount")

    run(body)


OURS = ("ANG_RLL_P", "ANG_PIT_P", "RAT_RLL_P", "RAT_RLL_I", "RAT_RLL_D", "ANGLE_MAX")


def ours_client(changed: dict[str, float]) -> ParamClient:
    """Our declarations, a download of OURS at their defaults but for ``changed``."""
    decls = {d.name: d for d in all_declarations()}
    client = ParamClient(known=decls)
    client.start_download(NOW_S)
    for i, name in enumerate(OURS):
        value = changed.get(name, float(decls[name].default))
        client.on_param_value(name.encode(), value, 9, len(OURS), i, NOW_S)
    assert client.complete
    return client


async def open_fed(pilot: Pilot[Any], app: Any) -> None:
    await pilot.press("p")
    await wait_for(pilot, lambda: isinstance(app.screen, ParamsScreen), 2.0, "params screen")
    await wait_for(pilot, lambda: table(app).columns, 2.0, "table columns")


def test_open_after_download_does_not_crash() -> None:
    """``p`` when the parameters are already there (the usual case), several times over."""

    async def once() -> None:
        app = fed_app()
        app.params = ours_client({"RAT_RLL_P": 3.5})
        async with app.run_test(size=SIZE) as pilot:
            await pilot.press("p")
            await wait_for(pilot, lambda: isinstance(app.screen, ParamsScreen), 2.0, "params")
            await wait_for(pilot, lambda: len(rows(app)) == len(OURS), 2.0, "every row")
            await settle(pilot, 0.2)  # a duration: a few refreshes, where the crash was

    async def body() -> None:
        for _ in range(4):  # the race was lost about 2 times in 3 on this machine: 99 % caught
            await once()

    run(body)


def test_changed_view_with_our_declarations() -> None:
    async def body() -> None:
        app = fed_app()
        async with app.run_test(size=SIZE) as pilot:
            await open_fed(pilot, app)
            app.params = ours_client({"RAT_RLL_P": 3.5})  # as when a vehicle is first heard
            await wait_for(pilot, lambda: rows(app) == sorted(OURS), 2.0, "every row")
            assert text_of(app, "#pcount").startswith(f"{len(OURS)}/{len(OURS)} ")
            row = table(app).get_row("RAT_RLL_P")
            assert [c.plain if isinstance(c, Text) else c for c in row[:5]] == [
                "RAT_RLL_P", "3.5", "3", "0..20", "us/(deg/s)"
            ]  # fmt: skip
            await pilot.press("c")
            await wait_for(pilot, lambda: rows(app) == ["RAT_RLL_P"], 2.0, "the changed row")
            assert "changed from default" in text_of(app, "#pcount")
            await pilot.press("c")
            await wait_for(pilot, lambda: rows(app) == sorted(OURS), 2.0, "every row again")

    run(body)


# --------------------------------------------------------------------------- .parm files


def test_save_and_load_parm(make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path) -> None:
    saved = tmp_path / "saved.parm"
    loaded = tmp_path / "load.parm"

    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            screen, veh = await open_params(pilot, app, make_vehicle)
            box = screen.query_one("#pedit", Input)
            # s: the path is asked (a dated default proposed), enter writes the file
            await pilot.press("s")
            await wait_for(pilot, lambda: box.has_focus and box.has_class("open"), 2.0, "path")
            assert "save" in box.placeholder and box.value.endswith(".parm")
            await replace_input(pilot, box, str(saved))
            await pilot.press("enter")
            await wait_for(pilot, saved.exists, 3.0, f"{saved} written")
            assert not box.has_class("open") and table(app).has_focus
            lines = saved.read_text().splitlines()
            got = {n: float(v) for n, v in (line.split() for line in lines)}
            assert sorted(got) == sorted(veh.params)
            for name, p in veh.params.items():
                assert got[name] == pytest.approx(f32(p.value), rel=1e-6)
            assert "saved 10 parameters" in app._message.plain
            # l: a file with one different value → exactly that PARAM_SET
            text = saved.read_text().replace("ATC_RAT_RLL_P    0.135", "ATC_RAT_RLL_P    0.25")
            assert text != saved.read_text()
            loaded.write_text(text)
            await pilot.press("l")
            await wait_for(pilot, lambda: box.has_focus and box.has_class("open"), 2.0, "path")
            assert "load" in box.placeholder and box.value == ""
            box.post_message(events.Paste(str(loaded)))
            await wait_for(pilot, lambda: box.value == str(loaded), 2.0, "path pasted")
            await pilot.press("enter")
            await wait_for(pilot, lambda: sets_received(veh) == 1, 3.0, "PARAM_SET received")
            msg = veh.last_of("PARAM_SET")
            assert msg.param_id.rstrip("\x00") == NAME and msg.param_value == pytest.approx(0.25)
            await wait_for(pilot, lambda: veh.param_value(NAME) == f32(0.25), 3.0, "set")
            await wait_for(pilot, lambda: shown_value(app, NAME) == "0.25", 3.0, "echo shown")
            assert "1 changes sent" in app._message.plain
            await settle(pilot, 0.3)  # a duration: no other set is sent meanwhile
            assert sets_received(veh) == 1
            # a missing file: said so, nothing sent
            await pilot.press("l")
            await wait_for(pilot, lambda: box.has_focus, 2.0, "path")
            box.post_message(events.Paste(str(tmp_path / "missing.parm")))
            await wait_for(pilot, lambda: box.value.endswith("missing.parm"), 2.0, "pasted")
            await pilot.press("enter")
            await wait_for(pilot, lambda: "not found" in app._message.plain, 2.0, "not found")
            assert sets_received(veh) == 1

    run(body)
