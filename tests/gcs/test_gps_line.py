"""The flight screen's GPS line (gcs.widgets.gps, protocol.ground.gps_state): fix type,
satellites, HDOP and position from GPS_RAW_INT, which the GCS asks for."""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import all as m

from gcs.widgets.gps import GpsLine, gps_text
from protocol.ground.gps_state import GpsState
from protocol.ground.link import STREAMS_HZ
from tests.gcs.fed_app import NOW_S, fed_app
from tests.gcs.pilot_helpers import run, wait_for

MAV = m.MAVLink(None, srcSystem=1, srcComponent=1)


def gps_raw(fix: int, lat: int = 473977420, lon: int = 85455940, eph: int = 80,
            sats: int = 12) -> Any:  # fmt: skip
    msg = m.MAVLink_gps_raw_int_message(0, fix, lat, lon, 490000, eph, 65535, 0, 65535, sats)
    return MAV.decode(bytearray(msg.pack(MAV)))


def state(*msgs: Any, t_s: float = NOW_S) -> GpsState:
    g = GpsState()
    for msg in msgs:
        g.on_message(msg, t_s)
    return g


def test_gps_raw_int_is_read_with_its_unknowns() -> None:
    g = state(gps_raw(3))
    assert (g.fix_type, g.satellites, g.hdop) == (3, 12.0, 0.8)
    assert g.position == pytest.approx((47.397742, 8.545594))
    assert g.alt_m == pytest.approx(490.0)
    blind = state(gps_raw(1, 0, 0, 65535, 255))
    assert blind.fix_name == "no fix" and blind.position is None
    assert math.isnan(blind.hdop) and math.isnan(blind.satellites)
    assert not GpsState().heard


@pytest.mark.parametrize("width", [80, 60, 44, 30, 20])
def test_the_line_fits_its_width_and_keeps_fix_and_satellites(width: int) -> None:
    text = gps_text(state(gps_raw(3)), NOW_S, width).plain
    assert len(text) <= width, text
    assert "3D" in text and "12" in text
    if width >= 60:
        assert "HDOP 0.8" in text and "47.397742 8.545594" in text
    if width >= 80:
        assert "490 m AMSL" in text


def test_no_fix_stale_and_nothing_heard() -> None:
    bad = gps_text(state(gps_raw(1, 0, 0, 990, 4)), NOW_S, 80)
    assert "no fix" in bad.plain and "4 sats" in bad.plain and "HDOP 9.90" in bad.plain
    assert "no position" in bad.plain
    assert any("red" in str(span.style) for span in bad.spans)  # no fix: red
    old = gps_text(state(gps_raw(3)), NOW_S + 7.0, 80).plain
    assert "7 s old" in old
    assert "no GPS_RAW_INT" in gps_text(GpsState(), NOW_S, 80).plain


def test_the_gcs_asks_for_gps_raw_int() -> None:
    assert STREAMS_HZ[m.MAVLINK_MSG_ID_GPS_RAW_INT] > 0


def test_the_flight_screen_shows_the_gps_line() -> None:
    async def body() -> None:
        app = fed_app()  # its vehicle reports a 3D fix, 12 satellites, HDOP 0.8
        async with app.run_test(size=(80, 24)) as pilot:
            line = app.screen.query_one(GpsLine)

            def shown() -> str:
                app.refresh_view()
                return getattr(line.text, "plain", str(line.text))

            await wait_for(pilot, lambda: "3D fix" in shown(), 5.0, "the GPS line")
            text = shown()
            assert "12 sats" in text and "HDOP 0.80" in text and "47.397742 8.545594" in text
            assert line.region.height == 1 and line.region.y == 1  # under the link line

    run(body)
