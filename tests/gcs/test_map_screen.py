"""The map screen with Textual's Pilot, on a GCS fed by hand (tests/gcs/fed_app.py: a vehicle out
on a mission inside a fence, no network): open it from the flight screen and go back, zoom,
follow / home, fit, the command line and ``:wp list`` there, a transfer's progress bar, and
small terminals."""

from __future__ import annotations

import math
from typing import Any

from textual.widgets import DataTable, Input

from gcs.flight_screen import FlightScreen
from gcs.layout import TooSmall
from gcs.map_screen import MapScreen
from gcs.mission_list_screen import MissionListScreen
from gcs.widgets.map import MissionMap
from protocol.mission import MISSION
from tests.gcs.fed_app import HOME_E7, NOW_S, fed_map_app, mission_items
from tests.gcs.pilot_helpers import run, wait_for

SIZE = (80, 24)


def shown(app: Any) -> str:
    return app.screen.query_one(MissionMap).render().plain


async def open_map(pilot: Any) -> MissionMap:
    app = pilot.app
    await pilot.press("g")
    await wait_for(pilot, lambda: isinstance(app.screen, MapScreen), what="the map screen")
    app.refresh_view()
    await pilot.pause(0.1)
    return app.screen.query_one(MissionMap)


def test_g_opens_the_map_and_g_or_escape_goes_back() -> None:
    app = fed_map_app()

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            assert isinstance(app.screen, FlightScreen)
            m = await open_map(pilot)
            plain = shown(app)
            assert all(mark in plain for mark in "H2345→"), plain  # heading 90°: east
            info = str(app.screen.query_one("#mapinfo").text)
            assert "→ wp 3 41 m" in info and "home 72 m" in info
            assert "ALT_HOLD" in str(app.screen.query_one("#vehicle").text)  # the line above
            assert "follow" in info
            assert m.size.width == 80 and m.size.height == 20  # 24 less 4 lines of text
            await pilot.press("g")
            await wait_for(pilot, lambda: isinstance(app.screen, FlightScreen), what="back")
            await open_map(pilot)
            await pilot.press("escape")
            await wait_for(pilot, lambda: isinstance(app.screen, FlightScreen), what="esc")

    run(body)


def test_zoom_follow_and_fit_keys() -> None:
    app = fed_map_app()

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            m = await open_map(pilot)
            fitted = m.viewport()
            assert fitted is not None and m.zoom_m_per_cell is None
            await pilot.press("plus")
            closer = m.viewport()
            assert closer is not None and closer.scale_m_per_cell < fitted.scale_m_per_cell
            await pilot.press("minus", "minus")
            farther = m.viewport()
            assert farther is not None and farther.scale_m_per_cell > fitted.scale_m_per_cell
            await pilot.press("z")
            assert m.viewport() == fitted
            # follow: centred on the vehicle; f: on home (H in the middle cell), f: back
            assert fitted.centre != (HOME_E7[0] * 1e-7, HOME_E7[1] * 1e-7)
            await pilot.press("f")
            home_view = m.viewport()
            assert home_view is not None
            assert home_view.centre == (HOME_E7[0] * 1e-7, HOME_E7[1] * 1e-7)
            await pilot.pause(0.1)
            assert shown(app).split("\n")[10][40] == "H"
            assert "home" in str(app.screen.query_one("#mapinfo").text)
            await pilot.press("f")
            assert m.follow and m.viewport() == fitted

    run(body)


def test_the_command_line_and_wp_list_on_the_map() -> None:
    app = fed_map_app()

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await open_map(pilot)
            await pilot.press("colon")
            box = app.screen.query_one("#cmdline", Input)
            assert box.has_class("open") and app.screen.focused is box
            await pilot.press(*"wp list", "enter")
            await wait_for(pilot, lambda: isinstance(app.screen, MissionListScreen),
                           what="the mission list")  # fmt: skip
            table = app.screen.query_one(DataTable)
            assert table.row_count == len(mission_items()[0])
            row3 = table.get_row_at(3)
            assert row3[0] == "▶" and row3[2] == "NAV_WAYPOINT"  # flying to 3
            assert table.get_row_at(1)[2] == "NAV_TAKEOFF" and table.get_row_at(1)[3] == ""
            assert table.get_row_at(0)[2] == "home" and table.get_row_at(2)[5] == "15 rel"
            await pilot.press("escape")
            await wait_for(pilot, lambda: isinstance(app.screen, MapScreen), what="map again")
            assert "mission: 6 items after home, flying to 3" in str(app._message)

    run(body)


