"""Missions flown end to end over UDP against ``quadpilot sitl --no-gcs --speedup max``: a
pymavlink script using only standard MAVLink (the mission protocol by hand, MISSION_START,
MISSION_CURRENT / MISSION_ITEM_REACHED progress), and MAVSDK-Python (``mission_raw`` upload,
download and start; the ``mission`` plugin's progress). Judged on what the vehicle reports;
every wait bounded on the wall clock."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from protocol import mission as pm
from tests.sitl import clients
from tests.sitl.clients import stop_mavsdk_server
from tests.sitl.conftest import SITL_BASES, free_tcp_port, launch_sitl
from tests.sitl.test_position_flight import WALL_S, Script, _ne_from

_SIM, _GCS, API_BASE = SITL_BASES
SQUARE = ((20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0))


def _square_from(home: object) -> list[pm.MissionItem]:
    """Home, take-off to 10 m, the four corners, land at home (degE7 around ``home``)."""
    lat0, lon0 = home.latitude * 1e-7, home.longitude * 1e-7  # type: ignore[attr-defined]
    items = [pm.nav_item(0, mav.MAV_CMD_NAV_WAYPOINT, lat0, lon0, 0.0)]
    items.append(pm.nav_item(1, mav.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 10.0))
    for n, e in SQUARE:
        lat, lon = pm.offset_deg(lat0, lon0, n, e)
        items.append(pm.nav_item(len(items), mav.MAV_CMD_NAV_WAYPOINT, lat, lon, 10.0))
    items.append(pm.nav_item(len(items), mav.MAV_CMD_NAV_LAND, lat0, lon0, 0.0))
    return items


def _upload_by_hand(s: Script, items: list[pm.MissionItem]) -> int:
    """The mission protocol as a pymavlink script writes it: MISSION_COUNT, then each
    MISSION_ITEM_INT the vehicle asks for with MISSION_REQUEST_INT; the MISSION_ACK's type."""
    s.link.mav.mission_count_send(s.sysid, 1, len(items), mav.MAV_MISSION_TYPE_MISSION)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        m = s.pump()
        if m is None:
            continue
        if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            it = items[m.seq]
            s.link.mav.mission_item_int_send(
                s.sysid, 1, it.seq, it.frame, it.command, 0, 1, it.param1, it.param2,
                it.param3, it.param4, it.x, it.y, it.z, mav.MAV_MISSION_TYPE_MISSION,
            )  # fmt: skip
        elif m.get_type() == "MISSION_ACK":
            return int(m.type)
    raise AssertionError("no MISSION_ACK")


def test_pymavlink_script_uploads_the_square_flies_it_in_auto_and_follows_progress(tmp_path):
    with launch_sitl(tmp_path, "--speedup", "max") as (_proc, instance, _kids):
        s = Script(instance)
        currents: list[int] = []
        reached: list[int] = []
        try:
            s.wait(lambda: "HEARTBEAT" in s.last, "a heartbeat")
            home = s.wait_home()
            items = _square_from(home)
            bad = [*items[:3], pm.nav_item(3, mav.MAV_CMD_DO_SET_SERVO)]
            assert _upload_by_hand(s, bad) == mav.MAV_MISSION_UNSUPPORTED
            s.wait(lambda: any("command 183 not supported" in t for t in s.texts), "why")
            assert _upload_by_hand(s, items) == mav.MAV_MISSION_ACCEPTED
            assert s.command(mav.MAV_CMD_MISSION_START, 0, 0) == mav.MAV_RESULT_FAILED
            s.wait(lambda: any("Mission start: refused, not armed" in t for t in s.texts), "why")
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, 4, retries=40) == 0  # GUIDED
            assert s.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=40) == 0
            assert s.command(mav.MAV_CMD_MISSION_START, 0, 0) == mav.MAV_RESULT_ACCEPTED
            deadline = time.monotonic() + 2 * WALL_S
            while time.monotonic() < deadline and (s.armed() or not reached):
                m = s.pump()
                if m is None:
                    continue
                if m.get_type() == "MISSION_CURRENT" and (not currents or currents[-1] != m.seq):
                    currents.append(m.seq)
                if m.get_type() == "MISSION_ITEM_REACHED":
                    reached.append(m.seq)
            assert not s.armed(), f"still flying; texts: {s.texts[-8:]}"
            assert currents[-6:] == [1, 2, 3, 4, 5, 6], currents
            assert reached == [1, 2, 3, 4, 5, 6], reached
            s.wait(lambda: s.last["MISSION_CURRENT"].mission_state == mav.MISSION_STATE_COMPLETE,
                   "MISSION_CURRENT: complete")  # fmt: skip
            assert s.last["HEARTBEAT"].custom_mode == 3  # AUTO to the end
            n, e = _ne_from(home, s.gpi())
            assert math.hypot(n, e) < 1.5, (n, e)
            assert any("Mission complete: landed" in t for t in s.texts)
        finally:
            s.close()


