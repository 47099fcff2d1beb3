"""The mission protocol over UDP against `quadpilot sitl --no-gcs`: a pymavlink client uploads
100 items, downloads them, the list survives a restart of the vehicle (the state dir), bad
uploads are refused with their MAV_MISSION_RESULT and leave it intact; MAVProxy's `wp load` /
`wp list` work unmodified."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from protocol import mission as pm
from protocol import mission_client as mc
from protocol.link import open_link
from tests.sitl.clients import MAVPROXY, mavproxy, stop_mavsdk_server
from tests.sitl.conftest import SITL_BASES, launch_sitl

_SIM, GCS_BASE, API_BASE = SITL_BASES
LAT, LON = 473977420, 85455940
WALL_S = 30.0


def _recv(link, types: tuple[str, ...], timeout_s: float = WALL_S):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = link.recv_match(type=list(types), blocking=True, timeout=0.5)
        if m is not None:
            return m
    raise AssertionError(f"no {types} within {timeout_s} s")


def _items(n: int) -> list[pm.MissionItem]:
    return [
        pm.MissionItem(k, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT, 0, 1,
                       0, 2.0, 0, 0, LAT + 90 * k, LON + 10 * k, 10.0 + k)
        for k in range(n)
    ]  # fmt: skip


def test_upload_download_refusals_and_persistence(tmp_path: Path) -> None:
    instance = None
    for restart in (False, True):  # the same vehicle (sysid) again the second time
        with launch_sitl(tmp_path, "--speedup", "max", instance=instance) as (_p, instance, _k):
            sysid = 1 + instance
            link = open_link(f"udpin:127.0.0.1:{API_BASE + 10 * instance}", 255, 190)
            try:
                _recv(link, ("HEARTBEAT",))
                if not restart:
                    t0 = time.monotonic()
                    assert mc.upload(link, (sysid, 1), _items(100)) == mav.MAV_MISSION_ACCEPTED
                    print(f"100-item upload {time.monotonic() - t0:.3f} s")
                    bad = _items(3)
                    bad[2] = replace(bad[2], command=mav.MAV_CMD_DO_SET_SERVO)
                    assert mc.upload(link, (sysid, 1), bad) == mav.MAV_MISSION_UNSUPPORTED
                    bad = _items(3)
                    bad[1] = replace(bad[1], x=950_000_000)
                    assert mc.upload(link, (sysid, 1), bad) == mav.MAV_MISSION_INVALID_PARAM5_X
                got = mc.download(link, (sysid, 1))  # the 100 (after a restart: the state dir)
                assert len(got) == 100
                assert [(g.x, g.y, g.z) for g in got[1:]] == [
                    (LAT + 90 * k, LON + 10 * k, 10.0 + k) for k in range(1, 100)
                ]
                assert got[0].x != 0  # item 0 is home (the vehicle has a GPS fix)
                cur = _recv(link, ("MISSION_CURRENT",))
                assert cur.total == 100
            finally:
                link.close()
    assert (tmp_path / f"mission-{1 + instance}.waypoints").read_text().startswith(
        pm.WPL_HEADER
    )




@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy not installed (.ci/run installs it)")
def test_mavproxy_wp_load_and_list(tmp_path: Path) -> None:
    plan = tmp_path / "square.waypoints"
    rows = [pm.MissionItem(0, 0, 16, x=LAT, y=LON, z=488.0)] + [
        pm.MissionItem(k, 3, 16, x=LAT + 1800 * (k % 2), y=LON + 2700 * (k // 3), z=10.0)
        for k in range(1, 5)
    ]
    plan.write_text(pm.to_wpl(rows))
    with (
        launch_sitl(tmp_path, "--speedup", "max") as (_proc, instance, _kids),
        mavproxy(GCS_BASE + 10 * instance, tmp_path) as con,
    ):
        con.expect(rf"Detected vehicle {1 + instance}:1", 20)
        con.send(f"wp load {plan}")
        con.expect(r"Loaded 5 waypoints|Sent all 5 waypoints|Flight plan received", 30)
        con.send("wp list")
        con.expect(r"Requesting 5 waypoints|Saved 5 waypoints|\d+ waypoints", 30)


def test_mavsdk_mission_raw_upload_and_download(tmp_path: Path) -> None:
    """MAVSDK-Python's `mission_raw` (the protocol as is), unmodified, up and down."""
    mavsdk = pytest.importorskip("mavsdk_grpc", reason="mavsdk-grpc not installed (.ci/run does)")
    import asyncio

    from tests.sitl.conftest import free_tcp_port

    mr = mavsdk.mission_raw
    with launch_sitl(tmp_path, "--speedup", "max") as (_proc, instance, _kids):
        drone = mavsdk.System(port=free_tcp_port())
        items = [
            mr.MissionItem(k, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT,
                           1 if k == 0 else 0, 1, 0.0, 2.0, 0.0, 0.0, LAT + 900 * k, LON, 10.0,
                           0)
            for k in range(6)
        ]  # fmt: skip

        async def script() -> list:  # type: ignore[type-arg]
            await drone.connect(system_address=f"udpin://127.0.0.1:{API_BASE + 10 * instance}")
            async for state in drone.core.connection_state():
                if state.is_connected:
                    break
            await drone.mission_raw.upload_mission(items)
            return await drone.mission_raw.download_mission()

        try:
            got = asyncio.run(asyncio.wait_for(script(), 120))
        finally:
            stop_mavsdk_server(drone)
    assert len(got) == 6
    assert [(g.x, g.z) for g in got[1:]] == [(LAT + 900 * k, 10.0) for k in range(1, 6)]