def test_an_upload_shows_its_progress_on_the_map() -> None:
    """No network here: the upload is started and fed the vehicle's requests by hand."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    app = fed_map_app()
    veh, parse = mav.MAVLink(None, 1, 1), mav.MAVLink(None)

    def heard(msg: Any) -> Any:
        return parse.decode(bytearray(msg.pack(veh)))

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await open_map(pilot)
            mission, _ = mission_items()
            with app.link.lock:
                assert app.missions.upload(MISSION, mission)
            app.refresh_view()
            message = str(app.screen.query_one("#message").text)
            assert message.startswith("upload mission ▕░") and message.endswith(" 0/7")
            with app.link.lock:
                for seq in range(4):
                    app.missions.on_message(heard(mav.MAVLink_mission_request_int_message(
                        255, 190, seq, 0)), NOW_S)  # fmt: skip
            app.refresh_view()
            assert str(app.screen.query_one("#message").text).endswith(" 3/7")
            with app.link.lock:
                app.missions.on_message(heard(mav.MAVLink_mission_ack_message(
                    255, 190, mav.MAV_MISSION_UNSUPPORTED, 0)), NOW_S)  # fmt: skip
            app.refresh_view()
            message = str(app.screen.query_one("#message").text)
            # item 3 was the last asked for: the one refused; the download after it is not run
            assert message == "MAV_MISSION_UNSUPPORTED: item 3 (NAV_WAYPOINT, frame 6) refused"
            assert not app.missions.busy

    run(body)


def test_a_20_by_8_terminal_says_it_is_too_small_and_the_map_keys_still_work() -> None:
    """Below the minimum (gcs/layout.py) the map screen says so; the renderer itself is
    tested down to 20×8 in tests/gcs/test_map_render.py."""
    app = fed_map_app()

    async def body() -> None:
        async with app.run_test(size=(20, 8)) as pilot:
            await open_map(pilot)
            text = app.screen.query_one(TooSmall).render().plain
            assert "terminal too small" in text and "40×12" in text and "20×8" in text
            assert app.screen.query_one(TooSmall).size.height == 8  # the only thing shown
            await pilot.press("minus")
            await pilot.press("g")
            await wait_for(pilot, lambda: isinstance(app.screen, FlightScreen), what="back")

    run(body)


def test_list_rows() -> None:
    """Item 0 of a mission is home; of a fence, just its first item; altitudes to 0.1 m."""
    from dataclasses import replace

    from gcs.mission_list_screen import item_row, summary

    mission, fence = mission_items()
    home = replace(mission[0], z=487.5071)
    assert item_row(home, 3) == ("", "0", "home", "47.3977420", "8.5455940", "487.5 rel",
                                 "0 0 0 0")  # fmt: skip
    assert item_row(mission[3], 3)[:3] == ("▶", "3", "NAV_WAYPOINT")
    assert item_row(fence[0], -1, home_first=False)[2] == "NAV_FENCE_POLYGON_VERTEX_INCLUSION"
    assert summary("fence", fence, -1) == "fence: 5 items"
    assert summary("mission", [], -1) == "mission: empty"


def test_a_click_on_the_map_types_a_guided_go_to_there_for_the_operator_to_send() -> None:
    app = fed_map_app()

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            m = await open_map(pilot)
            await pilot.press("f")  # centred on home: the middle cell is home
            await pilot.pause(0.1)
            view = m.viewport()
            assert view is not None
            col, row = m.size.width // 2, m.size.height // 2
            await pilot.click(MissionMap, offset=(col + 10, row))  # 10 cells east of home
            box = app.screen.query_one("#cmdline", Input)
            await wait_for(pilot, lambda: box.value.startswith("guided "), what="the go-to typed")
            _, lat, lon, alt = box.value.split()
            assert abs(float(lat) - HOME_E7[0] * 1e-7) < 1e-6  # same row: home's latitude
            m_per_deg_lon = 111319.49 * math.cos(math.radians(HOME_E7[0] * 1e-7))
            east_m = (float(lon) - HOME_E7[1] * 1e-7) * m_per_deg_lon
            assert abs(east_m - 10 * view.scale_m_per_cell) < 0.05 * view.scale_m_per_cell + 1
            assert float(alt) > 2.0
            assert app.focused is box  # Enter sends it, esc drops it: nothing sent yet

    run(body)