def test_mavsdk_mission_raw_upload_download_start_and_mission_progress(tmp_path):
    mavsdk = pytest.importorskip("mavsdk_grpc", reason="mavsdk-grpc not installed (.ci/run does)")
    import asyncio

    from mavsdk_grpc.mission import MissionItem, MissionPlan
    from mavsdk_grpc.mission_raw import MissionItem as RawItem

    with launch_sitl(tmp_path, "--speedup", "max") as (_proc, instance, _kids):
        drone = mavsdk.System(port=free_tcp_port())

        def until(stream, cond, timeout_s: float = WALL_S):  # type: ignore[no-untyped-def]
            return clients.until(stream, cond, timeout_s)

        async def arm() -> None:
            await clients.arm_with_retries(drone, mavsdk.action.ActionError)

        async def script() -> dict[str, object]:
            await drone.connect(system_address=f"udpin://127.0.0.1:{API_BASE + 10 * instance}")
            await until(drone.core.connection_state(), lambda s: s.is_connected)
            await until(drone.telemetry.health(), lambda h: h.is_home_position_ok)
            home = await until(drone.telemetry.home(), lambda h: True)

            class H:  # the vehicle's home in HOME_POSITION's units
                latitude = round(home.latitude_deg * 1e7)
                longitude = round(home.longitude_deg * 1e7)

            raw = [RawItem(it.seq, it.frame, it.command, 1 if it.seq == 0 else 0, 1,
                           it.param1, it.param2, it.param3, 0.0, it.x, it.y, it.z, 0)
                   for it in _square_from(H)]  # fmt: skip
            await drone.mission_raw.upload_mission(raw)
            back = await drone.mission_raw.download_mission()
            await arm()
            await drone.mission_raw.start_mission()
            progress = await until(drone.mission_raw.mission_progress(),
                                   lambda p: p.current == 6, 2 * WALL_S)  # fmt: skip
            await until(drone.telemetry.armed(), lambda a: not a, 2 * WALL_S)
            pos = await until(drone.telemetry.position(), lambda p: True)
            # The mission plugin: waypoints flown from the air, its progress to the end.
            await arm()
            await drone.action.set_takeoff_altitude(6.0)
            await drone.action.takeoff()
            await until(drone.telemetry.position(), lambda p: p.relative_altitude_m > 5.5)
            plan = MissionPlan([
                MissionItem(lat, lon, 6.0, 4.0, True, math.nan, math.nan,
                            MissionItem.CameraAction.NONE, math.nan, math.nan, 1.0, math.nan,
                            math.nan, MissionItem.VehicleAction.NONE)
                for lat, lon in (pm.offset_deg(home.latitude_deg, home.longitude_deg, 12.0, 0.0),
                                 pm.offset_deg(home.latitude_deg, home.longitude_deg, 12.0, 12.0))
            ])  # fmt: skip
            await drone.mission.upload_mission(plan)
            await drone.mission.start_mission()
            done = await until(drone.mission.mission_progress(),
                               lambda p: p.total > 0 and p.current == p.total, WALL_S)  # fmt: skip
            finished = await drone.mission.is_mission_finished()
            await drone.action.return_to_launch()
            await until(drone.telemetry.armed(), lambda a: not a, 2 * WALL_S)
            return {
                "downloaded": [(b.seq, b.command, b.x, b.y) for b in back],
                "uploaded": [(r.seq, r.command, r.x, r.y) for r in raw],
                "raw_progress": (progress.current, progress.total),
                "home_dist_m": math.hypot(
                    (pos.latitude_deg - home.latitude_deg) * 111319.5,
                    (pos.longitude_deg - home.longitude_deg) * 111319.5
                    * math.cos(math.radians(home.latitude_deg)),
                ),
                "plan_progress": (done.current, done.total), "finished": finished,
            }  # fmt: skip

        try:
            got = asyncio.run(asyncio.wait_for(script(), 6 * WALL_S))
        finally:
            stop_mavsdk_server(drone)
    assert got["downloaded"][1:] == got["uploaded"][1:], got  # item 0 comes back as home
    assert got["raw_progress"] == (6, 7) and got["home_dist_m"] < 1.5, got
    assert got["finished"] is True and got["plan_progress"][0] == got["plan_progress"][1], got
